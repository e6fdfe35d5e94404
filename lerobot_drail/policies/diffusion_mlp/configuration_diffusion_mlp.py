"""Configuration of the MLP diffusion policy (an offline baseline)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig

from lerobot_drail.blocks.diffusion import SAMPLING_VARIANCES
from lerobot_drail.policies.base import StatePolicyConfig


@PreTrainedConfig.register_subclass("diffusion_mlp")
@dataclass
class DiffusionMLPConfig(StatePolicyConfig):
    """A ReLU denoiser eps(a_t, t | s) over the raw action, the normalised state concatenated at
    its input, with learned per-layer timestep embeddings; cosine schedule, epsilon loss.

    `sampling_steps`: None samples with the full `num_diffusion_steps` ancestral DDPM chain
    (the paper's); an integer uses the DDPM-respaced sub-chain of that many steps (faster, see
    `lerobot_drail.blocks.diffusion.ddpm_sample`). `sampling_variance`: the noise each step adds,
    "beta" (the paper's sampler: beta_k at every step, the last included) or "beta_tilde" (the
    posterior's, the last step noiseless). `clip_sample`: the predicted clean action is clamped
    to +-clip_sample at every step (None, the paper's sampler: no clamp; the env clips what it
    executes). Normalisation: STATE MEAN_STD from the dataset stats, ACTION IDENTITY.
    `action_std_scaling`: the chain runs over action / std (the dataset's per-dimension std, no
    mean removed) and the sample is multiplied back by std, with no clip in between (unlike
    BC's: the original's evaluation skips `--clip-actions` for its Diffusion Policy); the env
    clips what it executes. The original's `--il-in-action-norm --il-out-action-norm`, in its
    FetchPick and HandRotate configs. Defaults are Maze's.
    `unet_channels`: image inputs only, the channels of the U-Net down-path encoder whose
    flattened output is the condition (GroupNorm with 4 groups, 2 ResNet layers per level).
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256, 256])
    num_diffusion_steps: int = 1000
    sampling_steps: int | None = None
    sampling_variance: str = "beta"
    clip_sample: float | None = None
    action_std_scaling: bool = False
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
        if self.sampling_variance not in SAMPLING_VARIANCES:
            raise ValueError(
                f"diffusion_mlp: sampling_variance must be one of {SAMPLING_VARIANCES}, got {self.sampling_variance!r}"
            )
        if self.clip_sample is not None and self.clip_sample <= 0:
            raise ValueError(f"diffusion_mlp: clip_sample must be positive or null, got {self.clip_sample}")
