"""Scoring Maze frames with a trained DRAIL discriminator: expert frames against random-policy frames.

A DRAIL reward model (the Maze config's network, 128x128x128, lr 1e-3, batch 128) is trained
for `--steps` discriminator steps on expert demonstrations (scripted expert, seeds from 0) against
uniformly random-policy episodes (seeds from 0); then `lerobot-drail-score` scores held-out
datasets it never saw (expert seeds from 1000, random seeds from 1000) into scored copies, and
the script reports the score distributions of both and the probability that a random expert
frame outscores a random random-policy frame (AUC).

    python scripts/bench/maze_scoring.py --episodes 30 --steps 2000 --out results/maze_scoring/report
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

import lerobot_drail  # noqa: F401
from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.data.record import record_expert_dataset
from lerobot_drail.data.writer import Episode, write_episodes_dataset
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel
from lerobot_drail.scripts import score as score_cmd
from lerobot_drail.tasks import get_task

COLUMN = "score.drail"


def random_dataset(task, root: Path, n_episodes: int, seed: int) -> None:
    """`n_episodes` episodes of a uniformly random policy (env seeds `seed`, `seed + 1`, ...)."""
    env = task.build_env()
    rng = np.random.default_rng(seed)
    episodes = []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=seed + k)
        rows, actions, success = [], [], []
        while True:
            action = rng.uniform(-1, 1, size=task.action_dim).astype(np.float32)
            rows.append(obs.astype(np.float32))
            actions.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            success.append(bool(info["is_success"]))
            if terminated or truncated:
                break
        n = len(actions)
        episodes.append(
            Episode(np.stack(rows), np.stack(actions), np.zeros(n, np.float32), np.array(success))
        )
    write_episodes_dataset(
        task, root, f"bench/{root.name}", episodes, f"# bench/{root.name}\n", overwrite=True
    )


def train_drail(expert: Path, random: Path, steps: int, out: Path) -> float:
    torch.manual_seed(0)
    config = DrailConfig(device="cpu")
    config.set_dims(6, 2)
    model = DrailRewardModel(config)
    e = load_expert_transitions(expert, trim_at_success=False)
    a = load_expert_transitions(random, trim_at_success=False)
    model.obs_normalizer.update(torch.cat([e.obs, a.obs]))
    e_obs, a_obs = model.normalize_obs(e.obs), model.normalize_obs(a.obs)
    optimizer = model.make_optimizer()
    start = time.perf_counter()
    for _ in range(steps):
        ie, ia = torch.randint(len(e_obs), (128,)), torch.randint(len(a_obs), (128,))
        loss, _ = model.discriminator_loss_normalized(e_obs[ie], e.actions[ie], a_obs[ia], a.actions[ia])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.save_pretrained(out)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--work", type=Path, default=Path("outputs/bench/maze_scoring"))
    parser.add_argument("--out", type=Path, default=Path("results/maze_scoring/report"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = get_task("maze")
    work = args.work
    shutil.rmtree(work, ignore_errors=True)
    roots = {name: work / name for name in ("expert_train", "random_train", "expert_test", "random_test")}
    record_expert_dataset(task, roots["expert_train"], "bench/expert_train", n_episodes=args.episodes, seed=0)
    record_expert_dataset(
        task, roots["expert_test"], "bench/expert_test", n_episodes=args.episodes, seed=1000
    )
    random_dataset(task, roots["random_train"], args.episodes, seed=0)
    random_dataset(task, roots["random_test"], args.episodes, seed=1000)
    train_s = train_drail(roots["expert_train"], roots["random_train"], args.steps, work / "reward_model")

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    scores, score_s = {}, {}
    for name in ("expert_test", "random_test"):
        start = time.perf_counter()
        score_cmd.main(
            [
                f"--reward_model.path={work / 'reward_model'}",
                f"--dataset.root={roots[name]}",
                f"--output_root={work / (name + '_scored')}",
            ]
        )
        score_s[name] = time.perf_counter() - start
        ds = LeRobotDataset(f"bench/{name}_scored", root=work / (name + "_scored"))
        scores[name] = np.asarray(ds.hf_dataset.with_format("numpy")[:][COLUMN], dtype=np.float64).reshape(-1)

    expert, random = scores["expert_test"], scores["random_test"]
    auc = float(
        (expert[:, None] > random[None, :]).mean() + 0.5 * (expert[:, None] == random[None, :]).mean()
    )

    def summary(x: np.ndarray) -> dict[str, float]:
        q = np.quantile(x, [0.1, 0.5, 0.9])
        return {
            "frames": int(len(x)),
            "mean": float(x.mean()),
            "std": float(x.std()),
            "p10": float(q[0]),
            "median": float(q[1]),
            "p90": float(q[2]),
        }

    result = {
        "episodes_per_dataset": args.episodes,
        "discriminator_steps": args.steps,
        "train_seconds": round(train_s, 1),
        "score_seconds": {k: round(v, 1) for k, v in score_s.items()},
        "expert_test": summary(expert),
        "random_test": summary(random),
        "auc_expert_above_random": auc,
        "command": f"python scripts/bench/maze_scoring.py --episodes {args.episodes} --steps {args.steps}",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    rows = "\n".join(
        f"| {name} | {s['frames']} | {s['mean']:.2f} | {s['std']:.2f} | {s['p10']:.2f} | {s['median']:.2f} | {s['p90']:.2f} |"
        for name, s in (
            ("expert (held out)", result["expert_test"]),
            ("random policy (held out)", result["random_test"]),
        )
    )
    args.out.with_suffix(".md").write_text(
        f"# Scoring Maze frames with a trained DRAIL discriminator\n\n"
        f"DRAIL reward model trained {args.steps} steps on {args.episodes} expert vs {args.episodes} random-policy "
        f"episodes ({train_s:.0f} s); `lerobot-drail-score` (mean of 8 draws per frame) on held-out datasets "
        f"({args.episodes} episodes each, env seeds from 1000).\n\n"
        f"| frames | n | mean | std | p10 | median | p90 |\n|---|---|---|---|---|---|---|\n{rows}\n\n"
        f"P(expert frame scores above random-policy frame) = {auc:.3f}\n\n`{result['command']}`\n"
    )
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
