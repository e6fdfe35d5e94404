"""Configuration of the behaviour-cloning policy (an offline baseline)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION, OBS_STATE


@PreTrainedConfig.register_subclass("bc")
@dataclass
class BCConfig(PreTrainedConfig):
    """A tanh MLP regressing the expert's raw actions with MSE.

    States are normalised by LeRobot's processors with the expert dataset's mean and std
    (STATE: MEAN_STD); actions are not normalised (ACTION: IDENTITY). Defaults are Maze's.
    Adam with gradient-norm clip `grad_clip_norm`; the learning rate decays linearly to 0 in
    `lerobot-drail-train` (LeRobot 0.6.1 has no linear scheduler without `diffusers`, so under
    `lerobot-train` it stays constant).
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "tanh"
    optimizer_lr: float = 5e-5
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
            raise ValueError("bc: hidden_dims must list at least one layer width")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"bc: activation must be 'tanh' or 'relu', got {self.activation!r}")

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
        return AdamConfig(lr=self.optimizer_lr, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if OBS_STATE not in self.input_features:
            raise ValueError(f"bc needs a '{OBS_STATE}' input feature, got {sorted(self.input_features)}")
        if self.input_features[OBS_STATE].type is not FeatureType.STATE:
            raise ValueError(f"bc: '{OBS_STATE}' must be a STATE feature")
        if ACTION not in self.output_features:
            raise ValueError(f"bc needs an '{ACTION}' output feature")
