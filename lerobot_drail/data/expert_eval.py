"""Evaluating a demonstrator the way `lerobot-drail-convert` records it (one env, reset / act)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lerobot_drail.data.record import rollout


def evaluate_expert(
    expert: Any, task: Any, n_episodes: int, seed: int, options: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Episodes with seeds `seed`..`seed + n_episodes - 1` of `expert` (reset / act, one env),
    as `lerobot-drail-convert` records them; `per_episode` and `overall` as in
    `lerobot_drail.runs.evaluation.evaluate_policy`."""
    env = task.build_env(options)
    try:
        episodes = [rollout(task, env, expert, seed + k) for k in range(n_episodes)]
    finally:
        env.close()
    per_episode = [
        {
            "episode_ix": k,
            "seed": seed + k,
            "sum_reward": float(ep.rewards.sum()),
            "success": bool(ep.success.any()),
            "length": len(ep),
        }
        for k, ep in enumerate(episodes)
    ]
    return {
        "per_episode": per_episode,
        "overall": {
            "n_episodes": n_episodes,
            "pc_success": 100.0 * float(np.mean([e["success"] for e in per_episode])),
            "avg_sum_reward": float(np.mean([e["sum_reward"] for e in per_episode])),
        },
    }
