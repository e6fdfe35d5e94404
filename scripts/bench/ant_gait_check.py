"""How an AntReach policy moves: success, final distance and flips, by goal direction.

    python scripts/bench/ant_gait_check.py --checkpoint outputs/experts/ant_reach/seed1/checkpoints/last

Runs `--episodes` seeded episodes (seeds from `--seed`) with the policy's mean action at the
demonstration noise level and reports, overall and per 30-degree bin of the goal angle, the
success rate, the final torso-to-goal distance and the share of episodes in which the torso
turned upside down (the z component of its up axis fell below 0): a fast policy can reach the
goal by tumbling rather than walking. The same episodes with uniform random actions are the
baseline row. `--symmetry` acts as the shipped expert does, through the ant's symmetries
(`lerobot_drail/tasks/ant_symmetry.py`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_drail.experts import PolicyExpert
from lerobot_drail.runs.checkpoint import resolve_init_checkpoint
from lerobot_drail.runs.evaluation import UniformRandomPolicy
from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.ant import AntReachEnv


class RandomActions:
    """`evaluation.UniformRandomPolicy` with an expert's reset / act."""

    def __init__(self, seed: int):
        self.policy = UniformRandomPolicy(get_task("ant_reach"), seed=seed)

    def reset(self, env: Any, obs: np.ndarray) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.select_action({"obs": torch.as_tensor(obs)[None]})[0].numpy()


def check(expert: Any, episodes: int, seed: int, noise: float, reset_every_step: bool = False) -> dict:
    """Success, final distance and flips of `expert` (reset / act) on seeded episodes;
    `reset_every_step` calls its reset before every action, not only at the episode's start."""
    env = AntReachEnv(noise=noise)
    rows = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        expert.reset(env, obs)
        angle = float(np.degrees(np.arctan2(env.goal[1], env.goal[0])))
        lowest_up, steps, success = 1.0, 0, False
        while True:
            if reset_every_step and steps:
                expert.reset(env, obs)
            obs, _, success, truncated, _ = env.step(expert.act(obs))
            steps += 1
            lowest_up = min(lowest_up, env.torso_up_z())
            if success or truncated:
                break
        rows.append(
            {
                "angle": angle,
                "success": bool(success),
                "distance": env.distance(),
                "flipped": lowest_up < 0,
                "steps": steps,
            }
        )
    env.close()

    def stats(selected: list[dict]) -> dict:
        return {
            "n": len(selected),
            "pc_success": 100 * float(np.mean([r["success"] for r in selected])),
            "final_distance": float(np.mean([r["distance"] for r in selected])),
            "pc_flipped": 100 * float(np.mean([r["flipped"] for r in selected])),
        }

    bins = {}
    for low in range(0, 180, 30):
        selected = [r for r in rows if low <= r["angle"] < low + 30]
        if selected:
            bins[f"{low}-{low + 30}"] = stats(selected)
    return {"overall": stats(rows), "by_goal_angle_deg": bins}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, type=Path, help="a checkpoint folder or an expert folder")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    ap.add_argument("--symmetry", action="store_true", help="act through the ant's symmetries, as the expert")
    ap.add_argument(
        "--choose_every_step",
        action="store_true",
        help="with --symmetry: choose the symmetry again before every step (the expert keeps one per episode)",
    )
    args = ap.parse_args()
    if args.choose_every_step and not args.symmetry:
        raise SystemExit("error: --choose_every_step needs --symmetry")
    try:
        folder, _ = resolve_init_checkpoint(args.checkpoint)
    except FileNotFoundError:
        raise SystemExit(f"error: no policy (model.safetensors) in {args.checkpoint}") from None
    torch.set_num_threads(1)
    expert = (
        get_task("ant_reach").make_expert(path=folder)
        if args.symmetry
        else PolicyExpert("ant_reach", path=folder)
    )
    result = check(expert, args.episodes, args.seed, args.noise, reset_every_step=args.choose_every_step)
    random = check(RandomActions(args.seed), args.episodes, args.seed, args.noise)["overall"]
    result["uniform_random_actions"] = random
    acting = ", through the ant's symmetries" if args.symmetry else ""
    acting += " (chosen again every step)" if args.choose_every_step else ""
    print(
        f"{args.checkpoint}: {args.episodes} episodes from seed {args.seed}, noise {args.noise}, mean action{acting}"
    )
    print("| goal angle (deg) | episodes | success (%) | final distance (m) | flipped (%) |")
    print("|---|---:|---:|---:|---:|")
    for name, s in [("all", result["overall"]), *result["by_goal_angle_deg"].items()]:
        print(
            f"| {name} | {s['n']} | {s['pc_success']:.0f} | {s['final_distance']:.2f} | {s['pc_flipped']:.0f} |"
        )
    print(
        f"| uniform random actions, same episodes | {random['n']} | {random['pc_success']:.0f} | "
        f"{random['final_distance']:.2f} | {random['pc_flipped']:.0f} |"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
