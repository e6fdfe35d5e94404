"""Configuration of the WAIL critic (Wasserstein adversarial imitation)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import RewardModelConfig

from lerobot_drail.rewards.configuration_base import AdversarialRewardConfig


@RewardModelConfig.register_subclass("wail")
@dataclass
class WAILConfig(AdversarialRewardConfig):
    """A tanh MLP critic D(s, a) with no sigmoid, trained with RMSprop.

    `epsilon`: strength of the L2 transport regulariser (Euclidean ground cost); 0 disables it.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    learning_rate: float = 1e-5
    optimizer: str = "rmsprop"
    epsilon: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.hidden_dims:
            raise ValueError("wail: hidden_dims must list at least one layer width")
        if self.epsilon < 0:
            raise ValueError(f"wail: epsilon must be >= 0, got {self.epsilon}")
        if self.reward_type != "airl":
            raise ValueError("wail: the reward is the critic value D; reward_type does not apply")
