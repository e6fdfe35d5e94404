"""Offline imitation: BC and the MLP diffusion policy, trained from the expert dataset alone.

`train_offline` runs `epochs` passes over the whole dataset (as recorded, not trimmed at the
first success) in shuffled minibatches of `batch_size` taken straight from the loaded tensors
(the last minibatch of an epoch may be smaller), with the policy's optimizer preset (Adam), its
gradient-norm clip and a learning rate decaying linearly to 0 over all steps. States are
normalised by the policy's LeRobot preprocessor built with the dataset's statistics; those
statistics are saved with the checkpoint's processors, so `lerobot_drail.checkpoint.load_policy`
and `lerobot-eval` reproduce them. The run folder has the online trainer's layout
(`metrics.jsonl`, `checkpoints/<step>/pretrained_model`, `training_state`, `last`), with
checkpoints named by optimizer step; `--resume=true` continues from the last checkpoint
(saved at epoch ends), exactly when the RNG state is restored.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_drail import checkpoint as ckpt
from lerobot_drail.configs import TrainConfig
from lerobot_drail.data.load import ExpertTransitions, load_expert_transitions
from lerobot_drail.eval_schema import headline
from lerobot_drail.features import observation_features, task_obs_shape
from lerobot_drail.nn import flush_denormals_in_step
from lerobot_drail.rl.adversarial import TrainResult, run_evaluation
from lerobot_drail.tasks import TaskSpec, get_task
from lerobot_drail.vision import to_unit_frames

logger = logging.getLogger(__name__)

OFFLINE_POLICY_TYPES = ("bc", "diffusion_mlp")


def dataset_stats(expert: ExpertTransitions) -> dict[str, dict[str, torch.Tensor]]:
    """LeRobot-style per-feature statistics (mean, std, min, max) of the loaded transitions.

    Pixel observations (uint8 frames) get none: images are IDENTITY-normalised (the models
    scale frames to [0, 1] themselves)."""
    stats = {}
    columns = (
        [(ACTION, expert.actions)]
        if expert.obs.dim() > 2
        else [(OBS_STATE, expert.obs), (ACTION, expert.actions)]
    )
    for key, values in columns:
        stats[key] = {
            "mean": values.mean(0),
            "std": values.std(0, unbiased=False),
            "min": values.min(0).values,
            "max": values.max(0).values,
        }
    return stats


def configure_offline_policy(
    cfg: TrainConfig, task: TaskSpec, stats: dict[str, dict[str, torch.Tensor]]
) -> tuple[PreTrainedPolicy, Any, Any]:
    """The policy for the task's dims and its processors (normalisers hold `stats`)."""
    if cfg.policy.type not in OFFLINE_POLICY_TYPES:
        raise ValueError(
            f"reward_model is null, so this is offline training, which learns one of "
            f"{', '.join(OFFLINE_POLICY_TYPES)}; got policy.type={cfg.policy.type!r}"
        )
    cfg.policy.input_features = observation_features(task_obs_shape(task))
    cfg.policy.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(task.action_dim,))}
    policy = get_policy_class(cfg.policy.type)(cfg.policy, dataset_stats=stats)
    preprocessor, postprocessor = make_pre_post_processors(cfg.policy, dataset_stats=stats)
    return policy, preprocessor, postprocessor


def build_optimizer(policy: PreTrainedPolicy, flush_denormals: bool = True) -> torch.optim.Adam:
    """The policy's preset Adam (`config.get_optimizer_preset()`), fused: LeRobot's
    `AdamConfig.build` loops over the parameters, which is most of a step on the CPU for the
    diffusion policy (its timestep tables are 85 % of its parameters). Its steps flush denormals
    (`nn.flush_denormals_in_step`) unless `flush_denormals` is False."""
    preset = policy.config.get_optimizer_preset()
    optimizer = torch.optim.Adam(
        policy.get_optim_params(),
        lr=preset.lr,
        betas=preset.betas,
        eps=preset.eps,
        weight_decay=preset.weight_decay,
        fused=True,
    )
    return flush_denormals_in_step(optimizer) if flush_denormals else optimizer


