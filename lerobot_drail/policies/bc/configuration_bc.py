"""Configuration of the behaviour-cloning policy (an offline baseline)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig

from lerobot_drail.policies.base import StatePolicyConfig


@PreTrainedConfig.register_subclass("bc")
@dataclass
class BCConfig(StatePolicyConfig):
    """A tanh MLP regressing the expert's raw actions with MSE.

    States are normalised by LeRobot's processors with the expert dataset's mean and std
    (STATE: MEAN_STD); actions are not normalised (ACTION: IDENTITY) unless
    `action_std_scaling` is on. Adam with gradient-norm clip `grad_clip_norm`; the learning rate
    decays linearly to 0 in `lerobot-drail-train` (LeRobot 0.6.1 has no linear scheduler without
    `diffusers`, so under `lerobot-train` it stays constant).

    `action_std_scaling`: the network regresses action / std (the dataset's per-dimension std,
    no mean removed) and, when acting, its output is clipped to [-1, 1] *before* it is multiplied
    back by std, so no executed action exceeds one std. This is the original BC's
    `--il-in-action-norm --il-out-action-norm` with `--clip-actions` (its evaluation clips the
    policy output to the [-1, 1] action space, then the env wrapper denormalises), used by its
    Maze config. The std is a buffer of the model, so a checkpoint acts the same when loaded.
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "tanh"
    optimizer_lr: float = 5e-5
    action_std_scaling: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"bc: activation must be 'tanh' or 'relu', got {self.activation!r}")
