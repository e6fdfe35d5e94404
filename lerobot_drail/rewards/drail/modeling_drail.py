"""DRAIL: the diffusion discriminative classifier as a LeRobot reward model."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_drail.blocks.diffusion import DiffusionSchedule, TimeEmbeddedMLP
from lerobot_drail.blocks.vision import UNetDenoiser, stack_action_channels
from lerobot_drail.rewards.diffusion_discriminator import DiffusionRewardModel
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig


class DrailRewardModel(DiffusionRewardModel):
    """logit = L_diff(s, a, c-) - L_diff(s, a, c+), so D = sigmoid(logit) and the reward
    log D - log(1 - D) equals the logit. L+ and L- are separate evaluations with their own
    timesteps and noise, drawn fresh on every call (the reward is stochastic).

    Images: x0 = the [0, 1] frames with each action dimension as a constant extra channel,
    denoised by a `vision.UNetDenoiser` whose class embedding (2 classes: 1 = c+, 0 = c-)
    carries the label; same schedule and loss."""

    config_class = DrailConfig
    name = "drail"

    def __init__(self, config: DrailConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_stats=dataset_stats, dataset_meta=dataset_meta, **kwargs)
        self.schedule = DiffusionSchedule(config.num_diffusion_steps)
        if self.is_image:
            in_channels = config.image_shape[0] + (0 if config.state_only else config.action_dim)
            self.denoiser = UNetDenoiser(in_channels, config.unet_channels, num_classes=2)
        else:
            self.denoiser = TimeEmbeddedMLP(
                config.input_dim, config.label_dim, config.hidden_dims, config.num_diffusion_steps
            )

    def diffusion_inputs(
        self, obs_n: Tensor, actions: Tensor, n_evaluations: int
    ) -> tuple[Tensor, Tensor, Tensor]:
        """One pass for L+ and L-: x0 stacked twice, under c+ then c-, so 2 * n_evaluations
        independent blocks, each with its own antithetic timesteps."""
        n = obs_n.shape[0]
        if self.is_image:
            x0 = stack_action_channels(obs_n, None if self.config.state_only else actions)
            ones = torch.ones(n, dtype=torch.long, device=x0.device)  # class ids: c+ = 1, c- = 0
        else:
            x0 = self.model_input(obs_n, actions)
            ones = x0.new_ones(n, self.config.label_dim)
        x0, labels = torch.cat([x0, x0]), torch.cat([ones, ones * 0])
        return x0, labels, self.block_timesteps(2 * n, 2 * n_evaluations, x0.device)

    def logits_from_losses(self, losses: Tensor) -> Tensor:
        """L- - L+ from the losses of [x0 | c+] then [x0 | c-]."""
        n = losses.shape[0] // 2
        return losses[n:] - losses[:n]

    def logits_grad(self, losses: Tensor, grad_logits: Tensor) -> Tensor:
        return torch.cat([-grad_logits, grad_logits])
