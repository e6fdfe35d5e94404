"""Network builders and the running normaliser shared by every learner."""

from __future__ import annotations

from collections.abc import Sequence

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


def flush_denormals_in_step(optimizer: torch.optim.Optimizer) -> torch.optim.Optimizer:
    """Make `optimizer.step()` (and only it) flush denormal floats to zero; returns `optimizer`.

    Adam's first moments of timestep-embedding entries whose gradient stays zero (a ReLU unit
    inactive at that timestep) decay by beta1 every step and reach the denormal range
    (< 1.2e-38) after about 850 steps (0.9^850 ~ 1e-39), where the CPU's arithmetic is many times slower: the
    diffusion policy's fused-Adam training steps ran 1.69x faster with flushing, measured after
    3000 warm-up steps (results/offline_step_cost.md). Moments that small move no parameter. The flag is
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
