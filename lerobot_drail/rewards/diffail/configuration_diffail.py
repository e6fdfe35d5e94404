"""Configuration of the DiffAIL discriminator (an unconditional diffusion model)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import RewardModelConfig

from lerobot_drail.rewards.configuration_base import AdversarialRewardConfig


@RewardModelConfig.register_subclass("diffail")
@dataclass
class DiffAILConfig(AdversarialRewardConfig):
    """D(s, a) = exp(-L_diff(s, a)) with the DRAIL denoiser minus its label input.

    `min_loss` floors L_diff before the logit -L - log(1 - exp(-L)), which diverges as L -> 0.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [128, 128, 128])
    num_diffusion_steps: int = 1000
    min_loss: float = 1e-6

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_loss <= 0:
            raise ValueError(f"diffail: min_loss must be positive, got {self.min_loss}")
