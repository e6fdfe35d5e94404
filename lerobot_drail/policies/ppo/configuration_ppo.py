"""Configuration of the PPO Gaussian actor-critic, the learner of every adversarial method."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode

from lerobot_drail.policies.base import StatePolicyConfig


@PreTrainedConfig.register_subclass("ppo")
@dataclass
class PPOConfig(StatePolicyConfig):
    """Separate actor and critic tanh MLPs over running-normalised states.

    The running observation normaliser lives inside the model (its buffers are saved in
    model.safetensors), so LeRobot's processors are identity steps for this policy. The
    learning rate decays linearly to 0 in lerobot-drail-train.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    init_log_std: float = 0.0
    obs_clip: float = 10.0
    # The paper evaluates the stochastic policy; set False to act with the mean.
    stochastic_eval: bool = True
    optimizer_lr: float = 1e-4
    optimizer_eps: float = 1e-12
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
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"ppo: activation must be 'tanh' or 'relu', got {self.activation!r}")
