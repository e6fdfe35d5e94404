"""Scripted-expert success rate per task and per level of a task option (e.g. Fetch noise level).

Episode i of every (task, level) resets the env with seed `seed + i`; the expert is the one
`lerobot-drail-convert` records with. As a same-run baseline, a uniformly random policy runs on
the same seeded episodes.

    python scripts/bench/expert_success.py --tasks fetch_push fetch_pick --option noise \
        --levels 1.0 1.25 1.5 1.75 2.0 --episodes 100 --out results/expert_fetch/report
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from bench_report import cpu_model


def run_episodes(task, level_options: dict, episodes: int, seed: int, policy: str) -> dict:
    """Success rate and mean length of `policy` ("expert" or "random") over seeded episodes."""
    env = task.make_env(**level_options)
    expert = task.make_expert(seed=seed) if policy == "expert" else None
    rng = np.random.default_rng(seed)
    successes, lengths, steps = 0, [], 0
    start = time.perf_counter()
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            if expert is not None:
                expert.reset(env, obs)
            while True:
                if expert is not None:
                    action = expert.act(obs)
                else:
                    action = rng.uniform(env.action_space.low, env.action_space.high)
                obs, _, terminated, truncated, info = env.step(action)
                steps += 1
                if terminated or truncated:
                    break
            successes += bool(info["is_success"])
            lengths.append(env.elapsed_steps)
    finally:
        env.close()
    return {
        "success_rate": successes / episodes,
        "successes": successes,
        "episodes": episodes,
        "mean_episode_length": float(np.mean(lengths)),
        "env_steps_per_s": steps / (time.perf_counter() - start),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", nargs="+", default=["fetch_push", "fetch_pick"])
    ap.add_argument(
        "--option", default=None, help="task option to vary; default the tasks' only record option"
    )
    ap.add_argument("--levels", type=float, nargs="+", default=[1.0, 1.25, 1.5, 1.75, 2.0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no_random", action="store_true", help="skip the random-policy baseline")
    ap.add_argument("--out", default="results/expert_fetch/report")
    args = ap.parse_args()
    if args.episodes <= 0:
        sys.exit("error: --episodes must be positive")

    import torch

    torch.set_num_threads(1)
    from lerobot_drail.tasks import UnknownTaskError, get_task

    tasks = []
    for name in args.tasks:
        try:
            task = get_task(name)
        except UnknownTaskError as e:
            sys.exit(f"error: {e}")
        if task.make_expert is None:
            sys.exit(f"error: task {name} has no scripted expert")
        option = args.option
        if option is None:
            if len(task.record_options) != 1:
                sys.exit(
                    f"error: task {name} has record options {sorted(task.record_options)}; pass --option"
                )
            option = next(iter(task.record_options))
        if option not in task.record_options:
            sys.exit(
                f"error: task {name} has no option {option!r} (its options: {sorted(task.record_options)})"
            )
        tasks.append((task, option))

    rows = []
    for task, option in tasks:
        for level in args.levels:
            opts = {**task.record_options, option: level}
            row = {"task": task.name, "option": option, "level": level}
            row["expert"] = run_episodes(task, opts, args.episodes, args.seed, "expert")
            if not args.no_random:
                row["random"] = run_episodes(task, opts, args.episodes, args.seed, "random")
            rows.append(row)
            msg = f"{task.name} {option}={level}: expert {row['expert']['success_rate']:.2f}"
            if "random" in row:
                msg += f", random {row['random']['success_rate']:.2f}"
            print(msg, flush=True)

    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    machine = f"{cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__} CPU, 1 thread"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "seed": args.seed, "rows": rows}, indent=2) + "\n"
    )
    lines = [
        "# Scripted-expert success rate per task and level",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}. Episode i of every row resets the env with seed {args.seed} + i; "
        "the random policy (uniform actions) runs on the same episodes as a baseline.",
        "",
        "| task | level | expert success | expert mean length | random success |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        e = r["expert"]
        rand = f"{100 * r['random']['success_rate']:.0f} %" if "random" in r else "-"
        lines.append(
            f"| {r['task']} | {r['option']}={r['level']:.2f} | {100 * e['success_rate']:.0f} % "
            f"({e['successes']}/{e['episodes']}) | {e['mean_episode_length']:.1f} | {rand} |"
        )
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
