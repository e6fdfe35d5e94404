"""Configuration of the GAIL discriminator and its gradient-penalty variant GAIL-GP.

Two registered names share one model:
- `gail`: plain GAIL, `gradient_penalty = 0.0` by default;
- `gail_gp`: GAIL-GP, the same config with `gradient_penalty = 1.0` by default (the paper's
  weight on every task).
`--reward_model.type=gail --reward_model.gradient_penalty=1.0` is equivalent to `gail_gp`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import RewardModelConfig

from lerobot_drail.rewards.configuration_base import AdversarialRewardConfig


@RewardModelConfig.register_subclass("gail")
@dataclass
class GAILConfig(AdversarialRewardConfig):
    """A tanh MLP over concat(s, a) (s only with `state_only`) that outputs the logit of D.

    `gradient_penalty`: weight of (||grad_x f(x_interp)|| - 1)^2 (0 disables), see
    `GAILRewardModel.gradient_penalty_loss`.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    learning_rate: float = 1e-3
    gradient_penalty: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.hidden_dims:
            raise ValueError(f"{self.type}: hidden_dims must list at least one layer width")
        if self.gradient_penalty < 0:
            raise ValueError(f"{self.type}: gradient_penalty must be >= 0, got {self.gradient_penalty}")


@RewardModelConfig.register_subclass("gail_gp")
@dataclass
class GAILGPConfig(GAILConfig):
    """GAIL-GP: GAIL with a gradient penalty of weight 1."""

    gradient_penalty: float = 1.0
