"""The one optimiser builder: a LeRobot optimizer preset (`config.get_optimizer_preset()`) to a
torch optimizer, for the policies and the reward models alike."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import torch
from lerobot.optim.optimizers import AdamConfig, OptimizerConfig

from lerobot_drail.blocks.nn import flush_denormals_in_step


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


def fused_adam_step(optimizer: torch.optim.Optimizer) -> None:
    """`optimizer.step()` for a fused `torch.optim.Adam` whose state exists, by calling its
    kernel (`torch._fused_adam_`) directly: the same kernel on the same tensors, so the same
    numbers, without `Optimizer.step`'s per-call Python (group building, device grouping,
    profiler scope), which costs about as much as the kernel for a model of half a million
    parameters on the CPU. The step hooks (`nn.flush_denormals_in_step`'s) still run. Anything
    else (another optimizer, options the kernel call here does not pass, a parameter without a
    gradient or without state yet) goes through `optimizer.step()`."""
    groups = _fused_adam_groups(optimizer)
    hooks = _step_hooks(optimizer)
    if groups is None or hooks is None:
        optimizer.step()
        return
    pre_hooks, post_hooks = hooks
    for hook in pre_hooks:
        if hook(optimizer, (), {}) is not None:  # a hook that rewrites step()'s arguments
            raise RuntimeError("fused_adam_step does not support step pre-hooks that return arguments")
    with torch.no_grad():
        for group, (params, grads, exp_avgs, exp_avg_sqs, steps) in groups:
            beta1, beta2 = group["betas"]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                params,
                grads,
                exp_avgs,
                exp_avg_sqs,
                [],
                steps,
                amsgrad=False,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )
    for hook in post_hooks:
        hook(optimizer, (), {})


def _fused_adam_groups(optimizer: torch.optim.Optimizer) -> list | None:
    """Per param group: (group, (params, grads, exp_avgs, exp_avg_sqs, steps)) where
    `fused_adam_step` can call the kernel, else None. (`fused=True` has already checked the
    parameters' devices and dtypes; one kernel call takes one device and dtype.)"""
    if type(optimizer) is not torch.optim.Adam or not hasattr(torch, "_fused_adam_"):
        return None
    if (
        getattr(optimizer, "grad_scale", None) is not None
        or getattr(optimizer, "found_inf", None) is not None
    ):
        return None
    groups = []
    for group in optimizer.param_groups:
        if not group.get("fused") or any(group.get(key) for key in _UNSUPPORTED_OPTIONS):
            return None
        if isinstance(group["lr"], torch.Tensor) or any(isinstance(b, torch.Tensor) for b in group["betas"]):
            return None
        params, grads, exp_avgs, exp_avg_sqs, steps = [], [], [], [], []
        for param in group["params"]:
            state = optimizer.state.get(param)
            if not state or param.grad is None:
                return None
            params.append(param)
            grads.append(param.grad)
            exp_avgs.append(state["exp_avg"])
            exp_avg_sqs.append(state["exp_avg_sq"])
            steps.append(state["step"])
        if params and any(p.dtype != params[0].dtype or p.device != params[0].device for p in params):
            return None
        groups.append((group, (params, grads, exp_avgs, exp_avg_sqs, steps)))
    return groups


_UNSUPPORTED_OPTIONS = ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")


def _step_hooks(optimizer: torch.optim.Optimizer) -> tuple[list, list] | None:
    """The step pre- and post-hooks in `Optimizer.step`'s order (global pre, own pre; own post,
    global post), or None where torch keeps them elsewhere than this was written for."""
    from torch.optim import optimizer as optimizer_module

    global_pre = getattr(optimizer_module, "_global_optimizer_pre_hooks", None)
    global_post = getattr(optimizer_module, "_global_optimizer_post_hooks", None)
    own_pre = getattr(optimizer, "_optimizer_step_pre_hooks", None)
    own_post = getattr(optimizer, "_optimizer_step_post_hooks", None)
    if any(not isinstance(hooks, dict) for hooks in (global_pre, global_post, own_pre, own_post)):
        return None
    return [*global_pre.values(), *own_pre.values()], [*own_post.values(), *global_post.values()]
