"""Evaluate an RL expert's training checkpoint, ship it as the task's expert, and report its curve.

    python scripts/export_expert.py --task walker --run outputs/experts/walker/seed1 --episodes 20

1. evaluates the run's last checkpoint (or `--checkpoint NAME`) as the task's expert, the way
   `lerobot-drail-convert` records with it (`data.expert_eval.evaluate_expert`: mean action, through the
   task's symmetry if its expert has one), on `--episodes` seeded episodes (seeds from 5000, at
   the demonstration options `task.record_options`), next to a uniform-random policy on the
   same episodes;
2. copies its policy to `lerobot_drail/experts/<task>/` with `expert_info.json` (the run, env
   steps, wall time, this evaluation) unless `--no_export`;
3. writes `results/expert_<task>/report.{md,png,json}`: the run's return (or success) against
   env steps and wall time, from its metrics.jsonl. A run started with `--init_from` (fine-tuning)
   is reported after the run it started from, up to that checkpoint, with env steps and wall
   time counted from the first run's start.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np
import torch
import yaml

import lerobot_drail  # noqa: F401
from lerobot_drail.data.expert_eval import evaluate_expert
from lerobot_drail.experts import export_expert
from lerobot_drail.runs.evaluation import UniformRandomPolicy, evaluate_policy
from lerobot_drail.tasks import get_task

EVAL_ENVS = 10  # the random baseline's batching
REPLAY_EPISODES = 10  # tests/test_experts.py replays this many of the recorded episodes


def summarize(eval_info: dict) -> dict:
    episodes = eval_info["per_episode"]
    returns = np.array([e["sum_reward"] for e in episodes])
    return {
        "n_episodes": len(episodes),
        "pc_success": eval_info["overall"]["pc_success"],
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "return_min": float(returns.min()),
        "returns": [round(float(r), 4) for r in returns],
        "successes": [bool(e["success"]) for e in episodes],
    }


class _TolerantLoader(yaml.SafeLoader):
    """Reads the YAML train configs of older runs, whose enums carry Python tags."""


_TolerantLoader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)


def _read_train_config(path: Path) -> dict:
    text = path.read_text()
    try:
        return json.loads(text)
    except json.JSONDecodeError:  # runs written before train_config.json was JSON
        return yaml.load(text, Loader=_TolerantLoader)


def _run_checkpoint(source: Path) -> Path:
    """The run checkpoint (`<run>/checkpoints/<steps>`) that an `--init_from` folder names: the
    checkpoint itself, its pretrained_model folder, or a copy of that folder kept elsewhere
    (found through its train_config's output_dir and its env steps)."""
    if source.name == "pretrained_model":
        return source.parent
    if (source / "pretrained_model").is_dir():
        return source
    if not (source / "training_summary.json").is_file():
        raise FileNotFoundError(f"the run's --init_from folder {source} is gone")
    summary = json.loads((source / "training_summary.json").read_text())
    output_dir = _read_train_config(source / "train_config.json")["output_dir"]
    checkpoint = Path(output_dir).resolve() / "checkpoints" / f"{summary['env_steps']:09d}"
    if not (checkpoint / "pretrained_model").is_dir():
        raise FileNotFoundError(f"{source} was copied from {checkpoint}, which is gone")
    return checkpoint


def shipped_expert_stages(folder: Path, started: Path | None = None) -> list[dict]:
    """The stages of a shipped expert (`lerobot_drail/experts/<task>/`, started from with
    `--init_from`), from its `expert_info.json`: commands, checkpoints, env steps and wall
    times, without metrics records (its runs' folders are not kept). `started` is the checkpoint
    of the run that started from the folder: where the folder was shipped over since, by an
    expert whose stages hold that checkpoint, the run started from the stages before it."""
    info = json.loads((folder / "expert_info.json").read_text())
    earlier = info.get("init_chain", [])
    # expert_info's env steps and wall time count the whole chain: its own stage is the rest.
    own = {
        "run": info["run"],
        "checkpoint": info["checkpoint"],
        "command": info["train_command"],
        **{key: info[key] - sum(stage[key] for stage in earlier) for key in ("env_steps", "wall_time_s")},
    }
    stages = [{**stage, "metrics": []} for stage in [*earlier, own]]
    if started is not None:
        for i, stage in enumerate(stages):
            if (
                Path(stage["run"]).resolve() == started.parent.parent.resolve()
                and stage["checkpoint"] == started.name
            ):
                return stages[:i]
    return stages


def training_stages(checkpoint: Path) -> list[dict]:
    """The runs that trained `checkpoint`, first run first: for each, its command, the
    checkpoint it ended at, its env steps and wall time, and its metrics records, with env
    steps and wall time offset by the stages before it. A run started from a shipped expert
    continues that expert's stages (`shipped_expert_stages`)."""
    summary = json.loads((checkpoint / "pretrained_model" / "training_summary.json").read_text())
    train_config = _read_train_config(checkpoint / "pretrained_model" / "train_config.json")
    stages = []
    init_from = train_config.get("init_from")
    if init_from and (Path(init_from) / "expert_info.json").is_file():
        stages = shipped_expert_stages(Path(init_from), started=checkpoint)
    elif init_from:
        stages = training_stages(_run_checkpoint(Path(init_from).resolve()))
    steps0 = sum(stage["env_steps"] for stage in stages)
    wall0 = sum(stage["wall_time_s"] for stage in stages)
    run = checkpoint.parent.parent
    records = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        record = json.loads(line)
        if record["env_steps"] <= summary["env_steps"]:
            record["env_steps"] += steps0
            if "wall_time_s" in record:
                record["wall_time_s"] += wall0
            records.append(record)
    stage = {
        "run": str(run),
        "checkpoint": checkpoint.name,
        "command": summary["command"],
        "env_steps": summary["env_steps"],
        "wall_time_s": summary["wall_time_s"],
        "metrics": records,
    }
    return [*stages, stage]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True)
    ap.add_argument("--run", required=True, type=Path, help="training run folder")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument(
        "--checkpoint", default="last", help="checkpoint name in <run>/checkpoints (default: last)"
    )
    ap.add_argument("--no_export", action="store_true", help="only evaluate and report")
    args = ap.parse_args()
    torch.set_num_threads(1)
    task = get_task(args.task)
    checkpoint = (args.run / "checkpoints" / args.checkpoint).resolve()
    if not (checkpoint / "pretrained_model" / "model.safetensors").is_file():
        sys.exit(f"error: {args.run} has no checkpoint checkpoints/{args.checkpoint}")
    summary = json.loads((checkpoint / "pretrained_model" / "training_summary.json").read_text())
    expert = task.make_expert(path=checkpoint / "pretrained_model")
    options = dict(task.record_options)
    runs = {
        "expert": evaluate_expert(expert, task, args.episodes, args.seed, options=options),
        "random": evaluate_policy(
            UniformRandomPolicy(task, seed=0),
            task,
            args.episodes,
            args.seed,
            n_envs=EVAL_ENVS,
            options=options,
        ),
    }
    measured = {name: summarize(info) for name, info in runs.items()}
    stages = training_stages(checkpoint)
    info = {
        "task": task.name,
        "run": str(args.run),
        "checkpoint": checkpoint.name,
        "env_steps": sum(stage["env_steps"] for stage in stages),
        "wall_time_s": sum(stage["wall_time_s"] for stage in stages),
        "train_command": summary["command"],
        **(
            {"init_chain": [{k: v for k, v in st.items() if k != "metrics"} for st in stages[:-1]]}
            if len(stages) > 1
            else {}
        ),
        "evaluation": {
            "command": "python " + " ".join(sys.argv),
            "seeds": f"{args.seed}..{args.seed + args.episodes - 1}",
            "options": options,
            "action": "Gaussian mean",
            "runner": "expert",  # data.expert_eval.evaluate_expert, one env, as the recorder acts
            **({"symmetry": expert.symmetry_note} if expert.symmetry is not None else {}),
            "replay_episodes": REPLAY_EPISODES,
            "n_envs": EVAL_ENVS,
            **measured,
        },
    }
    if not args.no_export:
        print(f"exported to {export_expert(task.name, checkpoint, info)}")

    metrics = [record for stage in stages for record in stage["metrics"]]
    train = [m for m in metrics if "train_env_return" in m and m.get("train_env_return") is not None]
    evals = [m for m in metrics if "eval_avg_sum_reward" in m]
    key = "eval_pc_success" if task.success_metric else "eval_avg_sum_reward"
    out = Path("results") / f"expert_{task.name}" / "report"
    out.parent.mkdir(exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({**info, "evals": evals}, indent=2))
    _plot(out.with_suffix(".png"), task, train, evals, key, [st["env_steps"] for st in stages[:-1]])
    unit = "success rate (%)" if task.success_metric else "return"
    lines = [
        f"# {task.name} expert: PPO on the task reward",
        "",
        *[
            f"Training{f' (stage {i + 1})' if len(stages) > 1 else ''}: `{st['command']}` "
            f"({st['env_steps']:,} env steps to checkpoint {st['checkpoint']}, "
            f"{st['wall_time_s'] / 3600:.2f} h wall time on a shared 2-core machine)."
            for i, st in enumerate(stages)
        ],
        f"Report: `{info['evaluation']['command']}`; machine {platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, 1 thread.",
        "",
        f"Evaluation of checkpoint {checkpoint.name} on {args.episodes} episodes, seeds "
        f"{info['evaluation']['seeds']}, options {options}, mean action"
        + (f", {expert.symmetry_note}" if expert.symmetry is not None else "")
        + " (as `lerobot-drail-convert` records); same episodes with uniform random actions:",
        "",
        "| policy | success | return mean ± std | min |",
        "|---|---:|---:|---:|",
        *[
            f"| {name} | {m['pc_success']:.1f}% | {m['return_mean']:.1f} ± {m['return_std']:.1f} | {m['return_min']:.1f} |"
            for name, m in measured.items()
        ],
        "",
        f"Periodic evaluations during training ({unit}, trainer's settings, the policy alone"
        + ("; env steps and wall time count from the first stage" if len(stages) > 1 else "")
        + "):",
        "",
        "| env steps | wall time (h) | value |",
        "|---:|---:|---:|",
        *[f"| {m['env_steps']:,} | {_wall(train, m['env_steps']):.2f} | {m[key]:.1f} |" for m in evals],
        "",
        f"![curve]({out.name}.png)",
    ]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _wall(train: list[dict], env_steps: int) -> float:
    before = [m["wall_time_s"] for m in train if m["env_steps"] <= env_steps]
    return (before[-1] if before else 0.0) / 3600


def _plot(path: Path, task, train: list[dict], evals: list[dict], key: str, stage_ends: list[int]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train_key = "train_success_rate" if task.success_metric else "train_env_return"
    scale = 100.0 if task.success_metric else 1.0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, x_of, label in (
        (axes[0], lambda m: m["env_steps"] / 1e6, "env steps (M)"),
        (axes[1], lambda m: _wall(train, m["env_steps"]), "wall time (h)"),
    ):
        ax.plot(
            [x_of(m) for m in train], [scale * m[train_key] for m in train], lw=1, label="training episodes"
        )
        if evals:
            ax.plot([x_of(m) for m in evals], [m[key] for m in evals], "o-", label="evaluation")
        for end in np.cumsum(stage_ends):
            x = end / 1e6 if ax is axes[0] else _wall(train, int(end))
            ax.axvline(x, color="gray", ls=":", lw=1, label="next stage (init_from) starts")
        ax.set_xlabel(label)
        ax.set_ylabel("success rate (%)" if task.success_metric else "return")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{task.name} expert (PPO on the task reward)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
