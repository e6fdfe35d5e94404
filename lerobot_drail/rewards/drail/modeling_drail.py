"""DRAIL: the diffusion discriminative classifier as a LeRobot reward model."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_drail.diffusion import DiffusionSchedule, TimeEmbeddedMLP, denoising_loss
from lerobot_drail.rewards.base import AdversarialRewardModel
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.vision import UNetDenoiser, stack_action_channels


class DrailRewardModel(AdversarialRewardModel):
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

    def diffusion_losses(self, x0: Tensor, labels: Tensor, n_evaluations: int) -> Tensor:
        """Per-sample denoising loss under the given label vectors, (B,). The batch is split into
        `n_evaluations` equal blocks, each with its own antithetic timesteps."""
        block = x0.shape[0] // n_evaluations
        t = torch.cat([self.schedule.antithetic_timesteps(block, x0.device) for _ in range(n_evaluations)])
        return denoising_loss(self.denoiser, self.schedule, x0, labels, t=t)

    def logits_normalized(self, obs_n: Tensor, actions: Tensor, n_evaluations: int = 1) -> Tensor:
        n = obs_n.shape[0]
        if (n // n_evaluations) % 2:
            # Antithetic timesteps need even blocks: evaluate one padded block instead.
            pad = torch.cat([obs_n, obs_n[-1:]]), torch.cat([actions, actions[-1:]])
            return self.logits_normalized(*pad)[:n]
        if self.is_image:
            x0 = stack_action_channels(obs_n, None if self.config.state_only else actions)
            ones = torch.ones(n, dtype=torch.long, device=x0.device)  # class ids: c+ = 1, c- = 0
        else:
            x0 = self.model_input(obs_n, actions)
            ones = x0.new_ones(n, self.config.label_dim)
        # One forward pass: [x0 | c+] then [x0 | c-], 2 * n_evaluations independent blocks.
        losses = self.diffusion_losses(torch.cat([x0, x0]), torch.cat([ones, ones * 0]), 2 * n_evaluations)
        return losses[n:] - losses[:n]
