"""Learning curve of one `lerobot-drail-train` run, with same-protocol baselines.

Reads the periodic and final evaluations of the run's metrics.jsonl: the success rate for tasks
judged by success (HandRotate, Maze, ...), the return otherwise (CarRacing, Walker);
x = env steps (PPO runs) or epochs (offline runs). Evaluates, with the run's own evaluation
settings (`eval.n_episodes`, `eval.seed`, `eval.n_envs`, `env_options`), the untrained policy of
the config (same seed, same architecture) and a uniform random-action policy. Writes
`<out>.{md,json,png}`.

    lerobot-drail-train --config_path=configs/car_racing/drail.yaml --total_env_steps=81920 \
        --eval.every_env_steps=16384 --eval.n_episodes=10 --output_dir=outputs/bench/car_racing_drail/seed1
    python scripts/bench/run_learning.py --run outputs/bench/car_racing_drail/seed1 \
        --out results/car_racing_drail/paper_lrs --title "DRAIL on CarRacing"
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
from pathlib import Path

import torch

METRICS = {"return": "avg_sum_reward", "success": "pc_success"}  # name -> evaluation key


def curve(metrics: Path, key: str, metric: str) -> list[dict]:
    points = []
    for line in metrics.read_text().splitlines():
        record = json.loads(line)
        if f"eval_{METRICS[metric]}" in record:
            points.append(
                {
                    key: record[key],
                    metric: record[f"eval_{METRICS[metric]}"],
                    "n_episodes": record["eval_n_episodes"],
                    "wall_time_s": record.get("wall_time_s"),
                    "final": bool(record.get("final", False)),
                }
            )
    return points


def baselines(config_path: str, overrides: list[str], metric: str) -> dict[str, float]:
    """`metric` (average return or success rate) of the config's untrained policy and of
    uniform random actions, with the config's evaluation settings."""
    import draccus
    import numpy as np

    import lerobot_drail  # noqa: F401
    from lerobot_drail.runs.evaluation import UniformRandomPolicy
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.config import TrainConfig
    from lerobot_drail.training.offline import configure_offline_policy
    from lerobot_drail.training.online import configure_models
    from lerobot_drail.training.run import run_evaluation

    torch.set_num_threads(1)
    with draccus.config_type("json" if str(config_path).endswith(".json") else "yaml"):
        cfg = draccus.parse(TrainConfig, config_path=config_path, args=overrides)
    task = get_task(cfg.task)
    torch.manual_seed(cfg.seed)
    if cfg.policy.type == "ppo":
        policy, _ = configure_models(cfg, task)
        pre = post = None
    else:
        stats = {"action": {k: torch.zeros(task.action_dim) for k in ("mean", "min", "max")}}
        stats["action"]["std"] = torch.ones(task.action_dim)
        policy, pre, post = configure_offline_policy(cfg, task, stats)
    untrained = run_evaluation(policy, task, cfg, pre, post)["overall"][METRICS[metric]]
    random_value = run_evaluation(UniformRandomPolicy(task), task, cfg)["overall"][METRICS[metric]]
    return {"untrained": float(untrained), "uniform_random": float(np.float64(random_value))}


def task_metric(config_path: Path) -> str:
    """ "success" for tasks judged by success, else "return"."""
    import lerobot_drail  # noqa: F401
    from lerobot_drail.tasks import get_task

    return "success" if get_task(json.loads(config_path.read_text())["task"]).success_metric else "return"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", required=True)
    ap.add_argument("--note", default="")
    ap.add_argument("--config", help="config of the baselines (default: the run's train_config.json)")
    ap.add_argument("--baselines", help="JSON cache of the baselines: read if present, else written")
    ap.add_argument("--baselines_only", action="store_true", help="only compute (and cache) the baselines")
    ap.add_argument(
        "overrides", nargs="*", help="config overrides for the baselines, e.g. --eval.n_episodes=10"
    )
    args = ap.parse_args()
    run, out = Path(args.run), Path(args.out)
    cache = Path(args.baselines) if args.baselines else None
    pretrained = run / "checkpoints" / "last" / "pretrained_model"
    if not pretrained.is_dir():
        sys.exit(f"error: {run} has no checkpoint (expected {pretrained})")
    metric = task_metric(pretrained / "train_config.json")
    if cache is not None and cache.is_file():
        base = json.loads(cache.read_text())
    else:
        config = args.config or str(pretrained / "train_config.json")
        base = baselines(config, args.overrides, metric)
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps(base, indent=2))
    if args.baselines_only:
        print(base)
        return
    summary = json.loads((pretrained / "training_summary.json").read_text())
    offline = summary.get("env_steps", 0) == 0 and "epochs" in summary
    key = "epoch" if offline else "env_steps"
    points = curve(run / "metrics.jsonl", key, metric)
    unit = "success rate (%)" if metric == "success" else "return"
    machine = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}"
    )
    data = {
        "title": args.title,
        "command": "python " + shlex.join(sys.argv),
        "train_command": summary.get("command"),
        "machine": machine,
        "x": key,
        "metric": metric,
        "points": points,
        "baselines": base,
        "note": args.note,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(data, indent=2))
    n_eps = points[-1]["n_episodes"] if points else "?"
    lines = [
        f"# {args.title}",
        "",
        f"Training: `{summary.get('command')}`",
        "",
        f"Report: `{data['command']}`",
        "",
        f"Machine: {machine}, 1 torch thread, shared with other jobs. Each point: the "
        f"{'success rate' if metric == 'success' else 'average return'} over {n_eps} evaluation "
        "episodes (the run's evaluation settings), one seed.",
        "",
        f"| {key.replace('_', ' ')} | {unit} | wall time (s) |",
        "|---:|---:|---:|",
        f"| untrained policy (same protocol) | {base['untrained']:.1f} | |",
        f"| uniform random actions (same protocol) | {base['uniform_random']:.1f} | |",
    ]
    for p in points:
        wall = "" if p["wall_time_s"] is None else f"{p['wall_time_s']:.0f}"
        lines.append(f"| {p[key]:,}{' (final)' if p['final'] else ''} | {p[metric]:.1f} | {wall} |")
    if args.note:
        lines += ["", args.note]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([p[key] for p in points], [p[metric] for p in points], "o-", color="k", label="trained")
    ax.axhline(base["untrained"], color="tab:orange", ls="--", label="untrained")
    ax.axhline(base["uniform_random"], color="tab:blue", ls=":", label="uniform random")
    ax.set_xlabel(key.replace("_", " "))
    ax.set_ylabel(unit)
    ax.set_title(args.title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    print(f"wrote {out.with_suffix('.md')}, {out.with_suffix('.json')}, {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
