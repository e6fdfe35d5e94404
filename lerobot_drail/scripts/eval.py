"""`lerobot-drail-eval`: success rate and return of a checkpoint on its task.

Examples:

    lerobot-drail-eval --policy.path=outputs/train/maze_drail/checkpoints/last
    lerobot-drail-eval --policy.path=me/maze_drail --task=maze --n_episodes=20 --n_videos=2
    lerobot-drail-eval --config_path=eval.yaml --seed=2000

`--policy.path` is a run folder, `<run>/checkpoints/<step|last>[/pretrained_model]`, a repo id
in the local hub (`--hub_dir`, `$LEROBOT_DRAIL_HUB`) or a Hugging Face Hub repo id. The task
defaults to the one recorded in the checkpoint. Writes `<output_dir>/eval_info.json` (LeRobot's
eval_info schema plus `per_episode` and `eval_settings`) and, for a local run checkpoint, a
copy at `<run>/checkpoints/<step>/eval_info.json` for `lerobot-drail-push`.
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import datetime as dt
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.configs import parser

from lerobot_drail.io.files import write_json_atomic
from lerobot_drail.scripts._cli import cli_entry

# MuJoCo's offscreen renderer reads this when the first renderer is created (videos).
os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass
class PolicyRef:
    """Which policy to evaluate, as in `lerobot-eval --policy.path=... --policy.device=...`."""

    # Checkpoint folder or hub repo id (required).
    path: str = ""
    # Torch device to run the policy on.
    device: str = "cpu"
    # Override the policy's own choice of stochastic vs. mean actions (ppo: stochastic_eval).
    stochastic_eval: bool | None = None


@dataclass
class EvalCommandConfig:
    """Options of `lerobot-drail-eval`."""

    policy: PolicyRef = field(default_factory=PolicyRef)
    # Task name (a registered task or gym:<env id>); default the task recorded in the checkpoint.
    task: str | None = None
    # Episodes to run.
    n_episodes: int = 100
    # Envs stepped together (one batched policy call per step); results do not depend on it
    # for a deterministic policy.
    n_envs: int = 10
    # Episode i uses env seed `seed + i`.
    seed: int = 1000
    # Task option overrides, e.g. --options='{coverage: 0.5}', on top of the options the checkpoint
    # was trained with (`env_options` of its training summary), on top of the task's train options.
    options: dict[str, Any] = field(default_factory=dict)
    # Default outputs/eval/<date>/<time>_<task>_<policy type>.
    output_dir: str | None = None
    # Record mp4s of the first n_videos episodes into <output_dir>/videos.
    n_videos: int = 0
    # Local hub folder used to resolve repo ids (default $LEROBOT_DRAIL_HUB or ~/.cache/lerobot_drail/hub).
    hub_dir: str | None = None
    # Copy eval_info.json next to a local run checkpoint.
    save_to_checkpoint: bool = True


def resolve_task_name(cfg_task: str | None, trained_task: str | None, checkpoint: str) -> str:
    """The task to evaluate on: `--task`, else the checkpoint's; both must agree. A registered
    task's name is checked here, a gym: task's when it is built with its options."""
    from lerobot_drail.tasks import get_task
    from lerobot_drail.tasks.registry import is_family_task

    if cfg_task and not is_family_task(cfg_task):
        get_task(cfg_task)  # unknown task -> UnknownTaskError
    if cfg_task and trained_task and cfg_task != trained_task:
        raise ValueError(
            f"--task={cfg_task} contradicts checkpoint {checkpoint}, which was trained on task {trained_task}"
        )
    name = cfg_task or trained_task
    if not name:
        raise ValueError(
            f"checkpoint {checkpoint} records no task (no 'task' in training_summary.json or "
            "train_config.json); pass --task=<name>"
        )
    return name


def validate(cfg: EvalCommandConfig) -> None:
    """Raises ValueError for option values that cannot work; nothing is written before this."""
    if not cfg.policy.path:
        raise ValueError("--policy.path is required (a checkpoint folder or a hub repo id)")
    for name in ("n_episodes", "n_envs"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.n_videos < 0:
        raise ValueError(f"--n_videos must be >= 0, got {cfg.n_videos}")


def default_output_dir(task_name: str, policy_type: str) -> Path:
    from lerobot_drail.training.config import task_slug

    now = dt.datetime.now()
    return Path("outputs/eval") / f"{now:%Y-%m-%d}" / f"{now:%H-%M-%S}_{task_slug(task_name)}_{policy_type}"


@parser.wrap()
def evaluate(cfg: EvalCommandConfig) -> dict[str, Any]:
    """Evaluates the checkpoint described by `cfg`, writes eval_info.json, prints a summary."""
    from lerobot_drail.runs.checkpoint import (
        EVAL_INFO,
        check_policy_task,
        find_checkpoint,
        load_policy,
        read_training_summary,
        recorded_task,
    )
    from lerobot_drail.runs.evaluation import evaluate_policy

    validate(cfg)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    from lerobot_drail.tasks import get_task

    ckpt = find_checkpoint(cfg.policy.path, hub_dir=cfg.hub_dir)
    trained_task = recorded_task(ckpt.pretrained_dir)
    task_name = resolve_task_name(cfg.task, trained_task, cfg.policy.path)
    summary = read_training_summary(ckpt.pretrained_dir)
    options = {**(summary.get("env_options") or {}), **cfg.options}
    task = get_task(task_name, options)
    task.check_options(cfg.options)
    task.check_options(options)
    if cfg.output_dir and Path(cfg.output_dir).exists() and not Path(cfg.output_dir).is_dir():
        raise NotADirectoryError(f"--output_dir={cfg.output_dir} exists and is not a folder")

    policy, pre, post, checkpoint_dir = load_policy(ckpt, device=cfg.policy.device)
    check_policy_task(policy, task, cfg.policy.path, trained_task)
    if cfg.policy.stochastic_eval is not None:
        if not hasattr(policy.config, "stochastic_eval"):
            raise ValueError(f"--policy.stochastic_eval: a {policy.config.type} policy has no such option")
        policy.config.stochastic_eval = cfg.policy.stochastic_eval
    policy_type = policy.config.type
    out = Path(cfg.output_dir) if cfg.output_dir else default_output_dir(task.name, policy_type)

    levels = f", options {options}" if options else ""
    print(
        f"evaluating {cfg.policy.path} ({policy_type}) on {task.name} ({task.gym_id}): "
        f"{cfg.n_episodes} episodes, seeds {cfg.seed}..{cfg.seed + cfg.n_episodes - 1}, {cfg.n_envs} envs{levels}",
        flush=True,
    )
    info = evaluate_policy(
        policy,
        task,
        n_episodes=cfg.n_episodes,
        seed=cfg.seed,
        n_envs=cfg.n_envs,
        options=options,
        preprocessor=pre,
        postprocessor=post,
        video_dir=out / "videos" if cfg.n_videos else None,
        n_videos=cfg.n_videos,
        progress=True,
    )
    info["eval_settings"].update(
        policy_path=str(cfg.policy.path),
        checkpoint_dir=str(checkpoint_dir),
        env_steps=summary.get("env_steps"),
        method=summary.get("method"),
    )
    eval_path = out / EVAL_INFO
    write_json_atomic(eval_path, info)
    copy_path = None
    if cfg.save_to_checkpoint and ckpt.is_run_checkpoint:
        copy_path = ckpt.eval_info_path
        write_json_atomic(copy_path, info)

    overall = info["overall"]
    episodes = info["per_episode"]
    n_success = sum(e["success"] for e in episodes)
    if task.success_metric:
        success = f"{overall['pc_success']:.1f}% ({n_success}/{overall['n_episodes']})"
    else:
        success = "n/a (the task is judged by its return)"
    lines = [
        f"success rate: {success}",
        f"avg return:   {overall['avg_sum_reward']:.3f} ({_spread([e['sum_reward'] for e in episodes])})",
        f"time:         {overall['eval_s']:.1f}s ({overall['n_episodes'] / max(overall['eval_s'], 1e-9):.1f} episodes/s)",
        f"eval_info:    {eval_path}",
    ]
    if copy_path is not None:
        lines.append(f"copied to:    {copy_path}")
    if overall["video_paths"]:
        lines.append(f"videos:       {out / 'videos'} ({len(overall['video_paths'])} mp4)")
    print("\n".join(lines))
    return info


def _spread(returns: list[float]) -> str:
    """Std (population), min and max of the episode returns."""
    values = np.asarray(returns, dtype=np.float64)
    return f"std {values.std():.1f}, min {values.min():.1f}, max {values.max():.1f}"


main = cli_entry(evaluate)


if __name__ == "__main__":
    main()
