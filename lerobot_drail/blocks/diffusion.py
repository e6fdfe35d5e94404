"""The one diffusion module: cosine schedule, time-embedded MLP denoiser, epsilon loss.

DRAIL and DiffAIL use it as a discriminator (the per-sample denoising loss is the signal);
the MLP diffusion policy uses it as a generative model over actions. Any denoiser with the
call signature `denoiser(x_t, t, cond)` works: the MLP here for vectors, or
`lerobot_drail.blocks.vision.UNetDenoiser` for (B, C, H, W) images.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn


def cosine_betas(
    num_steps: int = 1000, s: float = 0.008, beta_min: float = 1e-4, beta_max: float = 0.9999
) -> torch.Tensor:
    """Nichol & Dhariwal's cosine schedule, betas clipped to [beta_min, beta_max]."""
    t = torch.arange(num_steps + 1, dtype=torch.float64) / num_steps
    alpha_bar = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    betas = 1 - alpha_bar[1:] / alpha_bar[:-1]
    return betas.clamp(beta_min, beta_max)


class DiffusionSchedule(nn.Module):
    """Forward-process coefficients of a DDPM with `num_steps` steps (buffers, float32)."""

    def __init__(self, num_steps: int = 1000):
        super().__init__()
        betas = cosine_betas(num_steps)
        alphas_cumprod = torch.cumprod(1 - betas, dim=0)
        self.num_steps = num_steps
        self.register_buffer("betas", betas.float(), persistent=False)
        self.register_buffer("alphas_cumprod", alphas_cumprod.float(), persistent=False)
        self.register_buffer("sqrt_alphas_cumprod", alphas_cumprod.sqrt().float(), persistent=False)
        self.register_buffer(
            "sqrt_one_minus_alphas_cumprod", (1 - alphas_cumprod).sqrt().float(), persistent=False
        )

    def antithetic_timesteps(self, n: int, device: torch.device | None = None) -> torch.Tensor:
        """n timesteps uniform on {0..T-1}; the second half mirrors the first (T-1-t). n must be even."""
        if n % 2:
            raise ValueError(f"antithetic sampling needs an even batch, got {n}")
        first = torch.randint(0, self.num_steps, (n // 2,), device=device)
        return torch.cat([first, self.num_steps - 1 - first])

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Sample x_t ~ q(x_t | x_0) with the given noise; x0 is (B, ...) of any shape."""
        shape = (-1,) + (1,) * (x0.dim() - 1)
        return (
            self.sqrt_alphas_cumprod[t].view(shape) * x0
            + self.sqrt_one_minus_alphas_cumprod[t].view(shape) * noise
        )


class TimeEmbeddedMLP(nn.Module):
    """ReLU MLP denoiser eps(x_t, t | cond).

    `cond` (a label vector or a state) is concatenated to x_t at the first layer only. Every
    hidden layer adds a learned per-timestep embedding (an `Embedding(T, width)` table) to its
    pre-activation; there is no sinusoidal embedding.
    """

    def __init__(self, data_dim: int, cond_dim: int, hidden_dims: Sequence[int], num_steps: int = 1000):
        super().__init__()
        if not hidden_dims:
            raise ValueError("the denoiser needs at least one hidden layer")
        dims = [data_dim + cond_dim, *hidden_dims]
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True))
        self.time_embeddings = nn.ModuleList(nn.Embedding(num_steps, width) for width in hidden_dims)
        self.out = nn.Linear(hidden_dims[-1], data_dim)
        self.data_dim = data_dim
        self.cond_dim = cond_dim

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        h = x_t if cond is None else torch.cat([x_t, cond], dim=-1)
        for layer, embedding in zip(self.hidden, self.time_embeddings, strict=True):
            h = torch.relu(layer(h) + embedding(t))
        return self.out(h)

    # --- without autograd ------------------------------------------------------------------------
    # `forward` without building a graph, and its backward by hand: for a discriminator
    # minibatch, autograd's per-op bookkeeping costs as much as the matmuls. Call them under
    # `torch.no_grad()`.

    def forward_cached(
        self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """`forward`'s output and the layer inputs that `backward_cached` needs (the network
        input, then each hidden layer's ReLU output)."""
        h = x_t if cond is None else torch.cat([x_t, cond], dim=-1)
        inputs = [h]
        for layer, embedding in zip(self.hidden, self.time_embeddings, strict=True):
            # The embedding rows, then h W^T accumulated onto them, then the bias: one pass fewer
            # than addmm with a broadcast bias (same sum, another rounding order).
            h = embedding.weight.index_select(0, t).addmm_(h, layer.weight.t()).add_(layer.bias).relu_()
            inputs.append(h)
        return torch.addmm(self.out.bias, h, self.out.weight.t()), inputs

    def backward_cached(
        self, grad_out: torch.Tensor, t: torch.Tensor, inputs: list[torch.Tensor]
    ) -> list[torch.Tensor]:
        """d(loss)/d(parameter) for every parameter, in `parameters()` order, from
        grad_out = d(loss)/d(output) of the `forward_cached` call that returned `inputs`."""
        layers = [*self.hidden, self.out]
        tables = [embedding.weight for embedding in self.time_embeddings]
        weight_grads: list[torch.Tensor] = [None] * len(layers)
        bias_grads: list[torch.Tensor] = [None] * len(layers)
        table_grads: list[torch.Tensor] = [None] * len(tables)
        grad = grad_out
        for k in reversed(range(len(layers))):
            if k < len(tables):  # through the ReLU, then into the timestep table
                grad = torch.ops.aten.threshold_backward(grad, inputs[k + 1], 0)
                table_grads[k] = torch.zeros_like(tables[k]).index_add_(0, t, grad)
            weight_grads[k] = grad.t() @ inputs[k]
            bias_grads[k] = grad.sum(dim=0)
            if k > 0:
                grad = grad @ layers[k].weight
        # `parameters()` order is registration order: hidden layers, timestep tables, output layer.
        hidden = [g for k in range(len(tables)) for g in (weight_grads[k], bias_grads[k])]
        return [*hidden, *table_grads, weight_grads[-1], bias_grads[-1]]

    def forward_chunked(
        self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None, chunk: int = 512
    ) -> torch.Tensor:
        """`forward` without autograd, `chunk` rows at a time (rows are independent), so that
        the activations of a large batch stay in the CPU cache."""
        with torch.no_grad():
            if x_t.shape[0] <= chunk:
                return self.forward_cached(x_t, t, cond)[0]
            conds = [None] * -(-x_t.shape[0] // chunk) if cond is None else cond.split(chunk)
            return torch.cat(
                [
                    self.forward_cached(x, s, c)[0]
                    for x, s, c in zip(x_t.split(chunk), t.split(chunk), conds, strict=True)
                ]
            )


def denoising_loss(
    denoiser: nn.Module,
    schedule: DiffusionSchedule,
    x0: torch.Tensor,
    cond: torch.Tensor | None = None,
    t: torch.Tensor | None = None,
    noise: torch.Tensor | None = None,
) -> torch.Tensor:
    """Per-sample epsilon loss: mean over data dims of (eps - eps_hat(x_t, t | cond))^2, shape (B,).

    x0 is (B, D) for the MLP or (B, C, H, W) for the U-Net (the mean is then over C, H, W).
    One timestep and one noise draw per sample; t defaults to antithetic sampling.
    """
    if t is None:
        t = schedule.antithetic_timesteps(x0.shape[0], device=x0.device)
    if noise is None:
        noise = torch.randn_like(x0)
    x_t = schedule.q_sample(x0, t, noise)
    return (denoiser(x_t, t, cond) - noise).square().flatten(1).mean(dim=1)


def respaced_timesteps(num_steps: int, sampling_steps: int) -> list[int]:
    """`sampling_steps` timesteps evenly spaced over {0..num_steps-1}, ascending, with both ends."""
    if not 1 <= sampling_steps <= num_steps:
        raise ValueError(f"sampling_steps must be in [1, {num_steps}], got {sampling_steps}")
    if sampling_steps == 1:
        return [num_steps - 1]
    stride = (num_steps - 1) / (sampling_steps - 1)
    return sorted({round(k * stride) for k in range(sampling_steps)})


class GaussianEpsilonOracle(nn.Module):
    """The exact noise predictor for data ~ N(mu, sigma^2 I) under `schedule`, ignoring the
    condition: a denoiser with no learning error, to check a sampler against the known answer."""

    def __init__(self, schedule: DiffusionSchedule, mu: float, sigma: float, dim: int = 2):
        super().__init__()
        self.schedule, self.mu, self.sigma, self.data_dim = schedule, mu, sigma, dim

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        abar = self.schedule.alphas_cumprod[t, None].double()
        var = abar * self.sigma**2 + 1 - abar
        return ((1 - abar).sqrt() * (x_t.double() - abar.sqrt() * self.mu) / var).to(x_t.dtype)


# The noise an ancestral step adds: the posterior's ("fixed small") or beta_k ("fixed large").
SAMPLING_VARIANCES = ("beta_tilde", "beta")


@torch.no_grad()
def ddpm_sample(
    denoiser: TimeEmbeddedMLP,
    schedule: DiffusionSchedule,
    cond: torch.Tensor,
    sampling_steps: int | None = None,
    clip_denoised: float | None = None,
    generator: torch.Generator | None = None,
    variance: str = "beta_tilde",
) -> torch.Tensor:
    """Ancestral DDPM sampling of x_0 given `cond` (B, cond_dim), shape (B, denoiser.data_dim).

    `sampling_steps=None` runs the full T-step chain. An integer runs the strided variant:
    DDPM "respacing" (Nichol & Dhariwal 2021) over `respaced_timesteps(T, sampling_steps)`, i.e.
    the same ancestral sampler on the sub-chain whose betas are 1 - abar_k / abar_{k-1}; with
    sampling_steps = T it is exactly the full chain. Each step predicts x_0 from the noise
    estimate (clamped to +-`clip_denoised` when set) and steps to the posterior mean of
    q(x_{k-1} | x_k, x_0). `variance="beta_tilde"` adds the posterior's own variance ("fixed
    small") and returns the last step's mean; with few steps it under-disperses slightly: for
    Gaussian data with the exact noise predictor, std 0.2 comes out as 0.198 (full chain), 0.173
    (50 steps), 0.124 (10 steps), and with "beta" as 0.200, 0.211, 0.276
    (`results/diffusion_sampler/variance_check.py`). `variance="beta"` adds beta_k ("fixed large", DDPM's other
    choice) at every step, the last included: the sampler of the paper's Diffusion Policy.
    """
    if variance not in SAMPLING_VARIANCES:
        raise ValueError(f"ddpm_sample: variance must be one of {SAMPLING_VARIANCES}, got {variance!r}")
    T = schedule.num_steps
    steps = list(range(T)) if sampling_steps is None else respaced_timesteps(T, sampling_steps)
    abar_all = schedule.alphas_cumprod.double().tolist()
    batch = cond.shape[0]
    x = torch.randn(batch, denoiser.data_dim, device=cond.device, dtype=cond.dtype, generator=generator)
    for k in reversed(range(len(steps))):
        t = steps[k]
        abar = abar_all[t]
        abar_prev = abar_all[steps[k - 1]] if k > 0 else 1.0
        beta = 1.0 - abar / abar_prev
        eps = denoiser(x, torch.full((batch,), t, device=cond.device, dtype=torch.long), cond)
        x0 = (x - math.sqrt(1.0 - abar) * eps) / math.sqrt(abar)
        if clip_denoised is not None:
            x0 = x0.clamp(-clip_denoised, clip_denoised)
        mean = (math.sqrt(abar_prev) * beta / (1.0 - abar)) * x0 + (
            math.sqrt(1.0 - beta) * (1.0 - abar_prev) / (1.0 - abar)
        ) * x
        # beta-tilde is 0 at the last step (abar_prev = 1): that step returns the mean.
        std = math.sqrt(beta if variance == "beta" else beta * (1.0 - abar_prev) / (1.0 - abar))
        x = (
            mean + std * torch.randn(x.shape, device=x.device, dtype=x.dtype, generator=generator)
            if std > 0
            else mean
        )
    return x
