"""The diffusion discriminators' shared base (DRAIL, DiffAIL) and their fused update step.

Both models turn per-sample denoising losses into the classifier logit. With the MLP denoiser
(vector observations), `FusedDiscriminatorStep` runs one discriminator update with the
denoiser's hand-written backward (`TimeEmbeddedMLP.backward_cached`) instead of autograd, and
`fused_reward_normalized` relabels through its chunked forward. Both draw the same random
numbers in the same order as the autograd path (`discriminator_loss_normalized`,
`reward_normalized`) and compute the same quantities; sums are taken in another order, so the
results agree with autograd's to float rounding, not bit for bit.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_drail.blocks.diffusion import DiffusionSchedule, TimeEmbeddedMLP, denoising_loss
from lerobot_drail.blocks.optim import fused_adam_step
from lerobot_drail.rewards.base import AdversarialRewardModel, bce_loss_grad

logger = logging.getLogger(__name__)


class DiffusionRewardModel(AdversarialRewardModel):
    """Base of DRAIL and DiffAIL: the logit is `logits_from_losses` of the per-sample denoising
    losses of `self.denoiser` on the `diffusion_inputs` of a batch."""

    schedule: DiffusionSchedule
    denoiser: torch.nn.Module

    def diffusion_inputs(
        self, obs_n: Tensor, actions: Tensor, n_evaluations: int
    ) -> tuple[Tensor, Tensor | None, Tensor]:
        """(x0, cond, t) of the denoising losses behind the logits of a batch of `n_evaluations`
        equal blocks of even size; draws the timesteps."""
        raise NotImplementedError

    def logits_from_losses(self, losses: Tensor) -> Tensor:
        """The logits from the per-sample denoising losses of `diffusion_inputs`."""
        raise NotImplementedError

    def logits_grad(self, losses: Tensor, grad_logits: Tensor) -> Tensor:
        """The gradient with respect to `losses` of a loss whose gradient with respect to
        `logits_from_losses(losses)` is `grad_logits` (the backward of `logits_from_losses`)."""
        raise NotImplementedError

    def block_timesteps(self, n: int, n_blocks: int, device: torch.device) -> Tensor:
        """Timesteps of `n_blocks` equal blocks of n samples in all, each its own antithetic draw
        (`DiffusionSchedule.antithetic_timesteps`)."""
        block = n // n_blocks
        if torch.device(device).type != "cpu" or block % 2:
            return torch.cat([self.schedule.antithetic_timesteps(block, device) for _ in range(n_blocks)])
        # On the CPU one (n_blocks, block / 2) draw is the n_blocks draws of block / 2 in a row.
        last = self.schedule.num_steps - 1
        first = torch.randint(0, self.schedule.num_steps, (n_blocks, block // 2), device=device)
        return torch.cat([first, last - first], dim=1).flatten()

    def logits_normalized(self, obs_n: Tensor, actions: Tensor, n_evaluations: int = 1) -> Tensor:
        n = obs_n.shape[0]
        if (n // n_evaluations) % 2:
            # Antithetic timesteps need even blocks: evaluate one padded block instead.
            pad = torch.cat([obs_n, obs_n[-1:]]), torch.cat([actions, actions[-1:]])
            return self.logits_normalized(*pad)[:n]
        x0, cond, t = self.diffusion_inputs(obs_n, actions, n_evaluations)
        return self.logits_from_losses(denoising_loss(self.denoiser, self.schedule, x0, cond, t=t))

    @property
    def supports_fused_step(self) -> bool:
        """Whether `FusedDiscriminatorStep` and `fused_reward_normalized` apply: the MLP denoiser
        (the image U-Net keeps autograd) with float32 CPU parameters and no gradient hooks
        (autograd never sees them); other devices keep autograd."""
        if not isinstance(self.denoiser, TimeEmbeddedMLP):
            return False
        return all(
            p.dtype == torch.float32
            and p.device.type == "cpu"
            and not p._backward_hooks
            and not getattr(p, "_post_accumulate_grad_hooks", None)
            for p in self.denoiser.parameters()
        )

    @torch.no_grad()
    def fused_reward_normalized(self, obs_n: Tensor, actions: Tensor) -> Tensor:
        """`reward_normalized` through the MLP denoiser's chunked forward (`forward_chunked`): the
        same draws and the same quantities, with the activations kept in cache."""
        n = obs_n.shape[0]
        if n % 2:
            pad = torch.cat([obs_n, obs_n[-1:]]), torch.cat([actions, actions[-1:]])
            return self.fused_reward_normalized(*pad)[:n]
        x0, cond, t = self.diffusion_inputs(obs_n, actions, 1)
        noise = torch.randn_like(x0)
        out = self.denoiser.forward_chunked(self.schedule.q_sample(x0, t, noise), t, cond)
        return self.reward_from_logits(self.logits_from_losses(out.sub_(noise).square().mean(dim=1)))


class FusedDiscriminatorStep:
    """One discriminator update (loss, gradients, optimizer step) of a `DiffusionRewardModel`
    with the MLP denoiser, in place of `discriminator_loss_normalized` + `backward` + `step`.

    The random draws (timesteps, noise) are made here, eagerly, in the autograd path's order;
    `fused_discriminator_grads` computes the rest without autograd (the denoiser by
    `TimeEmbeddedMLP.backward_cached`, the head by `logits_grad` and `bce_loss_grad`). With
    `compile`, that deterministic part is `torch.compile`d (inductor fuses its elementwise
    work; the first step compiles, tens of seconds, and needs a C++ compiler: where compiling
    fails, the step warns once and goes on uncompiled). The optimizer must hold only the
    denoiser's parameters (as `make_optimizer` builds it); a fused Adam steps through
    `optim.fused_adam_step` (the same kernel), any other optimizer through `step()`."""

    def __init__(self, model: DiffusionRewardModel, optimizer: torch.optim.Optimizer, compile: bool = False):
        if not model.supports_fused_step:
            raise ValueError(
                f"{type(model).__name__} has no fused discriminator step "
                "(it needs the MLP denoiser with float32 CPU parameters, not an image one)"
            )
        params = list(model.denoiser.parameters())
        ours = {id(p) for p in params}
        if any(id(p) not in ours for group in optimizer.param_groups for p in group["params"]):
            raise ValueError("the fused discriminator step needs an optimizer over the denoiser's parameters")
        self.model, self.optimizer, self.params = model, optimizer, params
        self.grads_fn = _compiled_grads() if compile else fused_discriminator_grads
        self.compiled = compile

    def __call__(
        self, expert_obs: Tensor, expert_actions: Tensor, agent_obs: Tensor, agent_actions: Tensor
    ) -> dict[str, Tensor]:
        """Update on one expert and one agent minibatch; returns the step's statistics (0-d tensors)."""
        model = self.model
        n_expert = expert_obs.shape[0]
        n_evaluations = 2 if agent_obs.shape[0] == n_expert else 1
        n = n_expert + agent_obs.shape[0]
        if (n // n_evaluations) % 2:
            raise ValueError(f"the fused discriminator step needs even blocks, got {n} samples")
        with torch.no_grad():
            x0, cond, t = model.diffusion_inputs(
                torch.cat([expert_obs, agent_obs]), torch.cat([expert_actions, agent_actions]), n_evaluations
            )
            noise = torch.randn_like(x0)
            try:
                stats, grads = self.grads_fn(model, x0, cond, t, noise, n_expert)
            except Exception as exc:  # no C++ compiler, an inductor failure: the same math uncompiled
                if not self.compiled:
                    raise
                logger.warning("compiling the discriminator step failed (%s); running it uncompiled", exc)
                self.grads_fn, self.compiled = fused_discriminator_grads, False
                stats, grads = self.grads_fn(model, x0, cond, t, noise, n_expert)
            for param, grad in zip(self.params, grads, strict=True):
                param.grad = grad
        fused_adam_step(self.optimizer)
        return stats


def fused_discriminator_grads(
    model: DiffusionRewardModel, x0: Tensor, cond: Tensor | None, t: Tensor, noise: Tensor, n_expert: int
) -> tuple[dict[str, Tensor], list[Tensor]]:
    """The discriminator loss's statistics (`bce_loss`'s) and its gradients with respect to the
    denoiser's parameters (in `parameters()` order), given the draws; no autograd."""
    out, inputs = model.denoiser.forward_cached(model.schedule.q_sample(x0, t, noise), t, cond)
    diff = out - noise
    losses = diff.square().mean(dim=1)
    stats, grad_logits = bce_loss_grad(model.logits_from_losses(losses), n_expert)
    grad_losses = model.logits_grad(losses, grad_logits)
    # d mean_j (out_ij - noise_ij)^2 / d out_ij = 2 (out_ij - noise_ij) / D
    grad_out = diff * (grad_losses * (2.0 / diff.shape[1])).unsqueeze(1)
    return stats, model.denoiser.backward_cached(grad_out, t, inputs)


@functools.cache
def _compiled_grads() -> Callable:
    return torch.compile(fused_discriminator_grads, dynamic=False, fullgraph=True)
