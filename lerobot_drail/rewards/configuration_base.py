"""The options shared by every adversarial reward model (DRAIL, DiffAIL, GAIL, WAIL): the base of
their LeRobot `RewardModelConfig`s, kept apart from the networks (`lerobot_drail.rewards.base`)
so that configs load without them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from lerobot.configs import RewardModelConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.device_utils import is_torch_device_available

from lerobot_drail.blocks.features import ReadsObservation, observation_features
from lerobot_drail.blocks.optim import RMSpropConfig


@dataclass
class AdversarialRewardConfig(ReadsObservation, RewardModelConfig):
    """Options shared by every adversarial reward model."""

    hidden_dims: list[int] = field(default_factory=lambda: [128, 128, 128])
    learning_rate: float = 1e-3
    optimizer: str = "adam"  # "adam" or "rmsprop"
    batch_size: int = 128  # expert and agent samples per discriminator step (each)
    # Passes over the expert set per iteration, as the original code's --n-drail-epochs /
    # --n-gail-epochs / --n-wail-epochs: the steps are min(rollout / batch, disc_epochs x
    # floor(N_expert / batch)), so more than 1 only matters when the expert set is smaller than
    # one rollout (each agent sample is still used at most once per iteration).
    disc_epochs: int = 1
    state_only: bool = False  # the discriminator ignores the action
    reward_offset: float = 0.0  # added to every reward (the paper's Walker runs use +20)
    normalize_reward: bool = False  # divide by the running std of the discounted reward return
    reward_gamma: float = 0.99
    obs_clip: float = 10.0
    # "airl": r = log D - log(1 - D) (the paper's default); "gail": r = log D, the GAIL
    # objective the paper uses for DRAIL, DiffAIL and GAIL on CarRacing (appendix, reward
    # function details; the original code's `--reward-type gail`). WAIL's reward is its critic
    # value either way.
    reward_type: str = "airl"
    # Image inputs only: width of the CNN features (gail, gail_gp, wail) and the U-Net
    # channels (drail, diffail; GroupNorm with 4 groups, 2 ResNet layers per level).
    cnn_feature_dim: int = 512
    unet_channels: list[int] = field(default_factory=lambda: [4, 8, 16])
    # None: the policy's device (`policy.device`), which the trainer fills in; the two must match
    # (they share the observation normaliser and the rollout).
    device: str | None = None

    def __post_init__(self) -> None:
        # As the policy config's (policies/base.py); None stays None (not LeRobot's choice).
        self.requested_device = self.device
        follows_policy = self.device is None
        if follows_policy or not is_torch_device_available(self.device):
            self.device = "cpu"
        super().__post_init__()
        if follows_policy:
            self.device = None
        if self.optimizer not in ("adam", "rmsprop"):
            raise ValueError(f"reward_model.optimizer must be 'adam' or 'rmsprop', got {self.optimizer!r}")
        if self.batch_size <= 0 or self.batch_size % 2:
            raise ValueError(f"reward_model.batch_size must be a positive even number, got {self.batch_size}")
        if self.learning_rate <= 0:
            raise ValueError(f"reward_model.learning_rate must be positive, got {self.learning_rate}")
        if self.disc_epochs < 1:
            raise ValueError(f"reward_model.disc_epochs must be >= 1, got {self.disc_epochs}")
        if self.reward_type not in ("airl", "gail"):
            raise ValueError(f"reward_model.reward_type must be 'airl' or 'gail', got {self.reward_type!r}")

    def get_optimizer_preset(self) -> OptimizerConfig:
        if self.optimizer == "rmsprop":
            return RMSpropConfig(lr=self.learning_rate, grad_clip_norm=1e9)
        return AdamConfig(lr=self.learning_rate, grad_clip_norm=1e9)

    def set_dims(self, obs_dim: int | Sequence[int], action_dim: int) -> None:
        """Input features from an observation dim (or shape: (C, H, W) for images) and action dim."""
        obs_shape = (obs_dim,) if isinstance(obs_dim, int) else tuple(obs_dim)
        self.input_features = {
            **observation_features(obs_shape),
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,)),
        }

    def validate_features(self) -> None:
        for key in (self.obs_key, ACTION):
            if key not in self.input_features:
                raise ValueError(
                    f"reward model {self.type!r} needs input feature {key!r}; "
                    f"got {sorted(self.input_features)} (set them with config.set_dims)"
                )

    @property
    def obs_dim(self) -> int:
        return self.input_features[OBS_STATE].shape[0]

    @property
    def action_dim(self) -> int:
        return self.input_features[ACTION].shape[0]

    @property
    def input_dim(self) -> int:
        return self.obs_dim if self.state_only else self.obs_dim + self.action_dim
