"""The PPO minibatch step of a state (MLP) policy, written out by hand.

`ppo_update`'s autograd step costs about 190 top-level ATen operations per minibatch (forward,
the autograd graph, `clip_grad_norm_`, the optimizer), each microseconds of dispatch on the CPU
for tensors of a few thousand elements. `FusedPPOStep` computes the same step in about 70, views
included:

- the parameters, their gradients and the Adam moments live in one flat buffer each for the
  duration of an update (copied in from the policy and the optimizer's state at the start and
  back at the end), so the gradient norm is one reduction and the Adam step one fused kernel;
- the actor and value heads are one batched matmul over a (2, hidden, max(action_dim, 1))
  block of that buffer (the unused entries are zero and have zero gradient, so they stay zero);
- the gradient of `ppo_loss` is written out (the twin MLP's backward, the clipped surrogate's
  and the clipped value loss's masks, the log-std's closed form) and the statistics are
  accumulated as one matrix-vector product per step.

The numbers are those of the autograd step up to float rounding (the tests bound the
difference); the optimizer's `state_dict` holds the same entries as after `optimizer.step()`.
`FusedPPOStep.compiled_step` is the same step as one torch.compile'd function
(`TrainConfig.compile`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import torch

from lerobot_drail.policies.ppo.modeling_ppo import LOG_SQRT_2PI, PPOPolicy
from lerobot_drail.training.config import PPOHyperparameters

_ACTIVATIONS = ("tanh", "relu")
_ADAM_STATE = ("step", "exp_avg", "exp_avg_sq")


def unsupported_reason(policy: PPOPolicy, optimizer: torch.optim.Optimizer) -> str | None:
    """Why `FusedPPOStep` cannot train `policy` with `optimizer`, or None when it can.

    It needs a state policy (no image encoder) with a tanh or relu trunk, float32 CPU parameters
    without gradient hooks, and a plain `torch.optim.Adam` or `AdamW` (amsgrad and weight decay
    allowed; not maximize, differentiable or capturable, no step hooks) holding exactly the
    policy's parameters in one group, with no state or the state of equal steps on all."""
    if policy.encoder is not None:
        return "the policy has an image encoder"
    if policy.config.activation not in _ACTIVATIONS:
        return f"activation {policy.config.activation!r}"
    params = list(policy.parameters())
    if any(p.dtype != torch.float32 or p.device.type != "cpu" or not p.requires_grad for p in params):
        return "parameters that are not trainable float32 CPU tensors"
    if any(p._backward_hooks or getattr(p, "_post_accumulate_grad_hooks", None) for p in params):
        return "parameter gradient hooks"
    if type(optimizer) not in (torch.optim.Adam, torch.optim.AdamW):
        return f"optimizer {type(optimizer).__name__}"
    if len(optimizer.param_groups) != 1:
        return "several parameter groups"
    group = optimizer.param_groups[0]
    if {id(p) for p in group["params"]} != {id(p) for p in params} or len(group["params"]) != len(params):
        return "the optimizer does not hold exactly the policy's parameters"
    if group["maximize"] or group["differentiable"] or group["capturable"]:
        return "maximize, differentiable or capturable Adam"
    if any(isinstance(group[k], torch.Tensor) for k in ("lr", "eps", "weight_decay")) or any(
        isinstance(b, torch.Tensor) for b in group["betas"]
    ):
        return "tensor-valued optimizer hyperparameters"
    from torch.optim.optimizer import _global_optimizer_post_hooks, _global_optimizer_pre_hooks

    if (
        optimizer._optimizer_step_pre_hooks
        or optimizer._optimizer_step_post_hooks
        or _global_optimizer_pre_hooks
        or _global_optimizer_post_hooks
    ):
        return "optimizer step hooks"
    states = [optimizer.state[p] for p in params if p in optimizer.state]
    if states:
        keys = (*_ADAM_STATE, "max_exp_avg_sq") if group["amsgrad"] else _ADAM_STATE
        if len(states) != len(params) or any(set(s) != set(keys) for s in states):
            return "partial or unexpected optimizer state"
        steps = [s["step"] for s in states]
        if any(not isinstance(t, torch.Tensor) or t.dtype != torch.float32 for t in steps):
            return "optimizer steps that are not float32 tensors"
        if len({float(t) for t in steps}) != 1:
            return "parameters at different optimizer steps"
    return None


