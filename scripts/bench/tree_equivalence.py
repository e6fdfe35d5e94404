#!/usr/bin/env python
"""The same commands on two commits give identical datasets, metrics and weights.

Checks out both commits as temporary git worktrees, runs one fixed list of commands in each with
that tree first on `PYTHONPATH` (same interpreter, same seeds, same output names), then compares
what they wrote:

- every dataset file (parquet, `meta/*.json`, card) byte for byte;
- every `metrics.jsonl` line with wall-clock fields removed;
- every tensor of every `.safetensors` file, bit for bit;
- every `eval_info.json` with its timing fields removed, and every `meta/stats.json` as parsed JSON
  (LeRobot writes its keys in an order that changes from process to process).

    python scripts/bench/tree_equivalence.py --old=5219180 --new=HEAD \
        --output=results/tree_equivalence/layers.json

Exits 1 when anything differs and prints the first differences.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]

# One short run of each kind: recording (MuJoCo Maze and the Sine toy), online adversarial
# training with a diffusion reward, offline BC, and the evaluation command.
COMMANDS: list[list[str]] = [
    ["convert", "--task=maze", "--n_episodes=10", "--root={out}/datasets/maze"],
    ["convert", "--task=sine", "--root={out}/datasets/sine"],
    [
        "train",
        "--config_path=configs/maze/drail.yaml",
        "--dataset.root={out}/datasets/maze",
        "--total_env_steps=8192",
        "--eval.every_env_steps=4096",
        "--save_every_env_steps=4096",
        "--eval.n_episodes=5",
        "--output_dir={out}/train/maze_drail",
    ],
    [
        "train",
        "--config_path=configs/maze/bc.yaml",
        "--dataset.root={out}/datasets/maze",
        "--epochs=3",
        "--eval.n_episodes=5",
        "--output_dir={out}/train/maze_bc",
    ],
    [
        "eval",
        "--policy.path={out}/train/maze_drail/checkpoints/last",
        "--n_episodes=5",
        "--output_dir={out}/eval/maze_drail",
    ],
]

# Durations and rates: every key ending in `_s` (`wall_time_s`, `eval_ep_s`, `steps_per_s`, ...).
WALL_CLOCK_SUFFIX = "_s"


def run_commands(tree: Path, out: Path) -> list[float]:
    """Runs COMMANDS with `tree`'s package first on the path; returns each command's seconds."""
    env = {**os.environ, "PYTHONPATH": str(tree), "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    seconds = []
    for command, *args in COMMANDS:
        argv = [a.format(out=out) for a in args]
        code = (
            f"import sys; from lerobot_drail.scripts.{command} import main; sys.argv[1:] = {argv!r}; main()"
        )
        start = time.monotonic()
        subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
        seconds.append(round(time.monotonic() - start, 1))
    return seconds


def _without_wall_clock(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items() if not k.endswith(WALL_CLOCK_SUFFIX)}
    if isinstance(value, list):
        return [_without_wall_clock(v) for v in value]
    return value


def json_leaves(value: Any, prefix: str = "") -> dict[str, Any]:
    """A JSON value's leaves by their dotted path."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in json_leaves(item, f"{prefix}.{key}").items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in json_leaves(item, f"{prefix}[{i}]").items()}
    return {prefix: value}


def json_differences(old: Path, new: Path, limit: int = 5) -> list[str]:
    """The first leaves where two JSON (or JSON lines) files differ, as `path: old != new`."""

    def load(path: Path) -> Any:
        text = path.read_text()
        return (
            [json.loads(line) for line in text.splitlines()] if path.suffix == ".jsonl" else json.loads(text)
        )

    a, b = json_leaves(_without_wall_clock(load(old))), json_leaves(_without_wall_clock(load(new)))
    keys = [k for k in sorted(a.keys() | b.keys()) if a.get(k) != b.get(k)]
    return [f"{k}: {a.get(k)!r} != {b.get(k)!r}" for k in keys[:limit]] + (
        [f"... {len(keys) - limit} more"] if len(keys) > limit else []
    )


def fingerprint(out: Path) -> dict[str, str]:
    """Relative path -> a hash of what must be identical in that file."""
    from safetensors.numpy import load_file

    prints: dict[str, str] = {}
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        rel = str(path.relative_to(out))
        if path.suffix == ".safetensors":
            tensors = load_file(str(path))
            digest = hashlib.sha256()
            for name in sorted(tensors):
                digest.update(name.encode() + tensors[name].tobytes() + str(tensors[name].dtype).encode())
            prints[rel] = digest.hexdigest()
        elif path.name == "metrics.jsonl":
            lines = [_without_wall_clock(json.loads(line)) for line in path.read_text().splitlines()]
            prints[rel] = hashlib.sha256(json.dumps(lines, sort_keys=True).encode()).hexdigest()
        elif path.name in ("eval_info.json", "stats.json"):
            # LeRobot writes stats.json's keys in set order, which changes from process to process.
            prints[rel] = hashlib.sha256(
                json.dumps(_without_wall_clock(json.loads(path.read_text())), sort_keys=True).encode()
            ).hexdigest()
        elif "datasets" in path.parts and path.suffix in {".parquet", ".json", ".jsonl", ".md"}:
            prints[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return prints


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []:
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="commit of the first tree")
    parser.add_argument("--new", default="HEAD", help="commit of the second tree")
    parser.add_argument("--output", type=Path, help="write the comparison as JSON here")
    args = parser.parse_args()
    commits = {
        side: subprocess.run(
            ["git", "rev-parse", "--short", ref], cwd=REPO, check=True, capture_output=True, text=True
        ).stdout.strip()
        for side, ref in (("old", args.old), ("new", args.new))
    }
    work = Path(tempfile.mkdtemp(prefix="tree_equivalence_"))
    try:
        prints, seconds = {}, {}
        for side, commit in commits.items():
            tree = work / f"tree_{side}"
            subprocess.run(
                ["git", "worktree", "add", "--detach", str(tree), commit],
                cwd=REPO,
                check=True,
                capture_output=True,
            )
            # The same output folder name on both sides: paths written into files are then equal.
            out = work / "out"
            seconds[side] = run_commands(tree, out)
            prints[side] = fingerprint(out)
            shutil.move(str(out), work / f"out_{side}")
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=REPO, check=True)
        old, new = prints["old"], prints["new"]
        differing = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))
        details = {
            k: json_differences(work / "out_old" / k, work / "out_new" / k)
            for k in differing
            if k.endswith((".json", ".jsonl"))
            and (work / "out_old" / k).exists()
            and (work / "out_new" / k).exists()
        }
        report = {
            "commits": commits,
            "commands": [" ".join(["lerobot-drail-" + c, *a]) for c, *a in COMMANDS],
            "files_compared": len(old.keys() | new.keys()),
            "by_kind": {
                kind: sum(1 for k in old if k.endswith(kind))
                for kind in (".safetensors", "metrics.jsonl", "eval_info.json", ".parquet")
            },
            "differing": differing,
            "differences": details,
            "identical": not differing,
            "seconds": seconds,
            "machine": cpu_model(),
            "cpu_count": os.cpu_count(),
        }
        print(json.dumps(report, indent=2))
        if args.output:
            args.output.parent.mkdir(parents=True, exist_ok=True)
            args.output.write_text(json.dumps(report, indent=2) + "\n")
        return 0 if not differing else 1
    finally:
        subprocess.run(["git", "worktree", "prune"], cwd=REPO, check=False)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
