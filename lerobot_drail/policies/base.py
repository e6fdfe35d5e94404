"""The config base of the package's policies (ppo, bc, diffusion_mlp), on states or pixels, and
the action std scaling that the offline policies (bc, diffusion_mlp) share."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE
from lerobot.utils.device_utils import is_torch_device_available
from torch import Tensor, nn

from lerobot_drail.blocks.features import ReadsObservation


@dataclass
class StatePolicyConfig(ReadsObservation, PreTrainedConfig):
    """A policy from `observation.state` (an MLP) or `observation.image` (a CNN trunk, see
    `lerobot_drail.blocks.vision`) to `action`, one step at a time (no chunks). The trunk follows the
    input feature: a VISUAL `observation.image` of shape (C, H, W) selects the image networks.

    Default normalisation: states MEAN_STD with the dataset's statistics (LeRobot processors),
    images IDENTITY (frames in [0, 1], or uint8 scaled by the model), actions raw. Adam with
    gradient-norm clipping.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    cnn_feature_dim: int = 512  # image inputs only: width of the CNN features fed to the MLP
    optimizer_lr: float = 1e-4
    optimizer_eps: float = 1e-8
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
        # LeRobot's __post_init__ would replace an unavailable device with the best one it finds,
        # with a warning. A checkpoint trained on a GPU still loads on a CPU machine (an
        # unavailable device becomes "cpu" here), but the trainer refuses such a run
        # (`training.run.resolve_device`), so the device asked for is kept as `requested_device`.
        self.requested_device = self.device
        if self.device and not is_torch_device_available(self.device):
            self.device = "cpu"
        super().__post_init__()
        if not self.hidden_dims:
            raise ValueError(f"{self.type}: hidden_dims must list at least one layer width")
        if self.optimizer_lr <= 0:
            raise ValueError(f"{self.type}: optimizer_lr must be positive, got {self.optimizer_lr}")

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
        return AdamConfig(lr=self.optimizer_lr, eps=self.optimizer_eps, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        key = self.obs_key
        if key not in self.input_features:
            raise ValueError(
                f"{self.type} needs a '{OBS_STATE}' or '{OBS_IMAGE}' input feature, "
                f"got {sorted(self.input_features)}"
            )
        expected = FeatureType.VISUAL if key == OBS_IMAGE else FeatureType.STATE
        if self.input_features[key].type is not expected:
            raise ValueError(f"{self.type}: '{key}' must be a {expected.name} feature")
        if ACTION not in self.output_features:
            raise ValueError(f"{self.type} needs an '{ACTION}' output feature")


def register_action_std(policy: nn.Module, action_dim: int, dataset_stats: dict | None) -> None:
    """Give `policy` the `action_std` buffer of `action_std_scaling`: the dataset's per-dimension
    action std when `dataset_stats` has it, else ones (a loaded checkpoint restores its own)."""
    policy.register_buffer("action_std", torch.ones(action_dim))
    if dataset_stats is not None and ACTION in dataset_stats:
        std = torch.as_tensor(dataset_stats[ACTION]["std"], dtype=torch.float32)
        policy.action_std.copy_(std.reshape(action_dim))


def scale_action(action: Tensor, action_std: Tensor) -> Tensor:
    """An expert action in std units (no mean removed): the training target under scaling."""
    return action / (action_std + 1e-8)


def unscale_action(output: Tensor, action_std: Tensor, clip: bool) -> Tensor:
    """The action of a scaled policy: its output times std; with `clip`, the output is clipped to
    [-1, 1] first. The original's `--il-out-action-norm` multiplies by std in the env wrapper,
    after its evaluation applied `--clip-actions` to the policy output, which it does for BC and
    skips for the Diffusion Policy (`rlf/rl/evaluation.py`: `args.alg != 'dp'`)."""
    return (output.clamp(-1.0, 1.0) if clip else output) * action_std