class _Blocks:
    """Views of one flat buffer laid out as the fused step computes with it."""

    def __init__(self, flat: torch.Tensor, dims: list[int], action_dim: int):
        self.weights: list[torch.Tensor] = []
        self.biases: list[torch.Tensor] = []
        offset = 0

        def take(*shape: int) -> torch.Tensor:
            nonlocal offset
            n = math.prod(shape)
            view = flat[offset : offset + n].view(shape)
            offset += n
            return view

        for fan_in, fan_out in zip(dims[:-1], dims[1:], strict=True):
            self.weights.append(take(2, fan_in, fan_out))
            self.biases.append(take(2, 1, fan_out))
        width = max(action_dim, 1)
        self.head_weight = take(2, dims[-1], width)  # [0]: action head^T, [1][:, :1]: value head^T
        self.head_bias = take(2, 1, width)
        self.log_std = take(action_dim)
        assert offset == flat.numel()
        self.action_dim = action_dim

    @staticmethod
    def size(dims: list[int], action_dim: int) -> int:
        width = max(action_dim, 1)
        trunk = sum(2 * (i + 1) * o for i, o in zip(dims[:-1], dims[1:], strict=True))
        return trunk + 2 * (dims[-1] + 1) * width + action_dim

    def param_views(self, policy: PPOPolicy) -> dict[int, torch.Tensor]:
        """id(parameter) -> the view of this buffer with that parameter's shape."""
        a = self.action_dim
        views = {id(policy.log_std): self.log_std}
        for p, view in zip(policy.trunks.weights, self.weights, strict=True):
            views[id(p)] = view
        for p, view in zip(policy.trunks.biases, self.biases, strict=True):
            views[id(p)] = view
        views[id(policy.action_head.weight)] = self.head_weight[0, :, :a].T
        views[id(policy.action_head.bias)] = self.head_bias[0, 0, :a]
        views[id(policy.value_head.weight)] = self.head_weight[1, :, :1].T
        views[id(policy.value_head.bias)] = self.head_bias[1, 0, :1]
        return views


