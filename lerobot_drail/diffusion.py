"""The one diffusion module: cosine schedule, time-embedded MLP denoiser, epsilon loss.

DRAIL and DiffAIL use it as a discriminator (the per-sample denoising loss is the signal);
the MLP diffusion policy uses it as a generative model over actions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn


def cosine_betas(num_steps: int = 1000, s: float = 0.008, beta_min: float = 1e-4, beta_max: float = 0.9999) -> torch.Tensor:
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
        self.register_buffer("sqrt_one_minus_alphas_cumprod", (1 - alphas_cumprod).sqrt().float(), persistent=False)

    def antithetic_timesteps(self, n: int, device: torch.device | None = None) -> torch.Tensor:
        """n timesteps uniform on {0..T-1}; the second half mirrors the first (T-1-t). n must be even."""
        if n % 2:
            raise ValueError(f"antithetic sampling needs an even batch, got {n}")
        first = torch.randint(0, self.num_steps, (n // 2,), device=device)
        return torch.cat([first, self.num_steps - 1 - first])

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Sample x_t ~ q(x_t | x_0) with the given noise."""
        return self.sqrt_alphas_cumprod[t, None] * x0 + self.sqrt_one_minus_alphas_cumprod[t, None] * noise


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


def denoising_loss(
    denoiser: TimeEmbeddedMLP,
    schedule: DiffusionSchedule,
    x0: torch.Tensor,
    cond: torch.Tensor | None = None,
    t: torch.Tensor | None = None,
    noise: torch.Tensor | None = None,
) -> torch.Tensor:
    """Per-sample epsilon loss: mean over data dims of (eps - eps_hat(x_t, t | cond))^2, shape (B,).

    One timestep and one noise draw per sample; t defaults to antithetic sampling.
    """
    if t is None:
        t = schedule.antithetic_timesteps(x0.shape[0], device=x0.device)
    if noise is None:
        noise = torch.randn_like(x0)
    x_t = schedule.q_sample(x0, t, noise)
    return (denoiser(x_t, t, cond) - noise).square().mean(dim=-1)
