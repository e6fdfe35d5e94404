"""The eval-summary schema: `eval_info.json` as `lerobot_drail.runs.evaluation` writes it, and the
one reader of its headline numbers (trainers, model cards, sweeps, the commands).

The keys are LeRobot's (`lerobot.scripts.lerobot_eval`):

- `per_episode`: one record per episode, `episode_ix`, `sum_reward`, `max_reward`, `success`,
  `seed` as in LeRobot's `eval_policy`, plus `length` (the episode's steps);
- `per_task`, `per_group` and `overall`: the blocks of LeRobot's own `eval_info.json`, whose
  aggregates are `avg_sum_reward`, `avg_max_reward`, `pc_success` and `n_episodes` (`overall`
  adds `eval_s`, `eval_ep_s` and the video paths);
- `eval_settings`: what was evaluated and how (task, seeds, env options, policy).

The headline of an evaluation (`headline_numbers`) is `pc_success`, `avg_sum_reward` and
`n_episodes` of its `overall` block: what a training summary keeps as `last_eval` and what
metrics.jsonl logs as `eval_*`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

HEADLINE_KEYS = ("pc_success", "avg_sum_reward", "n_episodes")


def episode_record(
    episode_ix: int, sum_reward: float, max_reward: float, success: bool, seed: int, length: int
) -> dict[str, Any]:
    """One `per_episode` entry."""
    return {
        "episode_ix": episode_ix,
        "sum_reward": sum_reward,
        "max_reward": max_reward,
        "success": success,
        "seed": seed,
        "length": length,
    }


def aggregate(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    """LeRobot's aggregates of `per_episode` entries: `avg_sum_reward`, `avg_max_reward`,
    `pc_success` (percent) and `n_episodes`."""
    return {
        "avg_sum_reward": float(np.mean([e["sum_reward"] for e in per_episode])),
        "avg_max_reward": float(np.mean([e["max_reward"] for e in per_episode])),
        "pc_success": float(np.mean([e["success"] for e in per_episode]) * 100.0),
        "n_episodes": len(per_episode),
    }


def build_eval_info(
    per_episode: list[dict[str, Any]],
    task_group: str,
    eval_s: float,
    video_paths: list[str],
    settings: dict[str, Any],
) -> dict[str, Any]:
    """The `eval_info.json` of one task's episodes (`episode_record`s in episode order):
    LeRobot's `per_task` / `per_group` / `overall` blocks (`task_group` is the LeRobot env
    type), `per_episode` and `eval_settings`."""
    aggregated = aggregate(per_episode)
    n = len(per_episode)
    return {
        "per_task": [
            {
                "task_group": task_group,
                "task_id": 0,
                "metrics": {
                    "sum_rewards": [e["sum_reward"] for e in per_episode],
                    "max_rewards": [e["max_reward"] for e in per_episode],
                    "successes": [e["success"] for e in per_episode],
                    "video_paths": video_paths,
                    "predicted_video_paths": [],
                },
            }
        ],
        "per_group": {task_group: {**aggregated, "video_paths": video_paths, "predicted_video_paths": []}},
        "overall": {
            **aggregated,
            "eval_s": eval_s,
            "eval_ep_s": eval_s / max(n, 1),
            "video_paths": video_paths,
            "predicted_video_paths": [],
        },
        "per_episode": per_episode,
        "eval_settings": settings,
    }


def check_eval_info(data: Any, source: str) -> dict[str, Any]:
    """`data` if it is an eval_info dict (it has an `overall` block), else a ValueError that
    names `source`."""
    if not isinstance(data, dict) or not isinstance(data.get("overall"), dict):
        raise ValueError(f"{source} is not an eval_info.json (no 'overall' block)")
    return data


def headline_numbers(eval_info: dict[str, Any]) -> dict[str, Any]:
    """`pc_success` and `avg_sum_reward` (floats) and `n_episodes` (int) of an eval_info dict's
    `overall` block; None for one that a hand-written file lacks."""
    overall = eval_info.get("overall") or {}
    pc, ret, n = (overall.get(k) for k in HEADLINE_KEYS)
    return {
        "pc_success": None if pc is None else float(pc),
        "avg_sum_reward": None if ret is None else float(ret),
        "n_episodes": None if n is None else int(n),
    }


def headline(numbers: dict[str, Any] | None, success_metric: bool) -> str:
    """Short text of `headline_numbers` for progress bars: the success rate, or the average
    return for tasks judged by return."""
    if numbers is None:
        return "-"
    return f"{numbers['pc_success']:.1f}%" if success_metric else f"{numbers['avg_sum_reward']:.1f}"


def result_line(eval_info: dict[str, Any], success_metric: bool | None = None) -> str:
    """An evaluation in words, led by what its task is judged by (`success_metric`, by default
    the file's `eval_settings.success_metric`): the success rate, or the return of a task
    without a success signal."""
    overall = eval_info["overall"]
    episodes = f"over {overall['n_episodes']} episodes"
    if success_metric is None:
        success_metric = eval_info.get("eval_settings", {}).get("success_metric", True)
    if success_metric:
        return f"success {overall['pc_success']:.1f}% {episodes} (avg return {overall['avg_sum_reward']:.3f})"
    return f"avg return {overall['avg_sum_reward']:.3f} {episodes} (the task is judged by its return)"
