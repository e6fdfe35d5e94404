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
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.rewards.factory import make_reward_model
from lerobot.utils.constants import ACTION
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

import lerobot_drail
from lerobot_drail import checkpoint as ckpt
from lerobot_drail.configs import TrainConfig
from lerobot_drail.data.load import ExpertTransitions, load_expert_transitions
from lerobot_drail.eval_schema import headline
from lerobot_drail.features import observation_features, task_obs_shape
from lerobot_drail.nn import RunningMeanStd
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.rewards.base import AdversarialRewardModel
from lerobot_drail.rl.ppo import PPOHyperparameters, ppo_loss, ppo_update, scale_by_return_std
from lerobot_drail.rl.rollout import Rollout, RolloutCollector
from lerobot_drail.tasks import TaskSpec, get_task

logger = logging.getLogger(__name__)

# Transitions per reward-model forward when relabelling pixel rollouts.
RELABEL_CHUNK = 512


@dataclass
class TrainResult:
    run_dir: Path
    checkpoint: Path
    env_steps: int
    final_eval: dict[str, Any] | None


def update_discriminator(
    reward_model: AdversarialRewardModel,
    optimizer: torch.optim.Optimizer,
    expert_obs_n: torch.Tensor,
    expert_actions: torch.Tensor,
    rollout: Rollout,
) -> dict[str, float]:
    """At most one pass over the rollout's agent data, paired with `disc_epochs` shuffled passes
    over the expert set (full minibatches only): min(rollout / batch, disc_epochs x
    floor(N_expert / batch)) steps, as the original code's discriminator loop."""
    batch = reward_model.config.batch_size
    epochs = getattr(reward_model.config, "disc_epochs", 1)
    agent_obs, agent_actions = rollout.flat("obs"), rollout.flat("env_actions")
    expert_batches = expert_obs_n.shape[0] // batch
    n_updates = min(agent_obs.shape[0] // batch, epochs * expert_batches)
    agent_order = torch.randperm(agent_obs.shape[0])[: n_updates * batch].view(n_updates, batch)
    passes = max(1, -(-n_updates // max(expert_batches, 1)))  # 1 pass: the same draws as before
    expert_order = torch.cat(
        [torch.randperm(expert_obs_n.shape[0])[: expert_batches * batch] for _ in range(passes)]
    )[: n_updates * batch].view(n_updates, batch)
    totals: dict[str, float] = {}
    for agent_idx, expert_idx in zip(agent_order, expert_order, strict=True):
        loss, stats = reward_model.discriminator_loss_normalized(
            expert_obs_n[expert_idx],
            expert_actions[expert_idx],
            agent_obs[agent_idx],
            agent_actions[agent_idx],
        )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        for key, value in stats.items():
            totals[key] = totals.get(key, 0.0) + value
    return {key: value / max(n_updates, 1) for key, value in totals.items()}


@torch.no_grad()
def relabel_rewards(
    reward_model: AdversarialRewardModel, rollout: Rollout, running_return: torch.Tensor
) -> None:
    """Fill `rollout.rewards` from the reward model in one batched pass.

    With `normalize_reward`, each reward is divided by the running std of the per-env
    discounted reward return (no centring, no clipping); `running_return` carries that
    return across iterations and is updated in place.
    """
    obs, env_actions = rollout.flat("obs"), rollout.flat("env_actions")
    if obs.dim() > 2:  # images: chunks bound the U-Net / CNN activation memory
        rewards = torch.cat(
            [
                reward_model.reward_normalized(o, a)
                for o, a in zip(obs.split(RELABEL_CHUNK), env_actions.split(RELABEL_CHUNK), strict=True)
            ]
        )
    else:
        rewards = reward_model.reward_normalized(obs, env_actions)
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
    """Build the policy and reward model (None for RL on the env reward) for the task's dims;
    they share one obs normaliser (the identity for pixel tasks, whose frames stay uint8 until
    they reach a network)."""
    if cfg.policy.type != "ppo":
        raise ValueError(f"the online trainer learns a 'ppo' policy, got policy.type={cfg.policy.type!r}")
    obs_shape = task_obs_shape(task)
    cfg.policy.input_features = observation_features(obs_shape)
    cfg.policy.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(task.action_dim,))}
    if cfg.reward_model is None:
        return PPOPolicy(cfg.policy), None
    if not isinstance(cfg.reward_model, lerobot_drail.rewards.base.AdversarialRewardConfig):
        raise ValueError(f"reward_model.type={cfg.reward_model.type!r} is not an adversarial reward model")
    cfg.reward_model.set_dims(obs_shape, task.action_dim)
    cfg.reward_model.obs_clip = cfg.policy.obs_clip
    policy = PPOPolicy(cfg.policy)
    reward_model = make_reward_model(cfg.reward_model)
    reward_model.obs_normalizer = policy.obs_normalizer
    return policy, reward_model


def load_expert(cfg: TrainConfig, task: TaskSpec) -> ExpertTransitions:
    return load_expert_transitions(
        cfg.dataset.root,
        task=task,
        repo_id=cfg.dataset.repo_id,
        trim_at_success=task.trims_demos_at_success,
        max_transitions=cfg.dataset.max_transitions,
        fraction=cfg.dataset.fraction,
        fraction_seed=cfg.seed,
    )


def run_evaluation(
    policy: PreTrainedPolicy,
    task: TaskSpec,
    cfg: TrainConfig,
    preprocessor: Any = None,
    postprocessor: Any = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate with the run's `eval` settings (evaluate_policy seeds its own RNG scope, so
    evaluating does not perturb training)."""
    from lerobot_drail.evaluation import evaluate_policy

    return evaluate_policy(
        policy,
        task,
        n_episodes=cfg.eval.n_episodes,
        seed=cfg.eval.seed,
        n_envs=cfg.eval.n_envs,
        options=cfg.env_options,
        preprocessor=preprocessor,
        postprocessor=postprocessor,
        progress=progress,
    )


def _env_return_state(loop_tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k.removeprefix("env_return."): v for k, v in loop_tensors.items() if k.startswith("env_return.")}


def _init_from_checkpoint(cfg: TrainConfig, policy: PPOPolicy, env_return_normalizer: RunningMeanStd) -> None:
    """Start from another run's policy (`cfg.init_from`)."""
    pretrained, training_state = ckpt.resolve_init_checkpoint(Path(cfg.init_from))
    source = PPOPolicy.from_pretrained(pretrained).state_dict()
    ours = policy.state_dict()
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
    policy.load_state_dict(source)
    if cfg.reward_model is None and training_state is not None:
        env_return = _env_return_state(ckpt.load_loop_tensors(training_state))
        if env_return:
            env_return_normalizer.load_state_dict(env_return)
    logger.info("initialised the policy from %s", pretrained)


def train(cfg: TrainConfig) -> TrainResult:
    """Train a PPO policy against an adversarial reward model, or on the env reward when
    `cfg.reward_model` is None; returns the final checkpoint. The run folder is locked for the
    whole run (see `checkpoint.run_locked`)."""
    cfg.resolve_paths()
    return ckpt.run_locked(Path(cfg.output_dir), lambda: _train(cfg))


def _train(cfg: TrainConfig) -> TrainResult:
    task = get_task(cfg.task)
    task.check_options(cfg.env_options)
    run_dir = Path(cfg.output_dir)
    resume_from = ckpt.run_to_resume(run_dir, cfg.resume)
    if resume_from is not None:
        ckpt.check_resume_checkpoint(
            resume_from,
            ["policy"] if cfg.reward_model is None else ["policy", "reward_model"],
            reward_model=cfg.reward_model is not None,
        )
    torch.set_num_threads(cfg.torch_threads)
    set_seed(cfg.seed)  # torch, numpy and random: the saved RNG state is the same in identical runs

    expert = load_expert(cfg, task) if cfg.reward_model is not None else None
    policy, reward_model = configure_models(cfg, task)
    hp = cfg.ppo
    envs = task.make_batched_env(hp.n_envs, **cfg.env_options)
    collector = RolloutCollector(envs, policy, hp.n_steps, seed=cfg.seed)
    policy_optimizer = torch.optim.Adam(
        policy.parameters(), lr=cfg.policy.optimizer_lr, eps=cfg.policy.optimizer_eps, fused=True
    )
    optimizers = {"policy": policy_optimizer}
    if reward_model is not None:
        optimizers["reward_model"] = reward_model.make_optimizer()
    # The env reward's return statistics (RL on the env reward); a reward model keeps its own.
    env_return_normalizer = RunningMeanStd((), clip=None)
    loss_fn = torch.compile(ppo_loss, dynamic=False) if cfg.compile else ppo_loss
    steps_per_iteration = hp.n_envs * hp.n_steps
    n_iterations = max(1, cfg.total_env_steps // steps_per_iteration)
    running_return = torch.zeros(hp.n_envs)
    start_iteration, wall_offset, last_eval = 0, 0.0, None

    recent: list[dict[str, float]] = []  # the window of recent episodes behind the train_* metrics
    if resume_from is not None:
        ckpt.check_same_config(resume_from, cfg)
        ckpt.load_weights_into(policy, resume_from / ckpt.PRETRAINED_MODEL_DIR)
        if reward_model is not None:
            ckpt.load_weights_into(reward_model, resume_from / ckpt.REWARD_MODEL_DIR)
        tensors, state = ckpt.load_training_state(
            resume_from, optimizers, keys=("iteration", "wall_time_s", "collector")
        )
        running_return.copy_(tensors["running_return"])
        if reward_model is None:
            env_return_normalizer.load_state_dict(_env_return_state(tensors))
        collector.load_state_dict(state["collector"])
        start_iteration, wall_offset, last_eval = (
            state["iteration"],
            state["wall_time_s"],
            state.get("last_eval"),
        )
        if "recent_episodes" in state:
            recent = state["recent_episodes"]
        else:  # written before the window was saved: the train_* metrics restart their window
            logger.warning(
                "%s holds no window of recent episodes; train_* metrics start a new one", resume_from
            )
        logger.info("resuming %s from %s (iteration %d)", run_dir, resume_from.name, start_iteration)
    elif cfg.init_from is not None:
        _init_from_checkpoint(cfg, policy, env_return_normalizer)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics = ckpt.MetricsLog(
        run_dir / "metrics.jsonl", start_iteration * steps_per_iteration if cfg.resume else None
    )
    writer = _tensorboard_writer(run_dir) if cfg.tensorboard else None

    summary_base = ckpt.summary_base(
        cfg, task.name, expert.n_episodes if expert else None, len(expert) if expert else None
    )

    def save(iteration: int, wall: float, eval_info: dict[str, Any] | None = None) -> Path:
        env_steps = iteration * steps_per_iteration
        summary = {
            **summary_base,
            "env_steps": env_steps,
            "iterations": iteration,
            "wall_time_s": round(wall, 1),
            "last_eval": last_eval,
        }
        state = {
            "iteration": iteration,
            "wall_time_s": wall,
            "collector": collector.state_dict(),
            "last_eval": last_eval,
            "recent_episodes": recent,
        }
        return ckpt.save_checkpoint(
            run_dir,
            env_steps,
            policy,
            reward_model,
            cfg,
            summary,
            optimizers,
            {
                "running_return": running_return,
                **{f"env_return.{k}": v for k, v in env_return_normalizer.state_dict().items()},
            },
            state,
            extra_json=None if eval_info is None else {"eval_info.json": eval_info},
        )

    start = time.perf_counter() - wall_offset
    bar = tqdm(
        total=n_iterations * steps_per_iteration,
        initial=start_iteration * steps_per_iteration,
        unit="step",
        unit_scale=True,
        disable=not cfg.progress,
        dynamic_ncols=True,
        desc=f"{task.name}/{cfg.method}",
    )
    checkpoint_path = resume_from
    save_every = max(1, cfg.save_every_env_steps // steps_per_iteration)
    eval_every = cfg.eval.every_env_steps // steps_per_iteration if cfg.eval.every_env_steps > 0 else 0
    try:
        for iteration in range(start_iteration, n_iterations):
            t0 = time.perf_counter()
            if hp.linear_lr_decay:
                policy_optimizer.param_groups[0]["lr"] = cfg.policy.optimizer_lr * (
                    1.0 - iteration / n_iterations
                )
            rollout = collector.collect()
            t1 = time.perf_counter()
            if reward_model is None:
                disc_stats: dict[str, float] = {}
                t2 = time.perf_counter()
                env_rewards(rollout, hp, running_return, env_return_normalizer)
            else:
                expert_obs_n = policy.obs_normalizer.normalize(expert.obs)
                disc_stats = update_discriminator(
                    reward_model, optimizers["reward_model"], expert_obs_n, expert.actions, rollout
                )
                t2 = time.perf_counter()
                relabel_rewards(reward_model, rollout, running_return)
            t3 = time.perf_counter()
            ppo_stats = ppo_update(policy, policy_optimizer, rollout, hp, loss_fn)
            t4 = time.perf_counter()

            done_iterations = iteration + 1
            env_steps = done_iterations * steps_per_iteration
            recent = (recent + collector.episodes.pop())[-100:]
            record: dict[str, Any] = {
                "env_steps": env_steps,
                "iteration": done_iterations,
                "wall_time_s": round(time.perf_counter() - start, 2),
                "env_steps_per_s": round(steps_per_iteration / (t4 - t0), 1),
                "time_rollout_s": round(t1 - t0, 4),
                "time_discriminator_s": round(t2 - t1, 4),
                "time_relabel_s": round(t3 - t2, 4),
                "time_ppo_s": round(t4 - t3, 4),
                "lr": policy_optimizer.param_groups[0]["lr"],
                "reward_mean": rollout.rewards.mean().item(),
                "train_success_rate": _mean([e["success"] for e in recent]),
                "train_episode_length": _mean([e["length"] for e in recent]),
                "train_env_return": _mean([e["return"] for e in recent]),
                **disc_stats,
                **ppo_stats,
            }
            if eval_every and done_iterations % eval_every == 0 and done_iterations < n_iterations:
                last_eval = _eval_record(run_evaluation(policy, task, cfg), env_steps)
                record.update({f"eval_{k}": v for k, v in last_eval.items() if k != "env_steps"})
            metrics.write(record)
            if writer is not None:
                for key, value in record.items():
                    if isinstance(value, int | float):
                        writer.add_scalar(key, value, env_steps)
            bar.set_postfix(
                fps=f"{record['env_steps_per_s']:.0f}",
                train=_train_headline(record, len(recent), task.success_metric),
                eval=headline(last_eval, task.success_metric),
                refresh=False,
            )
            bar.update(steps_per_iteration)
            if done_iterations % save_every == 0 and done_iterations < n_iterations:
                checkpoint_path = save(done_iterations, time.perf_counter() - start)

        bar.close()
        final_eval = run_evaluation(policy, task, cfg, progress=cfg.progress)
        last_eval = _eval_record(final_eval, n_iterations * steps_per_iteration)
        metrics.write(
            {
                "env_steps": n_iterations * steps_per_iteration,
                "iteration": n_iterations,
                "final": True,
                **{f"eval_{k}": v for k, v in last_eval.items() if k != "env_steps"},
            }
        )
        checkpoint_path = save(n_iterations, time.perf_counter() - start, final_eval)
    finally:
        bar.close()
        metrics.close()
        envs.close()
        if writer is not None:
            writer.close()
    return TrainResult(run_dir, checkpoint_path, n_iterations * steps_per_iteration, final_eval)


def _eval_record(eval_info: dict[str, Any], env_steps: int) -> dict[str, Any]:
    from lerobot_drail.eval_schema import headline_numbers

    return {"env_steps": env_steps, **headline_numbers(eval_info)}


def _train_headline(record: dict[str, Any], n_episodes: int, success_metric: bool) -> str:
    if n_episodes < 20:
        return "-"
    return f"{record['train_success_rate']:.2f}" if success_metric else f"{record['train_env_return']:.1f}"


def _mean(values: list[float]) -> float | None:
    return float(sum(values) / len(values)) if values else None


def _tensorboard_writer(run_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as e:  # tensorboard is optional
        raise ImportError("--tensorboard=true needs the tensorboard package (pip install tensorboard)") from e
    return SummaryWriter(str(run_dir / "tensorboard"))
