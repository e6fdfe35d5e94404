"""The paper's MLP diffusion policy as a LeRobot policy.

One `select_action` call runs the whole reverse chain: `num_diffusion_steps` denoiser passes
(the full ancestral chain, T = 1000 on Maze) or `sampling_steps` (the DDPM-respaced sub-chain).
A 100-episode Maze evaluation with 10 envs makes at most 4000 such calls.
"""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_drail.blocks.diffusion import DiffusionSchedule, TimeEmbeddedMLP, ddpm_sample, denoising_loss
from lerobot_drail.blocks.vision import UNetEncoder
from lerobot_drail.policies.base import register_action_std, scale_action, unscale_action
from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig


class DiffusionMLPPolicy(PreTrainedPolicy):
    """Actions are sampled from p(a | s) by ancestral DDPM sampling (stochastic); states arrive
    normalised by the preprocessor, actions are raw (in std units with `action_std_scaling`,
    the sample multiplied back by std when acting). With an `observation.image` input the
    condition is the flattened output of `vision.UNetEncoder` (the U-Net's down path, trained
    end to end with the denoising loss), computed once per `select_action`."""

    config_class = DiffusionMLPConfig
    name = "diffusion_mlp"

    def __init__(self, config: DiffusionMLPConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        action_dim = config.output_features[ACTION].shape[0]
        image_shape = config.image_shape
        self.encoder: UNetEncoder | None = None
        if image_shape is None:
            obs_dim = config.input_features[OBS_STATE].shape[0]
        else:
            self.encoder = UNetEncoder(image_shape, config.unet_channels)
            obs_dim = self.encoder.feature_dim
        self.schedule = DiffusionSchedule(config.num_diffusion_steps)
        self.denoiser = TimeEmbeddedMLP(action_dim, obs_dim, config.hidden_dims, config.num_diffusion_steps)
        if config.action_std_scaling:
            register_action_std(self, action_dim, dataset_stats)

    def condition(self, batch: dict[str, Tensor]) -> Tensor:
        """The denoiser's condition: the (normalised) state, or the image features."""
        obs = batch[self.config.obs_key]
        return obs if self.encoder is None else self.encoder(obs)

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        pass

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict[str, float]]:
        """Epsilon loss per sample (antithetic timesteps; an odd last sample draws its own)."""
        actions = batch[ACTION]
        if self.config.action_std_scaling:
            actions = scale_action(actions, self.action_std)
        n = actions.shape[0]
        t = self.schedule.antithetic_timesteps(n - n % 2, actions.device)
        if n % 2:
            t = torch.cat([t, torch.randint(0, self.schedule.num_steps, (1,), device=actions.device)])
        per_sample = denoising_loss(self.denoiser, self.schedule, actions, self.condition(batch), t=t)
        loss = per_sample.mean()
        return (per_sample if reduction == "none" else loss), {"eps_mse": loss.item()}

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        sample = ddpm_sample(
            self.denoiser,
            self.schedule,
            self.condition(batch),
            sampling_steps=self.config.sampling_steps,
            clip_denoised=self.config.clip_sample,
            variance=self.config.sampling_variance,
        )
        return (
            unscale_action(sample, self.action_std, clip=False) if self.config.action_std_scaling else sample
        )

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch).unsqueeze(1)
