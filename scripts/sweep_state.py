"""Save a sweep's run folders into a small tree that can be committed, and put them back.

    python scripts/sweep_state.py save outputs/sweeps/paper_budget results/paper_budget/runs
    python scripts/sweep_state.py restore results/paper_budget/runs outputs/sweeps/paper_budget

`save` keeps, per run folder (`<task>/<method>[/<axis>=<value>]/seed<k>`): `metrics.jsonl` and
the last checkpoint whole (`checkpoints/<step>/` and the `last` link) for a run that is not
finished, so the sweep resumes it from there on another machine; for a finished run only what
`lerobot-drail-report` and the sweep read (`metrics.jsonl`, the final checkpoint's
`eval_info.json`, `pretrained_model/{train_config,training_summary,provenance}.json`, the `last`
link); the finished runs of the `--weights` method (default drail, the zoo's source) keep their
policy and reward model too, without the optimizer state. With `--max_checkpoint_mb`, an
unfinished run whose last checkpoint is larger is saved without its reward model's optimizer
state (`training_state/reward_model/`, twice the reward model's size under Adam) when that
brings it under the limit: on another machine the run resumes from that checkpoint with a fresh
reward-model optimizer, which its `provenance.json` records (`fresh_optimizers`). Still over the
limit, it keeps only its `metrics.jsonl` and starts again from the beginning there.
Older checkpoints are dropped. `restore` copies a saved tree into a sweep folder, never over a
run folder that has a later checkpoint than the saved one.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from lerobot_drail.runs.checkpoint import last_checkpoint
from lerobot_drail.sweep.grid import RunState, run_state

RECORDS = ("train_config.json", "training_summary.json", "provenance.json")


def run_folders(sweep_dir: Path) -> list[Path]:
    """Every run folder under `sweep_dir` (those with a `checkpoints/` folder or metrics)."""
    return sorted(
        p
        for p in sweep_dir.rglob("seed*")
        if p.is_dir() and ((p / "checkpoints").is_dir() or (p / "metrics.jsonl").is_file())
    )


def folder_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink()) / 2**20


def save_run(run: Path, dest: Path, keep_weights: bool, max_checkpoint_mb: float | None = None) -> str:
    state = run_state(run)
    last = last_checkpoint(run)
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    if (run / "metrics.jsonl").is_file():
        shutil.copy2(run / "metrics.jsonl", dest / "metrics.jsonl")
    if last is None:
        return f"{state.value}: no checkpoint"
    target = dest / "checkpoints" / last.name
    if state is not RunState.FINISHED and max_checkpoint_mb is not None:
        size = folder_mb(last)
        if size > max_checkpoint_mb:
            optimizer = last / "training_state" / "reward_model"
            lighter = size - folder_mb(optimizer) if optimizer.is_dir() else size
            over = f"checkpoint {last.name} ({size:.0f} MB) is over --max_checkpoint_mb {max_checkpoint_mb:g}"
            if lighter > max_checkpoint_mb:
                return f"{state.value}: {over}: only metrics.jsonl saved (on another machine the run starts again)"
            shutil.copytree(
                last,
                target,
                symlinks=True,
                ignore=lambda d, names: ["reward_model"] if Path(d) == optimizer.parent else [],
            )
            (dest / "checkpoints" / "last").symlink_to(last.name)
            return (
                f"{state.value}: {over}: saved without the reward model's optimizer state ({lighter:.0f} MB; "
                "on another machine it resumes with a fresh one)"
            )
    if state is RunState.FINISHED and not keep_weights:
        (target / "pretrained_model").mkdir(parents=True)
        shutil.copy2(last / "eval_info.json", target / "eval_info.json")
        for name in RECORDS:
            if (last / "pretrained_model" / name).is_file():
                shutil.copy2(last / "pretrained_model" / name, target / "pretrained_model" / name)
    elif state is RunState.FINISHED:  # weights, no optimizer state
        shutil.copytree(last, target, symlinks=True, ignore=shutil.ignore_patterns("training_state"))
    else:
        shutil.copytree(last, target, symlinks=True)
    (dest / "checkpoints" / "last").symlink_to(last.name)
    return f"{state.value}: {last.name}"


def restore_run(saved: Path, run: Path) -> str:
    saved_last = last_checkpoint(saved)
    here = last_checkpoint(run) if run.exists() else None
    if saved_last is None:
        return "nothing saved"
    if here is not None and int(here.name) >= int(saved_last.name):
        return f"kept {run} (its checkpoint {here.name} is not older than the saved {saved_last.name})"
    if run.exists():
        shutil.rmtree(run)
    shutil.copytree(saved, run, symlinks=True)
    return f"restored {saved_last.name}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=("save", "restore"))
    parser.add_argument("source", type=Path)
    parser.add_argument("dest", type=Path)
    parser.add_argument("--weights", default="drail", help="method whose finished runs keep their weights")
    parser.add_argument(
        "--max_checkpoint_mb",
        type=float,
        default=None,
        help="save: an unfinished run with a larger last checkpoint keeps only its metrics",
    )
    args = parser.parse_args(argv)
    if not args.source.is_dir():
        print(f"error: {args.source} is not a folder", file=sys.stderr)
        return 2
    for run in run_folders(args.source):
        rel = run.relative_to(args.source)
        if args.action == "save":
            method = rel.parts[1] if len(rel.parts) > 1 else ""
            kept = save_run(run, args.dest / rel, method == args.weights, args.max_checkpoint_mb)
            print(f"{rel}: {kept}")
        else:
            print(f"{rel}: {restore_run(run, args.dest / rel)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