def train_offline(cfg: TrainConfig) -> TrainResult:
    """Train a bc / diffusion_mlp policy on the expert dataset; returns the final checkpoint.
    The run folder is locked for the whole run (see `checkpoint.run_locked`)."""
    cfg.resolve_paths()
    return ckpt.run_locked(Path(cfg.output_dir), lambda: _train_offline(cfg))


def _train_offline(cfg: TrainConfig) -> TrainResult:
    if cfg.epochs is None:
        raise ValueError(f"offline training of {cfg.policy.type!r} needs --epochs (passes over the dataset)")
    task = get_task(cfg.task)
    task.check_options(cfg.env_options)
    run_dir = Path(cfg.output_dir)
    resume_from = ckpt.run_to_resume(run_dir, cfg.resume)
    if resume_from is not None:
        ckpt.check_resume_checkpoint(resume_from, ["policy"], reward_model=False)
    torch.set_num_threads(cfg.torch_threads)
    set_seed(cfg.seed)  # torch, numpy and random: the saved RNG state is the same in identical runs

    expert = load_expert_transitions(
        cfg.dataset.root,
        task=task,
        repo_id=cfg.dataset.repo_id,
        trim_at_success=False,
        max_transitions=cfg.dataset.max_transitions,
        fraction=cfg.dataset.fraction,
        fraction_seed=cfg.seed,
    )
    stats = dataset_stats(expert)
    policy, preprocessor, postprocessor = configure_offline_policy(cfg, task, stats)
    obs_key = cfg.policy.obs_key
    # Normalise the whole dataset once, through the same processor that evaluation uses.
    # Pixel frames bypass it: their VISUAL step is the identity, and LeRobot's normaliser must
    # not see uint8 tensors; they stay uint8 and the model scales each minibatch to [0, 1].
    with torch.no_grad():
        if expert.obs.dim() > 2:
            obs = expert.obs
            actions = torch.cat(
                [
                    preprocessor({obs_key: to_unit_frames(o), ACTION: a})[ACTION]
                    for o, a in zip(obs.split(1024), expert.actions.split(1024), strict=True)
                ]
            )
        else:
            data = preprocessor({OBS_STATE: expert.obs, ACTION: expert.actions})
            obs, actions = data[OBS_STATE], data[ACTION]
    preset = cfg.policy.get_optimizer_preset()
    optimizer = build_optimizer(policy)
    optimizers = {"policy": optimizer}
    n = len(expert)
    steps_per_epoch = math.ceil(n / cfg.batch_size)
    total_steps = cfg.epochs * steps_per_epoch
    start_epoch, wall_offset, last_eval = 0, 0.0, None

    if resume_from is not None:
        ckpt.check_same_config(resume_from, cfg)
        ckpt.load_weights_into(policy, resume_from / ckpt.PRETRAINED_MODEL_DIR)
        _, state = ckpt.load_training_state(resume_from, optimizers, keys=("epoch", "wall_time_s"))
        start_epoch, wall_offset, last_eval = state["epoch"], state["wall_time_s"], state.get("last_eval")
        logger.info("resuming %s from %s (epoch %d)", run_dir, resume_from.name, start_epoch)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics = ckpt.MetricsLog(
        run_dir / "metrics.jsonl",
        start_epoch * steps_per_epoch if cfg.resume else None,
        key="step",
    )

    summary_base = ckpt.summary_base(cfg, task.name, expert.n_episodes, n)

    def save(epoch: int, wall: float, eval_info: dict[str, Any] | None = None) -> Path:
        step = epoch * steps_per_epoch
        summary = {
            **summary_base,
            "env_steps": 0,  # offline: no environment interaction while training
            "steps": step,
            "epochs": epoch,
            "wall_time_s": round(wall, 1),
            "last_eval": last_eval,
        }
        state = {"epoch": epoch, "step": step, "wall_time_s": wall, "last_eval": last_eval}
        return ckpt.save_checkpoint(
            run_dir,
            step,
            policy,
            None,
            cfg,
            summary,
            optimizers,
            {},
            state,
            dataset_stats=stats,
            extra_json=None if eval_info is None else {"eval_info.json": eval_info},
        )

    start = time.perf_counter() - wall_offset
    bar = tqdm(
        total=total_steps,
        initial=start_epoch * steps_per_epoch,
        unit="step",
        unit_scale=True,
        disable=not cfg.progress,
        dynamic_ncols=True,
        desc=f"{task.name}/{cfg.method}",
    )
    checkpoint_path = resume_from
    policy.train()
    try:
        for epoch in range(start_epoch, cfg.epochs):
            t0 = time.perf_counter()
            order = torch.randperm(n)
            loss_sum = grad_norm_sum = 0.0
            info_sums: dict[str, float] = {}
            for i in range(steps_per_epoch):
                step = epoch * steps_per_epoch + i
                optimizer.param_groups[0]["lr"] = preset.lr * (1.0 - step / total_steps)
                idx = order[i * cfg.batch_size : (i + 1) * cfg.batch_size]
                loss, info = policy.forward({obs_key: obs[idx], ACTION: actions[idx]})
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(
                    policy.parameters(), preset.grad_clip_norm, foreach=True
                )
                optimizer.step()
                loss_sum += loss.item()
                grad_norm_sum += grad_norm.item()
                for key, value in (info or {}).items():
                    info_sums[key] = info_sums.get(key, 0.0) + value
            done_epochs = epoch + 1
            record: dict[str, Any] = {
                "epoch": done_epochs,
                "step": done_epochs * steps_per_epoch,
                "wall_time_s": round(time.perf_counter() - start, 2),
                "steps_per_s": round(steps_per_epoch / (time.perf_counter() - t0), 1),
                "lr": optimizer.param_groups[0]["lr"],
                "loss": loss_sum / steps_per_epoch,
                "grad_norm": grad_norm_sum / steps_per_epoch,
                **{key: value / steps_per_epoch for key, value in info_sums.items()},
            }
            if (
                cfg.eval_every_epochs
                and done_epochs % cfg.eval_every_epochs == 0
                and done_epochs < cfg.epochs
            ):
                last_eval = _eval_record(
                    run_evaluation(policy, task, cfg, preprocessor, postprocessor), record["step"]
                )
                record.update({f"eval_{k}": v for k, v in last_eval.items() if k != "step"})
            metrics.write(record)
            bar.update(steps_per_epoch)
            bar.set_postfix(
                loss=f"{record['loss']:.4f}",
                eval=headline(last_eval, task.success_metric),
                refresh=False,
            )
            if (
                cfg.save_every_epochs
                and done_epochs % cfg.save_every_epochs == 0
                and done_epochs < cfg.epochs
            ):
                checkpoint_path = save(done_epochs, time.perf_counter() - start)

        final_eval = run_evaluation(policy, task, cfg, preprocessor, postprocessor)
        last_eval = _eval_record(final_eval, total_steps)
        metrics.write(
            {
                "epoch": cfg.epochs,
                "step": total_steps,
                "final": True,
                **{f"eval_{k}": v for k, v in last_eval.items() if k != "step"},
            }
        )
        checkpoint_path = save(cfg.epochs, time.perf_counter() - start, final_eval)
    finally:
        bar.close()
        metrics.close()
    return TrainResult(run_dir, checkpoint_path, 0, final_eval)


def _eval_record(eval_info: dict[str, Any], step: int) -> dict[str, Any]:
    from lerobot_drail.eval_schema import headline_numbers

    return {"step": step, **headline_numbers(eval_info)}
