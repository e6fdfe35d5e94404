"""The online loop: rollout -> discriminator update -> batched relabel -> PPO.

With a reward model this is adversarial imitation; with `reward_model: null` (and
`policy.type: ppo`) it is plain PPO on the task's own reward, which trains the RL experts.

One adversarial iteration (method-facts sections 1, 3, 5):
1. collect n_envs x n_steps transitions with the current policy (observations normalised with
   the running statistics, which the rollout updates);
2. update the discriminator for one pass over the rollout's agent data in minibatches of
   `batch_size` agent and `batch_size` expert samples (expert states normalised with the same
   running statistics);
3. recompute every reward of the rollout with the updated discriminator in one batched pass
   (plus the optional offset and return-std normalisation);
4. PPO update on those rewards, with the learning rate decayed linearly to zero.
The environment reward is then never used for learning, only reported. Without a reward
model, steps 2-3 become `env_rewards` (the env reward, scaled by the return std).

Models, expert tensors, the rollout buffer and every update live on `policy.device` (cpu by
default); the environments step on the CPU, and the collector moves one batch of
observations to the device and one of actions back per step.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.rewards.factory import make_reward_model
from lerobot.utils.constants import ACTION

from lerobot_drail.blocks.features import observation_features, task_obs_shape
from lerobot_drail.blocks.nn import RunningMeanStd
from lerobot_drail.blocks.optim import build_optimizer
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.rewards.base import AdversarialRewardConfig, AdversarialRewardModel
from lerobot_drail.rewards.diffusion_discriminator import FusedDiscriminatorStep
from lerobot_drail.runs import checkpoint as ckpt
from lerobot_drail.runs.divergence import check_rewards, check_update, nonfinite_tensors
from lerobot_drail.tasks import TaskSpec
from lerobot_drail.training.config import DISCRIMINATOR_STEPS, PPOHyperparameters, TrainConfig
from lerobot_drail.training.ppo import ppo_update, scale_by_return_std
from lerobot_drail.training.rollout import Rollout, RolloutCollector
from lerobot_drail.training.run import TrainingLoop, TrainResult, load_expert, run_training

logger = logging.getLogger(__name__)

# Transitions per reward-model forward when relabelling pixel rollouts.
RELABEL_CHUNK = 512

# One discriminator update on (expert obs, expert actions, agent obs, agent actions), returning
# the update's statistics (floats or 0-d tensors).
DiscriminatorStep = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], dict[str, Any]]


def update_discriminator(
    reward_model: AdversarialRewardModel,
    optimizer: torch.optim.Optimizer,
    expert_obs_n: torch.Tensor,
    expert_actions: torch.Tensor,
    rollout: Rollout,
    step: DiscriminatorStep | None = None,
    action_field: str = "actions",
) -> dict[str, float]:
    """At most one pass over the rollout's agent data, paired with `disc_epochs` shuffled passes
    over the expert set (full minibatches only): min(rollout / batch, disc_epochs x
    floor(N_expert / batch)) steps, as the original code's discriminator loop.

    `step` performs each update (default: `discriminator_step(reward_model, optimizer)`); every
    kind draws the same random numbers. `action_field` names the rollout's agent actions:
    "actions" (stored) or "env_actions" (executed)."""
    batch = reward_model.config.batch_size
    epochs = getattr(reward_model.config, "disc_epochs", 1)
    agent_obs, agent_actions = rollout.flat("obs"), rollout.flat(action_field)
    expert_batches = expert_obs_n.shape[0] // batch
    n_updates = min(agent_obs.shape[0] // batch, epochs * expert_batches)
    agent_order = torch.randperm(agent_obs.shape[0])[: n_updates * batch].view(n_updates, batch)
    passes = max(1, -(-n_updates // max(expert_batches, 1)))  # 1 pass: the same draws as before
    expert_order = torch.cat(
        [torch.randperm(expert_obs_n.shape[0])[: expert_batches * batch] for _ in range(passes)]
    )[: n_updates * batch].view(n_updates, batch)
    step = step or discriminator_step(reward_model, optimizer)
    history: dict[str, list] = {}
    for agent_idx, expert_idx in zip(agent_order, expert_order, strict=True):
        stats = step(
            expert_obs_n[expert_idx],
            expert_actions[expert_idx],
            agent_obs[agent_idx],
            agent_actions[agent_idx],
        )
        for key, value in stats.items():
            history.setdefault(key, []).append(value)
    # The fused step's statistics stay tensors until here: one conversion, not one per step; the
    # sum is the same float64 running sum as over `.item()` values.
    return {key: sum(_as_floats(values)) / max(n_updates, 1) for key, values in history.items()}


def resolve_discriminator_step(cfg: TrainConfig) -> str:
    """`cfg.discriminator_step` with "auto" resolved: "compiled" with `cfg.compile`, else "fused"."""
    if cfg.discriminator_step == "auto":
        return "compiled" if cfg.compile else "fused"
    return cfg.discriminator_step


def discriminator_step(
    reward_model: AdversarialRewardModel, optimizer: torch.optim.Optimizer, kind: str = "fused"
) -> DiscriminatorStep:
    """One discriminator update on (expert obs, expert actions, agent obs, agent actions),
    returning its statistics. `kind` (`TrainConfig.discriminator_step`): "fused" or
    "compiled" give a `FusedDiscriminatorStep` (compiled or not) where the model has one (DRAIL
    and DiffAIL on vectors) and the autograd step elsewhere; "autograd" always gives
    `discriminator_loss_normalized`, `backward` and `optimizer.step()`. ("auto" is resolved
    by `resolve_discriminator_step`.)"""
    if kind not in DISCRIMINATOR_STEPS[1:]:
        raise ValueError(f"discriminator_step must be one of {DISCRIMINATOR_STEPS[1:]}, got {kind!r}")
    if kind != "autograd" and getattr(reward_model, "supports_fused_step", False):
        return FusedDiscriminatorStep(reward_model, optimizer, compile=kind == "compiled")

    def autograd_step(
        expert_obs: torch.Tensor, expert_act: torch.Tensor, agent_obs: torch.Tensor, agent_act: torch.Tensor
    ) -> dict[str, float]:
        loss, stats = reward_model.discriminator_loss_normalized(expert_obs, expert_act, agent_obs, agent_act)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        return stats

    return autograd_step


def _as_floats(values: list) -> list[float]:
    if values and isinstance(values[0], torch.Tensor):
        return torch.stack(values).double().tolist()
    return values


@torch.no_grad()
def relabel_rewards(
    reward_model: AdversarialRewardModel,
    rollout: Rollout,
    running_return: torch.Tensor,
    fused: bool = True,
    action_field: str = "actions",
) -> None:
    """Fill `rollout.rewards` from the reward model in one batched pass.

    With `normalize_reward`, each reward is divided by the running std of the per-env
    discounted reward return (no centring, no clipping); `running_return` carries that
    return across iterations and is updated in place. With `fused` (and a model that supports
    it) the rewards come from `fused_reward_normalized`: the same draws, in cache-sized chunks.
    `action_field` names the actions scored, as in `update_discriminator`.
    """
    obs, actions = rollout.flat("obs"), rollout.flat(action_field)
    if obs.dim() > 2:  # images: chunks bound the U-Net / CNN activation memory
        rewards = torch.cat(
            [
                reward_model.reward_normalized(o, a)
                for o, a in zip(obs.split(RELABEL_CHUNK), actions.split(RELABEL_CHUNK), strict=True)
            ]
        )
    elif fused and getattr(reward_model, "supports_fused_step", False):
        rewards = reward_model.fused_reward_normalized(obs, actions)
    else:
        rewards = reward_model.reward_normalized(obs, actions)
    rewards = rewards.view(rollout.n_steps, rollout.n_envs)
    cfg = reward_model.config
    if cfg.normalize_reward:
        rewards = scale_by_return_std(
            rewards, rollout.done, running_return, reward_model.return_normalizer, cfg.reward_gamma
        )
    rollout.rewards.copy_(rewards)


@torch.no_grad()
def env_rewards(
    rollout: Rollout,
    hp: PPOHyperparameters,
    running_return: torch.Tensor,
    return_normalizer: RunningMeanStd,
) -> None:
    """RL on the task's own reward: `rollout.rewards` = the env rewards, optionally scaled by
    the running std of the discounted return and clipped (`ppo.normalize_env_reward`)."""
    rewards = rollout.env_rewards
    if hp.normalize_env_reward:
        rewards = scale_by_return_std(rewards, rollout.done, running_return, return_normalizer, hp.gamma)
        if hp.env_reward_clip is not None:
            rewards = rewards.clamp(-hp.env_reward_clip, hp.env_reward_clip)
    rollout.rewards.copy_(rewards)


def configure_models(cfg: TrainConfig, task: TaskSpec) -> tuple[PPOPolicy, AdversarialRewardModel | None]:
    """Build the policy and reward model (None for RL on the env reward) for the task's dims, on
    `policy.device` (the reward model's `device` follows it); they share one obs normaliser (the
    identity for pixel tasks, whose frames stay uint8 until they reach a network)."""
    if cfg.policy.type != "ppo":
        raise ValueError(f"the online trainer learns a 'ppo' policy, got policy.type={cfg.policy.type!r}")
    obs_shape = task_obs_shape(task)
    cfg.policy.input_features = observation_features(obs_shape)
    cfg.policy.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(task.action_dim,))}
    device = torch.device(cfg.policy.device)
    if cfg.reward_model is None:
        return PPOPolicy(cfg.policy).to(device), None
    if not isinstance(cfg.reward_model, AdversarialRewardConfig):
        raise ValueError(f"reward_model.type={cfg.reward_model.type!r} is not an adversarial reward model")
    cfg.reward_model.set_dims(obs_shape, task.action_dim)
    cfg.reward_model.obs_clip = cfg.policy.obs_clip
    if cfg.reward_model.device is None:
        cfg.reward_model.device = cfg.policy.device
    policy = PPOPolicy(cfg.policy).to(device)
    reward_model = make_reward_model(cfg.reward_model).to(device)
    reward_model.share_obs_normalizer(policy.obs_normalizer)
    return policy, reward_model


class OnlineLoop(TrainingLoop):
    """The online trainer: one `iteration()` is a rollout, the reward (discriminator update and
    relabelling, or the env reward) and a PPO update; the harness (`run.run_training`) does the
    rest."""

    unit = "iteration"
    step_key = "env_steps"
    state_keys = ("collector",)

    def __init__(self, cfg: TrainConfig, task: TaskSpec):
        self.cfg, self.task, self.hp = cfg, task, cfg.ppo
        hp = cfg.ppo
        self.device = device = torch.device(cfg.policy.device)
        self.expert = (
            load_expert(cfg, task, trim_at_success=task.trims_demos_at_success)
            if cfg.reward_model is not None
            else None
        )
        if self.expert is not None and device.type != "cpu":
            self.expert = dataclasses.replace(
                self.expert, obs=self.expert.obs.to(device), actions=self.expert.actions.to(device)
            )
        self.policy, self.reward_model = configure_models(cfg, task)
        self.envs = task.make_batched_env(hp.n_envs, threads=cfg.env_threads, **cfg.env_options)
        self.collector = RolloutCollector(
            self.envs,
            self.policy,
            hp.n_steps,
            seed=cfg.seed,
            clip_actions=hp.clip_actions,
            bootstrap_truncations=hp.bootstrap_truncations,
        )
        self.policy_optimizer = build_optimizer(
            self.policy.get_optim_params(), cfg.policy.get_optimizer_preset()
        )
        self.optimizers = {"policy": self.policy_optimizer}
        if self.reward_model is not None:
            self.optimizers["reward_model"] = self.reward_model.make_optimizer()
            self.disc_step_kind = resolve_discriminator_step(cfg)
            self.disc_step = discriminator_step(
                self.reward_model, self.optimizers["reward_model"], self.disc_step_kind
            )
            self.reward_action_field = "env_actions" if hp.reward_on_executed_action else "actions"
        # The env reward's return statistics (RL on the env reward); a reward model keeps its own.
        self.env_return_normalizer = RunningMeanStd((), clip=None).to(device)
        self.steps_per_iteration = hp.n_envs * hp.n_steps
        self.n_units = iterations_for(cfg.total_env_steps, hp)
        self.running_return = torch.zeros(hp.n_envs, device=device)
        self.recent: list[dict[str, float]] = []  # the recent episodes behind the train_* metrics
        self.save_every = max(1, cfg.save_every_env_steps // self.steps_per_iteration)
        self.eval_every = (
            cfg.eval.every_env_steps // self.steps_per_iteration if cfg.eval.every_env_steps > 0 else 0
        )

    def steps(self, done: int) -> int:
        return done * self.steps_per_iteration

    env_steps = steps

    def counters(self, done: int) -> dict[str, int]:
        return {"env_steps": self.steps(done), "iteration": done}

    def summary_counters(self, done: int) -> dict[str, int]:
        return {"env_steps": self.steps(done), "iterations": done}

    def _clock(self) -> float:
        """`time.perf_counter()` once the device's queued work has finished: CUDA runs kernels
        asynchronously, so an unsynchronised phase time would hold only their launches."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        return time.perf_counter()

    def iteration(self) -> dict[str, Any]:
        """Rollout -> reward -> PPO update; returns the iteration's metrics record."""
        hp, policy, reward_model, optimizer = self.hp, self.policy, self.reward_model, self.policy_optimizer
        t0 = self._clock()
        if hp.linear_lr_decay:
            optimizer.param_groups[0]["lr"] = self.cfg.policy.optimizer_lr * (1.0 - self.done / self.n_units)
        rollout = self.collector.collect()
        t1 = self._clock()
        if reward_model is None:
            disc_stats: dict[str, float] = {}
            t2 = self._clock()
            env_rewards(rollout, hp, self.running_return, self.env_return_normalizer)
            check_rewards("the env rewards", rollout.rewards)
        else:
            expert_obs_n = policy.obs_normalizer.normalize(self.expert.obs)
            disc_stats = update_discriminator(
                reward_model,
                self.optimizers["reward_model"],
                expert_obs_n,
                self.expert.actions,
                rollout,
                self.disc_step,
                action_field=self.reward_action_field,
            )
            check_update("the discriminator update", disc_stats, "reward model", reward_model)
            t2 = self._clock()
            relabel_rewards(
                reward_model,
                rollout,
                self.running_return,
                fused=self.disc_step_kind != "autograd",
                action_field=self.reward_action_field,
            )
            check_rewards("the relabelled rewards", rollout.rewards)
        t3 = self._clock()
        ppo_stats = ppo_update(policy, optimizer, rollout, hp, compile=self.cfg.compile)
        check_update("the PPO update", ppo_stats, "policy", policy)
        t4 = self._clock()
        self.done += 1
        recent = self.recent = (self.recent + self.collector.episodes.pop())[-100:]
        return {
            **self.counters(self.done),
            "env_steps_per_s": round(self.steps_per_iteration / (t4 - t0), 1),
            "time_rollout_s": round(t1 - t0, 4),
            "time_discriminator_s": round(t2 - t1, 4),
            "time_relabel_s": round(t3 - t2, 4),
            "time_ppo_s": round(t4 - t3, 4),
            "lr": optimizer.param_groups[0]["lr"],
            "reward_mean": rollout.rewards.mean().item(),
            "train_success_rate": _mean([e["success"] for e in recent]),
            "train_episode_length": _mean([e["length"] for e in recent]),
            "train_env_return": _mean([e["return"] for e in recent]),
            **disc_stats,
            **ppo_stats,
        }

    run_unit = iteration

    def postfix(self, record: dict[str, Any]) -> dict[str, str]:
        return {
            "fps": f"{record['env_steps_per_s']:.0f}",
            "train": _train_headline(record, len(self.recent), self.task.success_metric),
        }

    def tensors(self) -> dict[str, torch.Tensor]:
        return {
            "running_return": self.running_return,
            **{f"env_return.{k}": v for k, v in self.env_return_normalizer.state_dict().items()},
        }

    def state_dict(self) -> dict[str, Any]:
        return {"collector": self.collector.state_dict(), "recent_episodes": self.recent}

    def load_state_dict(self, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
        self.running_return.copy_(tensors["running_return"])
        if self.reward_model is None:
            self.env_return_normalizer.load_state_dict(_env_return_state(tensors))
        self.collector.load_state_dict(state["collector"])
        if "recent_episodes" in state:
            self.recent = state["recent_episodes"]
        else:  # written before the window was saved: the train_* metrics restart their window
            logger.warning(
                "the checkpoint holds no window of recent episodes; train_* metrics start a new one"
            )

    def init_from(self, path: Path) -> None:
        """Start from another run's policy and, for RL on the env reward, its env-return statistics."""
        pretrained, training_state = ckpt.resolve_init_checkpoint(path)
        source = PPOPolicy.from_pretrained(pretrained).state_dict()
        ours = self.policy.state_dict()
        mismatched = [
            f"{k} {tuple(source[k].shape) if k in source else 'missing'} vs {tuple(v.shape)}"
            for k, v in ours.items()
            if k not in source or source[k].shape != v.shape
        ]
        if mismatched or set(source) - set(ours):
            raise ValueError(
                f"init_from={pretrained}: its policy does not match this run's policy config "
                f"(hidden_dims, observation or action shape): {'; '.join(mismatched[:3]) or 'extra parameters'}"
            )
        if bad := nonfinite_tensors(source):
            raise ValueError(
                f"init_from={pretrained}: its policy weights are not finite ({', '.join(bad[:3])})"
            )
        self.policy.load_state_dict(source)
        if self.reward_model is None and training_state is not None:
            env_return = _env_return_state(ckpt.load_loop_tensors(training_state))
            if env_return:
                self.env_return_normalizer.load_state_dict(env_return)
        logger.info("initialised the policy from %s", pretrained)

    def close(self) -> None:
        self.envs.close()


def iterations_for(total_env_steps: int, hp: PPOHyperparameters) -> int:
    """PPO iterations of n_envs x n_steps env steps in a `total_env_steps` budget (at least one);
    a budget that is not a multiple of the iteration size is rounded, with a warning."""
    per_iteration = hp.n_envs * hp.n_steps
    n = max(1, total_env_steps // per_iteration)
    if n * per_iteration != total_env_steps:
        logger.warning(
            "total_env_steps=%d is not a multiple of one PPO iteration (ppo.n_envs x ppo.n_steps = %d x %d "
            "= %d env steps): training %d env steps (%d iteration%s)",
            total_env_steps,
            hp.n_envs,
            hp.n_steps,
            per_iteration,
            n * per_iteration,
            n,
            "" if n == 1 else "s",
        )
    return n


def train(cfg: TrainConfig) -> TrainResult:
    """Train a PPO policy against an adversarial reward model, or on the env reward when
    `cfg.reward_model` is None; returns the final checkpoint."""
    return run_training(cfg, OnlineLoop)


def _env_return_state(loop_tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k.removeprefix("env_return."): v for k, v in loop_tensors.items() if k.startswith("env_return.")}


def _train_headline(record: dict[str, Any], n_episodes: int, success_metric: bool) -> str:
    if n_episodes < 20:
        return "-"
    return f"{record['train_success_rate']:.2f}" if success_metric else f"{record['train_env_return']:.1f}"


def _mean(values: list[float]) -> float | None:
    return float(sum(values) / len(values)) if values else None
