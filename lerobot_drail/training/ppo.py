"""PPO: generalised advantage estimation, the clipped losses and the update (CleanRL-style)."""

from __future__ import annotations

import functools
from collections.abc import Callable

import torch

from lerobot_drail.blocks.nn import RunningMeanStd
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.training.config import PPOHyperparameters
from lerobot_drail.training.fused_ppo import FusedPPOStep, unsupported_reason
from lerobot_drail.training.rollout import Rollout


@torch.no_grad()
def scale_by_return_std(
    rewards: torch.Tensor,
    done: torch.Tensor,
    running_return: torch.Tensor,
    normalizer: RunningMeanStd,
    gamma: float,
) -> torch.Tensor:
    """Rewards (T, N) divided by the running std of the per-env discounted reward return.

    No centring. `running_return` (N) carries each env's discounted return across rollouts and
    is reset where `done`; it and `normalizer` are updated in place."""
    scaled = torch.empty_like(rewards)
    for t in range(rewards.shape[0]):
        running_return.mul_(gamma).add_(rewards[t])
        normalizer.update(running_return)
        scaled[t] = normalizer.scale(rewards[t])
        running_return.mul_(1.0 - done[t])
    return scaled


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    done: torch.Tensor,
    bootstrap: torch.Tensor,
    last_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns, both (T, N).

    `done[t]` ends the episode after step t; `bootstrap[t]` = V(final obs) for steps truncated
    by the time limit (0 elsewhere), so a truncated step still sees gamma * V(s_T).
    """
    not_done = 1.0 - done
    next_values = torch.cat([values[1:], last_value[None]])
    rewards = rewards + gamma * bootstrap
    delta = rewards + gamma * next_values * not_done - values
    decay = gamma * gae_lambda * not_done
    advantages = torch.empty_like(rewards)
    # Only the recursion is sequential: one multiply-add per step, written in place (the same
    # arithmetic, in the same order, as computing each step's delta inside the loop).
    gae = torch.zeros_like(last_value)
    for delta_t, decay_t, out in zip(
        reversed(delta.unbind(0)), reversed(decay.unbind(0)), reversed(advantages.unbind(0)), strict=True
    ):
        gae = torch.mul(decay_t, gae, out=out).add_(delta_t)
    return advantages, advantages + values


def ppo_loss(
    policy: PPOPolicy,
    obs: torch.Tensor,
    actions: torch.Tensor,
    old_log_probs: torch.Tensor,
    old_values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    hp: PPOHyperparameters,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Clipped surrogate + (clipped) value loss - entropy bonus for one minibatch.

    Only the loss terms and the minibatch KL (for `target_kl`) are returned as statistics: the
    update loop is dominated by per-op overhead, so diagnostics are computed once after the
    update (`update_diagnostics`)."""
    mean, values = policy.forward_normalized(obs)
    log_probs = policy.log_prob(mean, actions)
    log_ratio = log_probs - old_log_probs
    ratio = log_ratio.exp()
    policy_loss = torch.max(
        -advantages * ratio, -advantages * ratio.clamp(1 - hp.clip_range, 1 + hp.clip_range)
    ).mean()
    if hp.clip_value_loss:
        clipped = old_values + (values - old_values).clamp(-hp.clip_range, hp.clip_range)
        value_loss = 0.5 * torch.max((values - returns).square(), (clipped - returns).square()).mean()
    else:
        value_loss = 0.5 * (values - returns).square().mean()
    entropy = policy.entropy()
    loss = policy_loss + hp.value_coef * value_loss - hp.entropy_coef * entropy
    minibatch_kl = ((ratio - 1) - log_ratio).mean()
    return loss, {
        "policy_loss": policy_loss.detach(),
        "value_loss": value_loss.detach(),
        "minibatch_kl": minibatch_kl.detach(),
    }


