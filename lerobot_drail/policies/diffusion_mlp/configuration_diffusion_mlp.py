"""Configuration of the MLP diffusion policy (an offline baseline)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION, OBS_STATE


@PreTrainedConfig.register_subclass("diffusion_mlp")
@dataclass
class DiffusionMLPConfig(PreTrainedConfig):
    """A ReLU denoiser eps(a_t, t | s) over the raw action, the normalised state concatenated at
    its input, with learned per-layer timestep embeddings; cosine schedule, epsilon loss.

    `sampling_steps`: None samples with the full `num_diffusion_steps` ancestral DDPM chain
    (the paper's); an integer uses the DDPM-respaced sub-chain of that many steps (faster, see
    `lerobot_drail.diffusion.ddpm_sample`). `clip_sample`: the predicted clean action is
    clamped to +-clip_sample at every step (None disables; Maze actions lie in [-1, 1]).
    Normalisation: STATE MEAN_STD from the dataset stats, ACTION IDENTITY. Defaults are Maze's.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256, 256])
    num_diffusion_steps: int = 1000
    sampling_steps: int | None = None
    clip_sample: float | None = 1.0
    optimizer_lr: float = 2e-4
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
            raise ValueError("diffusion_mlp: hidden_dims must list at least one layer width")
        if self.num_diffusion_steps < 1:
            raise ValueError(f"diffusion_mlp: num_diffusion_steps must be >= 1, got {self.num_diffusion_steps}")
        if self.sampling_steps is not None and not 1 <= self.sampling_steps <= self.num_diffusion_steps:
            raise ValueError(
                f"diffusion_mlp: sampling_steps must be in [1, {self.num_diffusion_steps}] or null, "
                f"got {self.sampling_steps}"
            )
        if self.clip_sample is not None and self.clip_sample <= 0:
            raise ValueError(f"diffusion_mlp: clip_sample must be positive or null, got {self.clip_sample}")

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
            raise ValueError(f"diffusion_mlp needs a '{OBS_STATE}' input feature, got {sorted(self.input_features)}")
        if self.input_features[OBS_STATE].type is not FeatureType.STATE:
            raise ValueError(f"diffusion_mlp: '{OBS_STATE}' must be a STATE feature")
        if ACTION not in self.output_features:
            raise ValueError(f"diffusion_mlp needs an '{ACTION}' output feature")
