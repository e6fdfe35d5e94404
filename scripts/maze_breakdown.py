"""Where a Maze policy fails: success by demonstrated cells and by path length.

Reads the `eval_info.json` of a Maze evaluation (`lerobot-drail-eval`, or a training run's final
evaluation), rebuilds each episode's start and goal from its seed (resets are deterministic), and
splits the success rate by whether the start lies in the demonstrations' start cells and the goal
in their goal cells (at the dataset's coverage), and by the shortest cell-path length between them.

    python scripts/maze_breakdown.py outputs/main/maze_drail/eval/eval_info.json --coverage 0.5 \
        --out results/main_job_maze_breakdown
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_drail.tasks.maze import MazeEnv, coverage_subsets, grid_distances

PATH_BUCKETS = ((0, 0), (1, 3), (4, 6), (7, 9), (10, 99))


def episode_cells(eval_info: dict) -> list[dict]:
    """Start cell, goal cell and success of every episode of a Maze `eval_info` dict."""
    settings = eval_info.get("eval_settings", {})
    if settings.get("task") != "maze":
        raise ValueError(f"not a Maze evaluation (task {settings.get('task')!r})")
    options = settings.get("options") or {}
    env = MazeEnv(coverage=float(options.get("coverage", 1.0)))
    rows = []
    for episode in eval_info["per_episode"]:
        obs, _ = env.reset(seed=int(episode["seed"]))
        rows.append(
            {
                "start": env.cell_of(obs[:2]),
                "goal": env.cell_of(obs[4:6]),
                "success": bool(episode["success"]),
            }
        )
    env.close()
    return rows


def breakdown(rows: list[dict], coverage: float) -> dict:
    """Success rates (%) by demonstrated-cell group and by path length."""
    starts, goals = (set(cells) for cells in coverage_subsets(coverage))

    def rate(selected: list[dict]) -> dict:
        n = len(selected)
        return {"n": n, "pc_success": 100.0 * sum(r["success"] for r in selected) / n if n else None}

    groups = {
        "start and goal demonstrated": lambda r: r["start"] in starts and r["goal"] in goals,
        "start demonstrated, goal not": lambda r: r["start"] in starts and r["goal"] not in goals,
        "goal demonstrated, start not": lambda r: r["start"] not in starts and r["goal"] in goals,
        "neither demonstrated": lambda r: r["start"] not in starts and r["goal"] not in goals,
    }
    distance = {}
    for r in rows:
        goal = r["goal"]
        if goal not in distance:
            distance[goal] = grid_distances(goal)
        r["path_cells"] = distance[goal][r["start"]]
    return {
        "coverage": coverage,
        "overall": rate(rows),
        "by_demonstrated_cells": {name: rate([r for r in rows if keep(r)]) for name, keep in groups.items()},
        "by_path_length": {
            (f"{lo}" if lo == hi else f"{lo}-{hi}" if hi < 99 else f"{lo}+"): rate(
                [r for r in rows if lo <= r["path_cells"] <= hi]
            )
            for lo, hi in PATH_BUCKETS
        },
    }


def markdown(result: dict, source: str) -> str:
    def cell(entry: dict) -> str:
        return "n/a" if entry["pc_success"] is None else f"{entry['pc_success']:.1f}"

    lines = [
        f"# Maze success breakdown: `{source}`",
        "",
        f"Overall: {cell(result['overall'])} % over {result['overall']['n']} episodes. Demonstrated cells: "
        f"the start and goal subsets at coverage {result['coverage']}.",
        "",
        "| episodes whose | episodes | success (%) |",
        "|---|---:|---:|",
    ]
    lines += [f"| {k} | {v['n']} | {cell(v)} |" for k, v in result["by_demonstrated_cells"].items()]
    lines += ["", "| shortest path (cells) | episodes | success (%) |", "|---|---:|---:|"]
    lines += [f"| {k} | {v['n']} | {cell(v)} |" for k, v in result["by_path_length"].items()]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("eval_info", type=Path, help="eval_info.json of a Maze evaluation")
    ap.add_argument("--coverage", type=float, default=0.5, help="the demonstrations' coverage")
    ap.add_argument("--out", type=Path, default=None, help="write <out>.md and <out>.json")
    args = ap.parse_args()
    try:
        eval_info = json.loads(args.eval_info.read_text())
        result = breakdown(episode_cells(eval_info), args.coverage)
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {args.eval_info}: {e}", file=sys.stderr)
        sys.exit(2)
    text = markdown(result, str(args.eval_info))
    print(text, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(
            json.dumps({"source": str(args.eval_info), **result}, indent=2)
        )
        args.out.with_suffix(".md").write_text(text)


if __name__ == "__main__":
    main()