def ppo_update(
    policy: PPOPolicy,
    optimizer: torch.optim.Optimizer,
    rollout: Rollout,
    hp: PPOHyperparameters,
    loss_fn: Callable[..., tuple[torch.Tensor, dict[str, torch.Tensor]]] = ppo_loss,
    compile: bool = False,
) -> dict[str, float]:
    """GAE on the rollout's (relabelled) rewards, then n_epochs x n_minibatches PPO steps
    (fewer epochs when `hp.target_kl` stops the update early; `epochs` reports how many ran).

    With `hp.fused_update`, `loss_fn` left at `ppo_loss` and a policy and optimizer that
    `fused_ppo.FusedPPOStep` supports (state policies with Adam), each step is the fused one;
    otherwise autograd's step on `loss_fn`. `compile` torch.compiles the fused step, or else
    `ppo_loss` (a custom `loss_fn` is used as given)."""
    advantages, returns = compute_gae(
        rollout.rewards,
        rollout.values,
        rollout.done,
        rollout.bootstrap,
        rollout.last_value,
        hp.gamma,
        hp.gae_lambda,
    )
    obs, actions = rollout.flat("obs"), rollout.flat("actions")
    old_log_probs, old_values = rollout.flat("log_probs"), rollout.flat("values")
    advantages, returns = advantages.reshape(-1), returns.reshape(-1)
    if hp.normalize_advantages:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    batch = obs.shape[0]
    minibatch = batch // hp.n_minibatches
    if loss_fn is ppo_loss:
        if hp.fused_update and unsupported_reason(policy, optimizer) is None:
            return _fused_update(
                policy, optimizer, hp, obs, actions, old_log_probs, old_values, advantages, returns, compile
            )
        if compile:
            loss_fn = _compiled_ppo_loss()
    params = [p for p in policy.parameters() if p.requires_grad]
    # Pixel observations (uint8 frames) cannot join the float table: gathered per minibatch.
    image_obs = obs.dim() > 2
    # One gather per epoch instead of six per minibatch (per-op overhead dominates here).
    columns = [
        *([] if image_obs else [obs]),
        actions,
        old_log_probs[:, None],
        old_values[:, None],
        advantages[:, None],
        returns[:, None],
    ]
    widths = [c.shape[1] for c in columns]
    table = torch.cat(columns, dim=1)
    totals: dict[str, torch.Tensor] = {}
    epochs = 0
    for _ in range(hp.n_epochs):
        epochs += 1
        epoch_kl = totals.get("minibatch_kl", 0.0)
        order = torch.randperm(batch)
        shuffled = table[order]
        for start in range(0, batch, minibatch):
            parts = shuffled[start : start + minibatch].split(widths, dim=1)
            if image_obs:
                parts = (obs[order[start : start + minibatch]], *parts)
            mb_obs, mb_actions, mb_lp, mb_v, mb_adv, mb_ret = parts
            loss, stats = loss_fn(
                policy, mb_obs, mb_actions, mb_lp[:, 0], mb_v[:, 0], mb_adv[:, 0], mb_ret[:, 0], hp
            )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, policy.config.grad_clip_norm, foreach=True)
            optimizer.step()
            for key, value in stats.items():
                totals[key] = totals.get(key, 0.0) + value
        if hp.target_kl is not None:
            epoch_kl = float(totals["minibatch_kl"] - epoch_kl) / hp.n_minibatches
            if epoch_kl > hp.target_kl:
                break
    n_updates = epochs * hp.n_minibatches
    stats = {key: float(value) / n_updates for key, value in totals.items()}
    return stats | {"epochs": epochs} | update_diagnostics(policy, obs, actions, old_log_probs, hp.clip_range)


@functools.cache
def _compiled_ppo_loss() -> Callable[..., tuple[torch.Tensor, dict[str, torch.Tensor]]]:
    return torch.compile(ppo_loss, dynamic=False)


def _fused_update(
    policy: PPOPolicy,
    optimizer: torch.optim.Optimizer,
    hp: PPOHyperparameters,
    obs: torch.Tensor,
    actions: torch.Tensor,
    old_log_probs: torch.Tensor,
    old_values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    compile: bool,
) -> dict[str, float]:
    """`ppo_update`'s epochs with `FusedPPOStep` (state policies): the same shuffles (one
    `randperm` per epoch), minibatches, early stop and statistics."""
    step = FusedPPOStep(policy, optimizer, hp)
    run = step.compiled_step if compile else step
    lp_column, adv_column = step.columns(old_log_probs, advantages, obs.shape[0] // hp.n_minibatches)
    scalars = [lp_column, old_values, adv_column, returns]
    table = torch.cat([obs, actions, *(c[:, None] for c in scalars)], dim=1)
    batch, n_mb = obs.shape[0], hp.n_minibatches
    obs_end, actions_end = obs.shape[1], obs.shape[1] + actions.shape[1]
    epochs = 0
    try:
        for _ in range(hp.n_epochs):
            epochs += 1
            kl_before = step.kl_total()
            shuffled = table[torch.randperm(batch)]
            # Every minibatch's views at once (per-op overhead): the scalar columns as rows.
            rows = shuffled[:, actions_end:].T.contiguous().view(len(scalars), n_mb, -1)
            minibatches = zip(
                shuffled[:, :obs_end].view(n_mb, -1, obs_end).unbind(0),
                shuffled[:, obs_end:actions_end].view(n_mb, -1, actions.shape[1]).unbind(0),
                *(r.unbind(0) for r in rows),
                strict=True,
            )
            for minibatch in minibatches:
                run(*minibatch)
            if hp.target_kl is not None and (step.kl_total() - kl_before) / n_mb > hp.target_kl:
                break
    finally:
        step.close()
    return (
        step.stats()
        | {"epochs": epochs}
        | update_diagnostics(policy, obs, actions, old_log_probs, hp.clip_range)
    )


@torch.no_grad()
def update_diagnostics(
    policy: PPOPolicy,
    obs: torch.Tensor,
    actions: torch.Tensor,
    old_log_probs: torch.Tensor,
    clip_range: float,
) -> dict[str, float]:
    """KL to the rollout policy and the fraction of clipped ratios, over the whole batch."""
    if obs.dim() > 2:  # images: the CNN in chunks, to bound activation memory
        mean = torch.cat([policy.forward_normalized(chunk)[0] for chunk in obs.split(1024)])
    else:
        mean, _ = policy.forward_normalized(obs)
    log_ratio = policy.log_prob(mean, actions) - old_log_probs
    ratio = log_ratio.exp()
    return {
        "approx_kl": ((ratio - 1) - log_ratio).mean().item(),
        "clip_frac": ((ratio - 1).abs() > clip_range).float().mean().item(),
        "entropy": policy.entropy().item(),
        "action_std": policy.log_std.exp().mean().item(),
    }
