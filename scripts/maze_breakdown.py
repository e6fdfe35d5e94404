"""Where a Maze policy fails: success by demonstrated cells and by path length.

Reads the `eval_info.json` of a Maze evaluation (`lerobot-drail-eval`, or a training run's final
evaluation), rebuilds each episode's start and goal from its seed (resets are deterministic), and
splits the success rate by whether the start lies in the demonstrations' start cells and the goal
in their goal cells (at the dataset's coverage), and by the shortest cell-path length between them.

    python scripts/maze_breakdown.py outputs/main/maze_drail/eval/eval_info.json --coverage 0.5 \
        --out results/main_job/breakdown

Given several evaluations, or a sweep folder (every finished Maze run's final evaluation,
`<sweep>/maze/<method>/[<axis>/]seed<k>/checkpoints/last/eval_info.json`), it writes one table:
each run's overall and per-group success, and each method's mean over its runs.

    python scripts/maze_breakdown.py outputs/sweeps/maze_faithful --out results/maze_5m/breakdown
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


def sweep_evaluations(folder: Path) -> list[Path]:
    """The final evaluation of each finished Maze run of a sweep folder, in path order: its
    `checkpoints/last/eval_info.json`, or in a reduced run folder its latest checkpoint's."""
    found = []
    for checkpoints in sorted((folder / "maze").glob("**/seed*/checkpoints")):
        last = checkpoints / "last" / "eval_info.json"
        if last.is_file():
            found.append(last)
            continue
        steps = sorted(p for p in checkpoints.glob("*/eval_info.json") if p.parent.name.isdigit())
        if steps:
            found.append(steps[-1])
    return found


def run_label(path: Path) -> str:
    """`<method>[/<axis>]/seed<k>` of a sweep run's evaluation, else the path."""
    parts = path.parts
    if "checkpoints" in parts and "maze" in parts:
        start = len(parts) - parts[::-1].index("maze")
        return "/".join(parts[start : parts.index("checkpoints", start)])
    return str(path)


def table_markdown(results: list[tuple[str, dict]], source: str) -> str:
    """One row per run and one per method (mean over its runs) of overall and per-group success."""
    groups = list(results[0][1]["by_demonstrated_cells"])

    def cell(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.1f}"

    def mean(values: list[float | None]) -> float | None:
        known = [v for v in values if v is not None]
        return sum(known) / len(known) if known else None

    header = "| run | episodes | overall | " + " | ".join(groups) + " |"
    lines = [
        f"# Maze success breakdown: `{source}`",
        "",
        f"Success (%) of each run's final evaluation, overall and by whether the episode's start and "
        f"goal lie in the demonstrations' start and goal cells (coverage {results[0][1]['coverage']}); "
        "in brackets, the episodes of each group in the first run (every run is evaluated on the same "
        "seeds, so on the same episodes).",
        "",
        header,
        "|---|---:|---:|" + "---:|" * len(groups),
    ]
    first = results[0][1]["by_demonstrated_cells"]
    lines[-2] = "| run | episodes | overall | " + " | ".join(f"{g} ({first[g]['n']})" for g in groups) + " |"
    for label, result in results:
        row = [cell(result["by_demonstrated_cells"][g]["pc_success"]) for g in groups]
        lines.append(
            f"| {label} | {result['overall']['n']} | {cell(result['overall']['pc_success'])} | "
            + " | ".join(row)
            + " |"
        )
    methods: dict[str, list[dict]] = {}
    for label, result in results:
        methods.setdefault(label.split("/seed")[0], []).append(result)
    lines += ["", "Mean over each method's runs:", "", header.replace("| run |", "| method | runs |")]
    lines[-1] = "| method | runs | overall | " + " | ".join(groups) + " |"
    lines.append("|---|---:|---:|" + "---:|" * len(groups))
    for method, runs in methods.items():
        row = [cell(mean([r["by_demonstrated_cells"][g]["pc_success"] for r in runs])) for g in groups]
        lines.append(
            f"| {method} | {len(runs)} | {cell(mean([r['overall']['pc_success'] for r in runs]))} | "
            + " | ".join(row)
            + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "eval_info", type=Path, nargs="+", help="eval_info.json of Maze evaluations, or a sweep folder"
    )
    ap.add_argument("--coverage", type=float, default=0.5, help="the demonstrations' coverage")
    ap.add_argument("--out", type=Path, default=None, help="write <out>.md and <out>.json")
    args = ap.parse_args()
    paths: list[Path] = []
    for path in args.eval_info:
        if path.is_dir():
            found = sweep_evaluations(path)
            if not found:
                print(
                    f"error: {path}: no finished Maze run (<run>/checkpoints/*/eval_info.json)",
                    file=sys.stderr,
                )
                sys.exit(2)
            paths += found
        else:
            paths.append(path)
    results = []
    for path in paths:
        try:
            results.append(
                (run_label(path), breakdown(episode_cells(json.loads(path.read_text())), args.coverage))
            )
        except (OSError, ValueError, KeyError) as e:
            print(f"error: {path}: {e}", file=sys.stderr)
            sys.exit(2)
    if len(results) > 1 or args.eval_info[0].is_dir():
        source = " ".join(str(p) for p in args.eval_info)
        text = table_markdown(results, source)
        payload = {"source": source, "runs": [{"run": label, **result} for label, result in results]}
        print(text, end="")
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.with_suffix(".json").write_text(json.dumps(payload, indent=2))
            args.out.with_suffix(".md").write_text(text)
        return
    result = results[0][1]
    args.eval_info = paths[0]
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
