"""Configuration of the DRAIL diffusion discriminative classifier."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import RewardModelConfig

from lerobot_drail.rewards.configuration_base import AdversarialRewardConfig


@RewardModelConfig.register_subclass("drail")
@dataclass
class DrailConfig(AdversarialRewardConfig):
    """D(s, a) = sigmoid(L_diff(s, a, c-) - L_diff(s, a, c+)) with a label-conditioned denoiser.

    `label_dim`: length of the constant label vector (all ones = expert, all zeros = agent),
    concatenated to the noisy input at the first layer.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [128, 128, 128])
    label_dim: int = 10
    num_diffusion_steps: int = 1000

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.label_dim <= 0:
            raise ValueError(f"drail: label_dim must be positive, got {self.label_dim}")
