"""The config base of the package's state-based policies (ppo, bc, diffusion_mlp)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION, OBS_STATE


@dataclass
class StatePolicyConfig(PreTrainedConfig):
    """An MLP policy from `observation.state` to `action`, one step at a time (no chunks).

    Default normalisation: states MEAN_STD with the dataset's statistics (LeRobot processors),
    actions raw. Adam with gradient-norm clipping.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    optimizer_lr: float = 1e-4
    optimizer_eps: float = 1e-8
    grad_clip_norm: float = 0.5
    device: str | None = "cpu"
    push_to_hub: bool = False
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "VISUAL": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.hidden_dims:
            raise ValueError(f"{self.type}: hidden_dims must list at least one layer width")
        if self.optimizer_lr <= 0:
            raise ValueError(f"{self.type}: optimizer_lr must be positive, got {self.optimizer_lr}")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, eps=self.optimizer_eps, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if OBS_STATE not in self.input_features:
            raise ValueError(
                f"{self.type} needs a '{OBS_STATE}' input feature, got {sorted(self.input_features)}"
            )
        if self.input_features[OBS_STATE].type is not FeatureType.STATE:
            raise ValueError(f"{self.type}: '{OBS_STATE}' must be a STATE feature")
        if ACTION not in self.output_features:
            raise ValueError(f"{self.type} needs an '{ACTION}' output feature")
