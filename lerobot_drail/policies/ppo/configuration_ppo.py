"""Configuration of the PPO Gaussian actor-critic, the learner of every adversarial method."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION, OBS_STATE


@PreTrainedConfig.register_subclass("ppo")
@dataclass
class PPOConfig(PreTrainedConfig):
    """Separate actor and critic tanh MLPs over running-normalised states.

    The running observation normaliser lives inside the model (its buffers are saved in
    model.safetensors), so LeRobot's processors are identity steps for this policy.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    init_log_std: float = 0.0
    obs_clip: float = 10.0
    # The paper evaluates the stochastic policy; set False to act with the mean.
    stochastic_eval: bool = True
    optimizer_lr: float = 1e-4
    optimizer_eps: float = 1e-12
    device: str | None = "cpu"
    push_to_hub: bool = False
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "VISUAL": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.hidden_dims:
            raise ValueError("ppo: hidden_dims must list at least one layer width")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"ppo: activation must be 'tanh' or 'relu', got {self.activation!r}")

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
        return AdamConfig(lr=self.optimizer_lr, eps=self.optimizer_eps, grad_clip_norm=0.5)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if OBS_STATE not in self.input_features:
            raise ValueError(f"ppo needs a '{OBS_STATE}' input feature, got {sorted(self.input_features)}")
        if ACTION not in self.output_features:
            raise ValueError(f"ppo needs an '{ACTION}' output feature")
        if self.input_features[OBS_STATE].type is not FeatureType.STATE:
            raise ValueError(f"ppo: '{OBS_STATE}' must be a STATE feature")
