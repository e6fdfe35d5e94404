"""torch intra-op threads for the inference commands: 1 thread against N, in one run.

Two workloads, each timed at every thread count in rotating order:

- **policy**: one policy call with a batch of one observation (`policy_actions`, as
  `lerobot-drail-convert --source=policy:` records), FetchPush's zoo policy (PPO, 256x256);
- **scoring**: `score_frames` of `lerobot-drail-score` over a small FetchPush expert dataset with
  the zoo's DRAIL reward model (8 draws per frame), in frames per second.

The load average is printed beside the figures: the gap between the thread counts grows with
the other processes on the cores (OpenMP threads wait for each other at every op).

    python scripts/bench/torch_threads.py --threads 1 2 --rounds 3 --out results/torch_threads/report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import cpu_model  # noqa: E402

import lerobot_drail  # noqa: E402, F401  (registers the policy and reward model types)
from lerobot_drail.io.repos import zoo_repo_dir  # noqa: E402
from lerobot_drail.rewards.scoring import make_adversarial_frame_scorer  # noqa: E402
from lerobot_drail.runs.checkpoint import load_policy  # noqa: E402
from lerobot_drail.runs.evaluation import policy_actions  # noqa: E402
from lerobot_drail.scripts.score import DatasetRef, load_reward_model, load_source, score_frames  # noqa: E402
from lerobot_drail.tasks import get_task  # noqa: E402

ZOO_MODEL = "lerobot_drail/fetch_push_drail"


def time_policy(policy, pre, post, task, obs: np.ndarray, calls: int) -> float:
    """Microseconds per policy call (batch of one)."""
    with torch.inference_mode():
        policy_actions(policy, obs, task, torch.device("cpu"), pre, post)
        start = time.perf_counter()
        for _ in range(calls):
            policy_actions(policy, obs, task, torch.device("cpu"), pre, post)
    return (time.perf_counter() - start) / calls * 1e6


def time_scoring(scorer, dataset) -> tuple[float, float]:
    """Frames per second of one pass over the dataset, and the scores' sum (a check that the
    thread count changes nothing)."""
    start = time.perf_counter()
    scores = score_frames(scorer, dataset)
    return len(scores) / (time.perf_counter() - start), float(scores.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--policy_calls", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=20, help="FetchPush expert episodes to score")
    parser.add_argument("--out", type=Path, default=None, help="writes <out>.json and <out>.md")
    args = parser.parse_args()

    folder = zoo_repo_dir(ZOO_MODEL)
    policy, pre, post, _ = load_policy(str(folder))
    policy.eval()
    task = get_task("fetch_push")
    obs = np.zeros((1, task.obs_dim), dtype=np.float32)
    model = load_reward_model(folder / "reward_model", "cpu")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "fetch_push"
        subprocess.run(
            [sys.executable, "-m", "lerobot_drail.scripts.convert", "--task=fetch_push",
             f"--n_episodes={args.episodes}", f"--root={root}"],
            check=True, stdout=subprocess.DEVNULL,
        )  # fmt: skip
        dataset = load_source(DatasetRef(repo_id="bench/fetch_push", root=str(root)))
        scorer = make_adversarial_frame_scorer(model, batch_size=256, n_samples=None, seed=0)
        policy_us: dict[int, list[float]] = {n: [] for n in args.threads}
        frames_s: dict[int, list[float]] = {n: [] for n in args.threads}
        sums: dict[int, set[float]] = {n: set() for n in args.threads}
        loads = []
        for r in range(args.rounds + 1):  # round 0 warms up
            order = args.threads[r % len(args.threads) :] + args.threads[: r % len(args.threads)]
            for n in order:
                torch.set_num_threads(n)
                us = time_policy(policy, pre, post, task, obs, args.policy_calls)
                fps, total = time_scoring(scorer, dataset)
                if r:
                    policy_us[n].append(us)
                    frames_s[n].append(fps)
                    sums[n].add(round(total, 4))
            loads.append(os.getloadavg()[0])
        n_frames = dataset.meta.total_frames

    base = args.threads[0]
    rows = []
    for n in args.threads:
        us, fps = statistics.median(policy_us[n]), statistics.median(frames_s[n])
        rows.append({
            "threads": n, "policy_call_us": us, "scoring_frames_per_s": fps,
            "policy_ratio": us / statistics.median(policy_us[base]),
            "scoring_ratio": fps / statistics.median(frames_s[base]), "score_sums": sorted(sums[n]),
        })  # fmt: skip
    result = {
        "command": " ".join(["python", "scripts/bench/torch_threads.py", *sys.argv[1:]]),
        "machine": f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()}",
        "torch": torch.__version__,
        "load_average_1min": loads,
        "frames": n_frames,
        "rounds": args.rounds,
        "rows": rows,
    }
    lines = [
        f"`{result['command']}`",
        "",
        f"Machine: {result['machine']}; torch {torch.__version__}; load average (1 min) "
        + ", ".join(f"{x:.1f}" for x in loads)
        + f"; medians of {args.rounds} rounds; {n_frames} frames scored per pass.",
        "",
        f"| threads | policy call, batch 1 (us) | x {base} thread(s) | scoring (frames/s) | x {base} thread(s) |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['threads']} | {row['policy_call_us']:.0f} | {row['policy_ratio']:.2f} | "
            f"{row['scoring_frames_per_s']:.1f} | {row['scoring_ratio']:.2f} |"
        )
    same = len({tuple(row["score_sums"]) for row in rows}) == 1
    lines += ["", f"Scores identical at every thread count: {'yes' if same else 'NO'}."]
    print("\n".join(lines))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
        args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