class FusedPPOStep:
    """The minibatch steps of one `ppo_update` for a state policy and its Adam optimizer.

    Construction copies the parameters and the optimizer state (initialised as Adam would on
    its first step) into flat buffers; each call is one minibatch step of `ppo_loss`'s
    gradient, `clip_grad_norm_` and `optimizer.step()`; `close()` copies the parameters, the
    last clipped gradients and the optimizer state back. The advantage and old-log-prob
    columns of the minibatch table are transformed first (`columns`)."""

    def __init__(self, policy: PPOPolicy, optimizer: torch.optim.Optimizer, hp: PPOHyperparameters):
        reason = unsupported_reason(policy, optimizer)
        if reason is not None:
            raise ValueError(f"the fused PPO step does not support this policy or optimizer: {reason}")
        self.policy, self.optimizer, self.hp = policy, optimizer, hp
        group = optimizer.param_groups[0]
        self.params: list[torch.nn.Parameter] = list(group["params"])
        self.amsgrad = bool(group["amsgrad"])
        self.adam = torch._fused_adamw_ if group.get("decoupled_weight_decay", False) else torch._fused_adam_
        self.adam_kwargs = {
            "lr": float(group["lr"]),
            "beta1": float(group["betas"][0]),
            "beta2": float(group["betas"][1]),
            "weight_decay": float(group["weight_decay"]),
            "eps": float(group["eps"]),
            "amsgrad": self.amsgrad,
            "maximize": False,
        }
        self.activation = policy.config.activation
        self.max_norm = float(policy.config.grad_clip_norm)
        trunks = policy.trunks
        dims = [trunks.weights[0].shape[1], *(w.shape[2] for w in trunks.weights)]
        self.action_dim = policy.log_std.shape[0]
        n = _Blocks.size(dims, self.action_dim)
        self.flat = torch.zeros(n)
        self.grad = torch.zeros(n)
        self.moments = [torch.zeros(n) for _ in range(3 if self.amsgrad else 2)]
        self.p = _Blocks(self.flat, dims, self.action_dim)
        # Views of the flat buffer, so they follow its in-place updates.
        self.weights_t = [w.transpose(1, 2) for w in self.p.weights]
        self.head_weight_t = self.p.head_weight.transpose(1, 2)
        self.g = _Blocks(self.grad, dims, self.action_dim)
        self.views = [
            self.p.param_views(policy),
            *(_Blocks(m, dims, self.action_dim).param_views(policy) for m in self.moments),
        ]
        self.grad_views = self.g.param_views(policy)
        self.state_keys = ["exp_avg", "exp_avg_sq", *(["max_exp_avg_sq"] if self.amsgrad else [])]
        with torch.no_grad():
            for p in self.params:
                self.views[0][id(p)].copy_(p)
            # Without state (before the first step) the moments stay zero, as Adam creates them.
            if self.params[0] in optimizer.state:
                for p in self.params:
                    state = optimizer.state[p]
                    for key, views in zip(self.state_keys, self.views[1:], strict=True):
                        views[id(p)].copy_(state[key])
                self.step_count = optimizer.state[self.params[0]]["step"].clone()
            else:
                self.step_count = torch.tensor(0.0, dtype=torch.float32)
        moments = [[m] for m in self.moments]
        self.adam_tensors = (
            [self.flat],
            [self.grad],
            *moments,
            *([[]] if not self.amsgrad else []),
            [self.step_count],
        )
        k = self.adam_kwargs
        self.spec = _Spec(
            tuple(dims),
            self.action_dim,
            self.activation == "tanh",
            float(hp.clip_range),
            bool(hp.clip_value_loss),
            float(hp.value_coef),
            float(hp.entropy_coef),
            self.max_norm,
            k["beta1"],
            k["beta2"],
            k["eps"],
            k["weight_decay"],
            bool(group.get("decoupled_weight_decay", False)),
            self.amsgrad,
        )
        self.lr = torch.tensor(k["lr"])  # a tensor, so a new learning rate does not recompile
        self.totals = torch.zeros(3)  # summed per-sample policy-loss, squared value error, KL terms
        self.batch = 0  # the minibatch size (that of the first step)
        self._buffer_batch = 0
        self.n_steps = 0

    def columns(
        self, old_log_probs: torch.Tensor, advantages: torch.Tensor, minibatch_size: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The minibatch table's log-prob and advantage columns in the form the step takes:
        -old_log_prob - action_dim * log(sqrt(2 pi)) and -advantage / minibatch_size (the
        clipped surrogate's per-sample gradient scale)."""
        return -old_log_probs - self.action_dim * LOG_SQRT_2PI, advantages * (-1.0 / minibatch_size)

    def _buffers(self, batch: int) -> None:
        """Per-sample work tensors of one minibatch size."""
        if self._buffer_batch == batch:
            return
        self._buffer_batch = batch
        width = max(self.action_dim, 1)
        # Gradient of the loss w.r.t. the heads' outputs; the unused entries stay zero.
        self.d_heads = torch.zeros(2, batch, width)
        self.d_mean = self.d_heads[0, :, : self.action_dim]
        self.d_value = self.d_heads[1, :, 0]
        self.terms = torch.empty(3, batch)
        self.term_views = self.terms.unbind(0)
        self.ones = torch.ones(batch)
        self.entropy_grad = torch.full((self.action_dim,), -self.hp.entropy_coef)

    @torch.no_grad()
    def backward(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        lp_column: torch.Tensor,
        old_values: torch.Tensor,
        adv_column: torch.Tensor,
        returns: torch.Tensor,
    ) -> None:
        """`ppo_loss`'s gradient for one minibatch (its columns as `columns` makes them) into the
        flat gradient buffer, unclipped, and the minibatch's statistics into the running totals."""
        hp, p, g = self.hp, self.p, self.g
        batch = self.batch = obs.shape[0]
        self._buffers(batch)
        tanh = self.activation == "tanh"
        act = torch.tanh if tanh else torch.relu
        # Forward: the twin trunks, then both heads in one batched matmul.
        hs = [obs.expand(2, *obs.shape)]
        for w, b in zip(p.weights, p.biases, strict=True):
            hs.append(act(torch.baddbmm(b, hs[-1], w)))
        heads = torch.baddbmm(p.head_bias, hs[-1], p.head_weight)
        mean, values = heads[0, :, : self.action_dim], heads[1, :, 0]
        log_std = p.log_std
        inv_std = torch.exp(-log_std)
        z = (actions - mean) * inv_std
        z_sq = z.square()
        log_ratio = torch.add(lp_column, z_sq.sum(-1), alpha=-0.5).sub_(log_std.sum())
        ratio = log_ratio.exp()
        # Clipped surrogate: adv_column = -advantage / batch, so these are the loss terms / batch.
        surrogate = adv_column * ratio
        clipped = adv_column * ratio.clamp(1 - hp.clip_range, 1 + hp.clip_range)
        t_policy, t_value, t_kl = self.term_views
        torch.maximum(surrogate, clipped, out=t_policy)
        d_log_prob = surrogate * (surrogate >= clipped)  # d loss / d ratio * ratio
        torch.sub(ratio, 1, out=t_kl).sub_(log_ratio)
        # Value loss: 0.5 * mean(max(err^2, clipped err^2)), or 0.5 * mean(err^2).
        error = values - returns
        if hp.clip_value_loss:
            delta = values - old_values
            delta_clipped = delta.clamp(-hp.clip_range, hp.clip_range)
            error_clipped = (old_values + delta_clipped).sub_(returns)
            sq, sq_clipped = error.square(), error_clipped.square()
            torch.maximum(sq, sq_clipped, out=t_value)
            d_value = torch.where(sq >= sq_clipped, error, error_clipped * (delta_clipped == delta))
        else:
            torch.square(error, out=t_value)
            d_value = error
        torch.mul(d_value, hp.value_coef / batch, out=self.d_value)
        # log N(a; mean, std): d/d mean = z / std, d/d log_std = z^2 - 1 (per sample).
        torch.mul(z * inv_std, d_log_prob[:, None], out=self.d_mean)
        torch.addmv(self.entropy_grad, z_sq.sub_(1).T, d_log_prob, out=g.log_std)
        # Backward through the heads and the trunks.
        d_out = self.d_heads
        torch.bmm(hs[-1].transpose(1, 2), d_out, out=g.head_weight)
        torch.sum(d_out, 1, keepdim=True, out=g.head_bias)
        d_h = torch.bmm(d_out, self.head_weight_t)
        for i in range(len(p.weights) - 1, -1, -1):
            h = hs[i + 1]
            d_z = (
                torch.ops.aten.tanh_backward(d_h, h) if tanh else torch.ops.aten.threshold_backward(d_h, h, 0)
            )
            torch.bmm(hs[i].transpose(1, 2), d_z, out=g.weights[i])
            torch.sum(d_z, 1, keepdim=True, out=g.biases[i])
            if i:
                d_h = torch.bmm(d_z, self.weights_t[i])
        self.totals.addmv_(self.terms, self.ones)

    @torch.no_grad()
    def compiled_step(self, *minibatch: torch.Tensor) -> None:
        """`backward` and `optimizer_step` as one torch.compile'd function (`_step_math`, with
        Adam's update written out); compiled on the first call (tens of seconds, a C++ compiler)."""
        self.batch = minibatch[0].shape[0]
        _compiled_step_math()(
            self.flat, self.grad, *self.moments, self.step_count, self.lr, self.totals, *minibatch, self.spec
        )
        self.n_steps += 1

    @torch.no_grad()
    def optimizer_step(self) -> None:
        """`clip_grad_norm_` (global 2-norm, coefficient max_norm / (norm + 1e-6), at most 1)
        on the flat gradient, then Adam's fused kernel on the flat buffers."""
        total_norm = torch.linalg.vector_norm(self.grad)
        # As clip_grad_norm_: max_norm / (norm + 1e-6) is reciprocal() * max_norm in torch.
        coef = total_norm.add_(1e-6).reciprocal_().mul_(self.max_norm).clamp_(max=1.0)
        self.grad.mul_(coef)
        self.step_count.add_(1)
        self.adam(*self.adam_tensors, **self.adam_kwargs)
        self.n_steps += 1

    def __call__(self, *minibatch: torch.Tensor) -> None:
        """One minibatch step: `backward(*minibatch)`, then `optimizer_step()`."""
        self.backward(*minibatch)
        self.optimizer_step()

    def kl_total(self) -> float:
        """Sum of the minibatch KL estimates so far (as `ppo_update` sums the minibatch means)."""
        return float(self.totals[2]) / self.batch if self.batch else 0.0

    def stats(self) -> dict[str, float]:
        """Mean minibatch policy loss, value loss and KL over the steps so far."""
        n = max(self.n_steps, 1)
        policy, value, kl = self.totals.tolist()
        batch = self.batch or 1
        return {
            "policy_loss": policy / n,
            "value_loss": 0.5 * value / (batch * n),
            "minibatch_kl": kl / (batch * n),
        }

    def gradients(self) -> dict[int, torch.Tensor]:
        """id(parameter) -> its gradient in the flat buffer (a view with the parameter's shape)."""
        return self.grad_views

    @torch.no_grad()
    def close(self) -> None:
        """Copy the parameters, the last (clipped) gradients and the optimizer state back; the
        state is created, as Adam's first step creates it, where there was none."""
        if not self.n_steps:
            return
        for p in self.params:
            key = id(p)
            p.copy_(self.views[0][key])
            p.grad = self.grad_views[key].clone(memory_format=torch.contiguous_format)
            state = self.optimizer.state[p]
            if not state:
                state["step"] = torch.tensor(0.0, dtype=torch.float32)
                for name in self.state_keys:
                    state[name] = torch.zeros_like(p, memory_format=torch.preserve_format)
            state["step"].copy_(self.step_count)
            for name, views in zip(self.state_keys, self.views[1:], strict=True):
                state[name].copy_(views[key])


class _Spec(NamedTuple):
    """The constants of `_step_math` (torch.compile guards on them)."""

    dims: tuple[int, ...]
    action_dim: int
    tanh: bool
    clip_range: float
    clip_value_loss: bool
    value_coef: float
    entropy_coef: float
    max_norm: float
    beta1: float
    beta2: float
    eps: float
    weight_decay: float
    decoupled_weight_decay: bool
    amsgrad: bool


@functools.cache
def _compiled_step_math() -> Callable[..., None]:
    return torch.compile(_step_math, dynamic=False, fullgraph=True)


def _step_math(
    flat: torch.Tensor,
    grad: torch.Tensor,
    exp_avg: torch.Tensor,
    exp_avg_sq: torch.Tensor,
    *rest: torch.Tensor | _Spec,
) -> None:
    """`FusedPPOStep.backward` + `optimizer_step` without `out=` arguments or the fused Adam
    kernel, for torch.compile: the same formulas, every buffer updated in place. `rest` is
    ([max_exp_avg_sq,] step, lr, totals, *minibatch, spec)."""
    *tensors, spec = rest
    max_exp_avg_sq = tensors.pop(0) if spec.amsgrad else None
    step, lr, totals, obs, actions, lp_column, old_values, adv_column, returns = tensors
    p = _Blocks(flat, list(spec.dims), spec.action_dim)
    a = spec.action_dim
    batch = obs.shape[0]
    act = torch.tanh if spec.tanh else torch.relu
    hs = [obs.expand(2, *obs.shape)]
    for w, b in zip(p.weights, p.biases, strict=True):
        hs.append(act(torch.baddbmm(b, hs[-1], w)))
    heads = torch.baddbmm(p.head_bias, hs[-1], p.head_weight)
    mean, values = heads[0, :, :a], heads[1, :, 0]
    inv_std = torch.exp(-p.log_std)
    z = (actions - mean) * inv_std
    z_sq = z.square()
    log_ratio = torch.add(lp_column, z_sq.sum(-1), alpha=-0.5) - p.log_std.sum()
    ratio = log_ratio.exp()
    surrogate = adv_column * ratio
    clipped = adv_column * ratio.clamp(1 - spec.clip_range, 1 + spec.clip_range)
    d_log_prob = surrogate * (surrogate >= clipped)
    error = values - returns
    if spec.clip_value_loss:
        delta = values - old_values
        delta_clipped = delta.clamp(-spec.clip_range, spec.clip_range)
        error_clipped = old_values + delta_clipped - returns
        sq, sq_clipped = error.square(), error_clipped.square()
        value_term = torch.maximum(sq, sq_clipped)
        d_value = torch.where(sq >= sq_clipped, error, error_clipped * (delta_clipped == delta))
    else:
        value_term = error.square()
        d_value = error
    d_value = torch.nn.functional.pad((d_value * (spec.value_coef / batch))[:, None], (0, max(a, 1) - 1))
    d_out = torch.stack([z * inv_std * d_log_prob[:, None], d_value])
    g_log_std = ((z_sq - 1) * d_log_prob[:, None]).sum(0) - spec.entropy_coef
    heads_grads = [torch.bmm(hs[-1].transpose(1, 2), d_out), d_out.sum(1, keepdim=True), g_log_std]
    d_h = torch.bmm(d_out, p.head_weight.transpose(1, 2))
    trunk: list[torch.Tensor] = []
    for i in range(len(p.weights) - 1, -1, -1):
        h = hs[i + 1]
        d_z = (
            torch.ops.aten.tanh_backward(d_h, h)
            if spec.tanh
            else torch.ops.aten.threshold_backward(d_h, h, 0)
        )
        trunk = [torch.bmm(hs[i].transpose(1, 2), d_z), d_z.sum(1, keepdim=True), *trunk]
        if i:
            d_h = torch.bmm(d_z, p.weights[i].transpose(1, 2))
    g = torch.cat([t.reshape(-1) for t in (*trunk, *heads_grads)])
    terms = torch.stack([torch.maximum(surrogate, clipped), value_term, (ratio - 1) - log_ratio])
    totals.add_(terms.sum(1))
    coef = ((torch.linalg.vector_norm(g) + 1e-6).reciprocal() * spec.max_norm).clamp(max=1.0)
    g = g * coef
    grad.copy_(g)
    # Adam (torch.optim.Adam / AdamW's update, with their bias corrections).
    step.add_(1)
    param = flat
    if spec.weight_decay:
        if spec.decoupled_weight_decay:
            param = param * (1 - lr * spec.weight_decay)
        else:
            g = g + spec.weight_decay * param
    exp_avg.lerp_(g, 1 - spec.beta1)
    exp_avg_sq.mul_(spec.beta2).addcmul_(g, g, value=1 - spec.beta2)
    second = exp_avg_sq
    if max_exp_avg_sq is not None:
        max_exp_avg_sq.copy_(torch.maximum(max_exp_avg_sq, exp_avg_sq))
        second = max_exp_avg_sq
    # The bias corrections in float64, as the fused kernel computes them (1 - 0.999 in float32
    # is 1.3e-5 off).
    step64 = step.double()
    step_size = (lr.double() / (1 - spec.beta1**step64)).float()
    bias_correction2_sqrt = (1 - spec.beta2**step64).sqrt().float()
    denom = second.sqrt() / bias_correction2_sqrt + spec.eps
    flat.copy_(param - step_size * exp_avg / denom)
