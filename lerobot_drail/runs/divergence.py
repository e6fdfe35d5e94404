"""Divergence: a NaN or an infinity in a loss, a gradient, the rewards or the weights of a run.

The training loops check what each phase produced, once per update: the update's statistics
(means over its minibatches, so one non-finite minibatch shows), a model's weights and last
gradients (`check_update`) and the rewards (`check_rewards`), each in one `isfinite` over
per-tensor sums (`all_finite`). A `DivergenceError` stops the run before anything of the
diverged unit is logged or saved, and `runs.checkpoint.save_checkpoint` refuses non-finite tensors as
well (`nonfinite_tensors`), so a run folder never holds them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import torch


class DivergenceError(ArithmeticError):
    """Training produced a NaN or an infinity; nothing of the diverged update was saved."""


def all_finite(tensors: Iterable[torch.Tensor]) -> bool:
    """Whether every element of the floating-point `tensors` (of one device) is finite: one sum
    per tensor and one `isfinite` over the sums, a few times cheaper than `isfinite` over every
    element. A NaN or an infinity makes its tensor's sum non-finite; so does a sum beyond the
    dtype's range (3e38 in float32), which no trained weight or gradient reaches."""
    sums = [t.detach().sum() for t in tensors if t.is_floating_point()]
    return not sums or bool(torch.isfinite(torch.stack(sums)).all())


def nonfinite_stats(stats: Mapping[str, Any]) -> list[str]:
    """`name (value)` for each float statistic that is NaN or infinite."""
    return [f"{k} ({v})" for k, v in stats.items() if isinstance(v, float) and not math.isfinite(v)]


def check_update(update: str, stats: Mapping[str, Any], name: str, model: torch.nn.Module) -> None:
    """Raise `DivergenceError` if a statistic of `update` (e.g. "the PPO update"), the last
    gradients of `model` (called `name`) or its weights are not finite, naming each."""
    params = list(model.parameters())
    stats_bad = nonfinite_stats(stats)
    problems = stats_bad[:3] + ([f"{len(stats_bad) - 3} more statistics"] if len(stats_bad) > 3 else [])
    tensors = [
        part
        for part, finite in (
            ("gradients", all_finite(p.grad for p in params if p.grad is not None)),
            ("weights", all_finite(params)),
        )
        if not finite
    ]
    if tensors:
        problems.append(f"{name} {' and '.join(tensors)}")
    if problems:
        listed = problems[0] if len(problems) == 1 else f"{', '.join(problems[:-1])} and {problems[-1]}"
        raise DivergenceError(f"{update} left non-finite {listed}")


def check_rewards(what: str, rewards: torch.Tensor) -> None:
    """Raise `DivergenceError` if any of `rewards` (e.g. "the relabelled rewards") is not finite."""
    if not all_finite([rewards]):
        raise DivergenceError(f"{what} are not finite")


def nonfinite_tensors(tensors: Mapping[str, torch.Tensor]) -> list[str]:
    """The names of the floating-point `tensors` that hold a NaN or an infinity."""
    return [k for k, t in tensors.items() if t.is_floating_point() and not bool(torch.isfinite(t).all())]
