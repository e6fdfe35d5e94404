"""Configuration of the MLP diffusion policy (an offline baseline)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig

from lerobot_drail.policies.base import StatePolicyConfig


@PreTrainedConfig.register_subclass("diffusion_mlp")
@dataclass
class DiffusionMLPConfig(StatePolicyConfig):
    """A ReLU denoiser eps(a_t, t | s) over the raw action, the normalised state concatenated at
    its input, with learned per-layer timestep embeddings; cosine schedule, epsilon loss.

    `sampling_steps`: None samples with the full `num_diffusion_steps` ancestral DDPM chain
    (the paper's); an integer uses the DDPM-respaced sub-chain of that many steps (faster, see
    `lerobot_drail.blocks.diffusion.ddpm_sample`). `clip_sample`: the predicted clean action is
    clamped to +-clip_sample at every step (None disables; Maze actions lie in [-1, 1]).
    Normalisation: STATE MEAN_STD from the dataset stats, ACTION IDENTITY. Defaults are Maze's.
    `unet_channels`: image inputs only, the channels of the U-Net down-path encoder whose
    flattened output is the condition (GroupNorm with 4 groups, 2 ResNet layers per level).
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256, 256])
    num_diffusion_steps: int = 1000
    sampling_steps: int | None = None
    clip_sample: float | None = 1.0
    optimizer_lr: float = 2e-4
    unet_channels: list[int] = field(default_factory=lambda: [4, 8, 16])

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.num_diffusion_steps < 1:
            raise ValueError(
                f"diffusion_mlp: num_diffusion_steps must be >= 1, got {self.num_diffusion_steps}"
            )
        if self.sampling_steps is not None and not 1 <= self.sampling_steps <= self.num_diffusion_steps:
            raise ValueError(
                f"diffusion_mlp: sampling_steps must be in [1, {self.num_diffusion_steps}] or null, "
                f"got {self.sampling_steps}"
            )
        if self.clip_sample is not None and self.clip_sample <= 0:
            raise ValueError(f"diffusion_mlp: clip_sample must be positive or null, got {self.clip_sample}")
