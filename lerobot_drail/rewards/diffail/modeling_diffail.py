"""DiffAIL: an unconditional diffusion model's denoising loss as the discriminator."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_drail.blocks.diffusion import DiffusionSchedule, TimeEmbeddedMLP
from lerobot_drail.blocks.vision import UNetDenoiser, stack_action_channels
from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig
from lerobot_drail.rewards.diffusion_discriminator import DiffusionRewardModel


def exp_neg_logit(loss: Tensor, min_loss: float = 1e-6) -> Tensor:
    """logit of D = exp(-L): log D - log(1 - D) = -L - log(-expm1(-L)), with L floored at `min_loss`."""
    loss = loss.clamp_min(min_loss)
    return -loss - torch.log(-torch.expm1(-loss))


def exp_neg_logit_grad(loss: Tensor, min_loss: float = 1e-6) -> Tensor:
    """d exp_neg_logit(L) / dL = -1 - 1 / expm1(L), zero where L is floored (below `min_loss`)."""
    floored = loss.clamp_min(min_loss)
    return torch.where(loss >= min_loss, -1.0 - 1.0 / torch.expm1(floored), 0.0)


class DiffAILRewardModel(DiffusionRewardModel):
    """D = exp(-L_diff(s, a)): low denoising loss means "looks like the expert". The loss is
    BCE on that D (the expert term is exactly L_diff) and the reward log D - log(1 - D), as in
    DRAIL; one timestep (antithetic) and one noise draw per sample, fresh on every call.
    Images: DRAIL's U-Net over frames + action channels, without the class embedding."""

    config_class = DiffAILConfig
    name = "diffail"

    def __init__(self, config: DiffAILConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_stats=dataset_stats, dataset_meta=dataset_meta, **kwargs)
        self.schedule = DiffusionSchedule(config.num_diffusion_steps)
        if self.is_image:
            in_channels = config.image_shape[0] + (0 if config.state_only else config.action_dim)
            self.denoiser = UNetDenoiser(in_channels, config.unet_channels, num_classes=None)
        else:
            self.denoiser = TimeEmbeddedMLP(
                config.input_dim, 0, config.hidden_dims, config.num_diffusion_steps
            )

    def diffusion_inputs(
        self, obs_n: Tensor, actions: Tensor, n_evaluations: int = 1
    ) -> tuple[Tensor, None, Tensor]:
        """x0 of the batch, no condition; each of the `n_evaluations` equal blocks draws its own
        antithetic timesteps."""
        if self.is_image:
            x0 = stack_action_channels(obs_n, None if self.config.state_only else actions)
        else:
            x0 = self.model_input(obs_n, actions)
        return x0, None, self.block_timesteps(x0.shape[0], n_evaluations, x0.device)

    def logits_from_losses(self, losses: Tensor) -> Tensor:
        return exp_neg_logit(losses, self.config.min_loss)

    def logits_grad(self, losses: Tensor, grad_logits: Tensor) -> Tensor:
        return grad_logits * exp_neg_logit_grad(losses, self.config.min_loss)
