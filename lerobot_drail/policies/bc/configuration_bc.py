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
    (STATE: MEAN_STD); actions are not normalised (ACTION: IDENTITY). Defaults are Maze's.
    Adam with gradient-norm clip `grad_clip_norm`; the learning rate decays linearly to 0 in
    `lerobot-drail-train` (LeRobot 0.6.1 has no linear scheduler without `diffusers`, so under
    `lerobot-train` it stays constant).
    """

    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "tanh"
    optimizer_lr: float = 5e-5

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"bc: activation must be 'tanh' or 'relu', got {self.activation!r}")
