"""Behaviour cloning as a LeRobot policy."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_drail.blocks.nn import mlp
from lerobot_drail.blocks.vision import ConvMLP
from lerobot_drail.policies.base import register_action_std, scale_action, unscale_action
from lerobot_drail.policies.bc.configuration_bc import BCConfig


class BCPolicy(PreTrainedPolicy):
    """a = MLP(s) on states already normalised by the preprocessor, or a = MLP(CNN(frames)) on
    `observation.image` (uint8 or [0, 1] frames); deterministic. With `action_std_scaling`,
    a = clip(MLP(s), -1, 1) * std (see `BCConfig`)."""

    config_class = BCConfig
    name = "bc"

    def __init__(self, config: BCConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        action_dim = config.output_features[ACTION].shape[0]
        image_shape = config.image_shape
        if image_shape is None:
            obs_dim = config.input_features[OBS_STATE].shape[0]
            self.net = mlp(obs_dim, config.hidden_dims, action_dim, activation=config.activation)
        else:
            self.net = ConvMLP(
                image_shape, 0, config.hidden_dims, action_dim, config.activation, config.cnn_feature_dim
            )
        if config.action_std_scaling:
            register_action_std(self, action_dim, dataset_stats)

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        pass

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict[str, float]]:
        """MSE between predicted and expert actions: a scalar, or (B,) with reduction="none"."""
        target = batch[ACTION]
        if self.config.action_std_scaling:
            target = scale_action(target, self.action_std)
        per_sample = F.mse_loss(self.net(batch[self.config.obs_key]), target, reduction="none").mean(-1)
        mse = per_sample.mean()
        return (per_sample if reduction == "none" else mse), {"mse": mse.item()}

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        action = self.net(batch[self.config.obs_key])
        if self.config.action_std_scaling:
            action = unscale_action(action, self.action_std, clip=True)
        return action

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch).unsqueeze(1)
