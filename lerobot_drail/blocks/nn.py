"""Network builders and the running normaliser shared by every learner."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int, activation: str = "tanh") -> nn.Sequential:
    """A plain MLP: Linear -> activation for each hidden layer, then a linear head."""
    act = ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden_dims:
        layers += [nn.Linear(last, width), act()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with `n` torch intra-op threads (None: as they are), then restore the count."""
    previous = torch.get_num_threads()
    if n is not None and n != previous:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != previous:
            torch.set_num_threads(previous)


def flush_denormals_in_step(optimizer: torch.optim.Optimizer) -> torch.optim.Optimizer:
    """Make `optimizer.step()` (and only it) flush denormal floats to zero; returns `optimizer`.

    Adam's first moments of timestep-embedding entries whose gradient stays zero (a ReLU unit
    inactive at that timestep) decay by beta1 every step and reach the denormal range
    (< 1.2e-38) after about 850 steps (0.9^850 ~ 1e-39), where CPUs take a slow path for every
    operation on them. Moments that small move no parameter. The flag is
    per thread and is cleared after the step, so nothing else (the simulators included) runs
    flushed."""

    def flush(*_) -> None:
        torch.set_flush_denormal(True)

    def restore(*_) -> None:
        torch.set_flush_denormal(False)

    optimizer.register_step_pre_hook(flush)
    optimizer.register_step_post_hook(restore)
    return optimizer


class RunningMeanStd(nn.Module):
    """Running mean and variance (parallel-merge of batch moments), stored as buffers.

    Used for observation normalisation (states fed to the policy and the discriminator) and for
    the return-std reward normalisation. Buffers travel with `state_dict`, so a saved model
    normalises exactly as it did when it was trained.
    """

    def __init__(self, shape: Sequence[int] | int, epsilon: float = 1e-4, clip: float | None = 10.0):
        super().__init__()
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(epsilon, dtype=torch.float64))
        self.clip = clip
        self.frozen = False

    @torch.no_grad()
    def update(self, batch: torch.Tensor) -> None:
        """Merge the moments of `batch` (leading dims are samples) into the running moments."""
        if self.frozen:
            return
        batch = batch.reshape(-1, *self.mean.shape).to(torch.float64)
        n = batch.shape[0]
        if n == 0:
            return
        batch_mean = batch.mean(0)
        batch_var = batch.var(0, unbiased=False)
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean += delta * (n / total)
        m2 = self.var * self.count + batch_var * n + delta.square() * (self.count * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def normalize(self, x: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
        """(x - mean) / std, clipped to +-clip, in x's dtype."""
        mean = self.mean.to(x.dtype)
        std = torch.sqrt(self.var + eps).to(x.dtype)
        out = (x - mean) / std
        if self.clip is not None:
            out = out.clamp(-self.clip, self.clip)
        return out

    def scale(self, x: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
        """x / std without centring (used for return-based reward scaling)."""
        return x / torch.sqrt(self.var + eps).to(x.dtype)


class HostMeanStd:
    """A numpy mirror of a `RunningMeanStd` for a loop that updates it and normalises with it
    on every step (the rollout), where torch's per-op overhead on these small arrays costs more
    than the arithmetic; `write_back` stores the moments in the module's buffers.

    Bit for bit the module's results: the batch moments are still torch's reductions (numpy
    sums in another order), and the merge and `normalize` repeat the module's element-wise
    operations one for one (IEEE operations, rounded the same in numpy and torch), including
    torch's `n / total` = `reciprocal(total) * n`."""

    def __init__(self, normalizer: RunningMeanStd, eps: float = 1e-8):
        self.normalizer = normalizer
        self.mean = normalizer.mean.detach().cpu().numpy().copy()
        self.var = normalizer.var.detach().cpu().numpy().copy()
        self.count = float(normalizer.count)
        self.clip, self.frozen, self.eps = normalizer.clip, normalizer.frozen, eps
        self._refresh()

    def _refresh(self) -> None:
        self._mean32 = self.mean.astype(np.float32)
        self._std32 = np.sqrt(self.var + self.eps).astype(np.float32)

    def update(self, batch: np.ndarray) -> None:
        """`RunningMeanStd.update` on a numpy batch (leading dims are samples)."""
        if self.frozen:
            return
        x = torch.from_numpy(batch.reshape(-1, *self.mean.shape).astype(np.float64))
        n = x.shape[0]
        if n == 0:
            return
        batch_mean = x.mean(0).numpy()
        batch_var = x.var(0, unbiased=False).numpy()
        delta = batch_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * ((1.0 / total) * n)
        m2 = self.var * self.count + batch_var * n + np.square(delta) * (self.count * n / total)
        self.var = m2 / total
        self.count = total
        self._refresh()

    def normalize(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """`RunningMeanStd.normalize` of float32 `x`, into `out` when given."""
        if x.dtype != np.float32:
            raise TypeError(f"HostMeanStd normalises float32 observations, got {x.dtype}")
        out = np.subtract(x, self._mean32, out=out)
        np.divide(out, self._std32, out=out)
        if self.clip is not None:
            np.clip(out, -self.clip, self.clip, out=out)
        return out

    @torch.no_grad()
    def write_back(self) -> None:
        """Store the moments in the module's buffers."""
        rms = self.normalizer
        rms.mean.copy_(torch.from_numpy(self.mean))
        rms.var.copy_(torch.from_numpy(self.var))
        rms.count.fill_(self.count)


class HostIdentity:
    """The `HostMeanStd` of an `IdentityNormalizer`: `normalize` returns (or copies into `out`)
    its input unchanged."""

    def update(self, batch: np.ndarray) -> None:
        pass

    def normalize(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            return x
        np.copyto(out, x)
        return out

    def write_back(self) -> None:
        pass


class IdentityNormalizer(nn.Module):
    """The observation "normaliser" of pixel tasks: frames are not running-normalised (the
    image models scale uint8 frames to [0, 1] themselves), so `normalize` returns its input
    unchanged (uint8 stays uint8) and `update` does nothing. No buffers."""

    def __init__(self) -> None:
        super().__init__()
        self.frozen = False
        self.clip = None

    def update(self, batch: torch.Tensor) -> None:
        pass

    def normalize(self, x: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
        return x


def make_obs_normalizer(
    obs_shape: Sequence[int], clip: float | None = 10.0
) -> RunningMeanStd | IdentityNormalizer:
    """RunningMeanStd for (dim,) vector observations, IdentityNormalizer for (C, H, W) images."""
    shape = tuple(obs_shape)
    if len(shape) == 3:
        return IdentityNormalizer()
    return RunningMeanStd(shape[0], clip=clip)


def host_normalizer(normalizer: RunningMeanStd | IdentityNormalizer) -> HostMeanStd | HostIdentity:
    """The numpy mirror of an observation normaliser (see `HostMeanStd`)."""
    if isinstance(normalizer, IdentityNormalizer):
        return HostIdentity()
    if isinstance(normalizer, RunningMeanStd):
        return HostMeanStd(normalizer)
    raise TypeError(f"no numpy mirror for a {type(normalizer).__name__}")
