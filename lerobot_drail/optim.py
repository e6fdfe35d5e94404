"""The one optimiser builder: a LeRobot optimizer preset (`config.get_optimizer_preset()`) to a
torch optimizer, for the policies and the reward models alike."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import torch
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig

from lerobot_drail.nn import flush_denormals_in_step


@OptimizerConfig.register_subclass("rmsprop")
@dataclass
class RMSpropConfig(OptimizerConfig):
    """torch's RMSprop with its defaults (WAIL's critic optimiser in the original code)."""

    lr: float = 1e-2
    alpha: float = 0.99
    eps: float = 1e-8
    weight_decay: float = 0.0
    momentum: float = 0.0
    grad_clip_norm: float = 10.0

    def build(self, params: Iterable[torch.nn.Parameter]) -> torch.optim.Optimizer:
        return torch.optim.RMSprop(
            params,
            lr=self.lr,
            alpha=self.alpha,
            eps=self.eps,
            weight_decay=self.weight_decay,
            momentum=self.momentum,
        )


def build_optimizer(
    params: Iterable[torch.nn.Parameter], preset: OptimizerConfig, flush_denormals: bool = False
) -> torch.optim.Optimizer:
    """The optimizer of `preset`. Adam is built fused: LeRobot's `AdamConfig.build` loops over
    the parameters, which is most of a step on the CPU for the small models here (the diffusion
    policy's timestep tables are 85 % of its parameters). With `flush_denormals`, its steps
    flush denormal floats (`nn.flush_denormals_in_step`)."""
    if isinstance(preset, AdamConfig):
        optimizer = torch.optim.Adam(
            params,
            lr=preset.lr,
            betas=preset.betas,
            eps=preset.eps,
            weight_decay=preset.weight_decay,
            fused=True,
        )
    else:
        optimizer = preset.build(params)
    return flush_denormals_in_step(optimizer) if flush_denormals else optimizer
