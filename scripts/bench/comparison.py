"""Comparison benchmark: every method of the paper on one task, several seeds each.

Online methods (PPO + a reward model) all get the same env-step budget; the offline ones
(BC, Diffusion Policy) train for their config's epochs. Each run is a `lerobot-drail-train`
run folder under `<runs>/<task>_<method>/seed<k>` and resumes from its last checkpoint when the
command is repeated, so the benchmark can be continued across sittings. Writes the converged
success rates (final 100-episode evaluation, mean +- std over seeds) in the paper's table
layout, a plot of every method's learning curve, and the JSON behind both.

Run folders are not kept with the project, so the JSON of the previous report (`<out>.json`)
carries the finished runs forward: a seed with a final evaluation there is neither rerun nor
dropped from the table when its folder is gone (a folder's own result takes precedence).
`--fresh` ignores the previous report.

    python scripts/bench/comparison.py --task maze --seeds 1 2 3 --total_env_steps 5000000
    python scripts/bench/comparison.py --task maze --report_only   # table and plot from the runs
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import sys
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from maze_learning import eval_curve, launch, run_dir, run_queue, untrained_baseline  # noqa: E402

OFFLINE = ("bc", "diffusion_mlp")
ONLINE = ("gail", "gail_gp", "wail", "diffail", "drail")
LABELS = {
    "bc": "BC",
    "diffusion_mlp": "Diffusion Policy",
    "gail": "GAIL",
    "gail_gp": "GAIL-GP",
    "wail": "WAIL",
    "diffail": "DiffAIL",
    "drail": "DRAIL",
}
# The paper's converged success rates (%), its Table of main results; GAIL-GP is not in it.
PAPER = {
    "maze": {"bc": 61.6, "diffusion_mlp": 68.8, "gail": 68.6, "wail": 63.9, "diffail": 94.1, "drail": 96.8}
}


def final_eval(metrics_path: Path) -> float | None:
    """The success rate of a finished run's final evaluation (None while it is unfinished)."""
    if not metrics_path.exists():
        return None
    for line in reversed(metrics_path.read_text().splitlines()):
        record = json.loads(line)
        if record.get("final"):
            return record["eval_pc_success"]
    return None


def online_curve(metrics_path: Path) -> list[tuple[int, float]]:
    return (
        [(steps, success) for steps, success, _ in eval_curve(metrics_path)] if metrics_path.exists() else []
    )


def mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), statistics.pstdev(values) if len(values) > 1 else 0.0


def previous_results(args: argparse.Namespace) -> dict[str, dict]:
    """Per method, {"final_per_seed": {seed: value}, "curves": {seed: curve}} of the previous
    report with the same task and budget (empty with --fresh or when there is none)."""
    path = Path(args.out).with_suffix(".json")
    if args.fresh or not path.exists():
        return {}
    earlier = json.loads(path.read_text())
    if earlier.get("task") != args.task or earlier.get("online_env_steps") != args.total_env_steps:
        return {}
    return {
        method: {
            key: {int(seed): value for seed, value in data.get(key, {}).items()}
            for key in ("final_per_seed", "curves")
        }
        for method, data in earlier.get("methods", {}).items()
    }


def collect(args: argparse.Namespace) -> dict[str, dict]:
    """Final evaluations and curves of every method and seed: the run folders, else the previous
    report; `carried` lists the seeds taken from the previous report."""
    earlier = previous_results(args)
    methods = {}
    for method in args.methods:
        folder = Path(args.runs) / f"{args.task}_{method}"
        old = earlier.get(method, {"final_per_seed": {}, "curves": {}})
        done, curves, carried = {}, {}, []
        for seed in args.seeds:
            metrics = run_dir(folder, seed) / "metrics.jsonl"
            final = final_eval(metrics)
            curve = [] if method in OFFLINE else online_curve(metrics)
            if final is None and seed in old["final_per_seed"]:
                final, curve = old["final_per_seed"][seed], old["curves"].get(seed, [])
                carried.append(seed)
            if final is not None:
                done[seed] = final
            if curve:
                curves[seed] = curve
        methods[method] = {"final_per_seed": done, "curves": curves, "carried": carried}
    return methods


def report(args: argparse.Namespace, command: str) -> None:
    out = Path(args.out)
    methods = collect(args)
    baseline = untrained_baseline(f"configs/{args.task}/drail.yaml", args.seeds)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(
        json.dumps(
            {
                "command": command,
                "machine": machine,
                "task": args.task,
                "online_env_steps": args.total_env_steps,
                "seeds": args.seeds,
                "untrained_per_seed": baseline,
                "methods": methods,
                "paper": PAPER.get(args.task, {}),
            },
            indent=2,
        )
    )

    def cell(values: list[float]) -> str:
        if not values:
            return "none finished"
        mean, std = mean_std(values)
        partial_note = "" if len(values) == len(args.seeds) else f" ({len(values)}/{len(args.seeds)} seeds)"
        return f"{mean:.1f} +- {std:.1f}{partial_note}"

    header = "| task | untrained | " + " | ".join(LABELS[m] for m in args.methods) + " |"
    lines = [
        f"# Converged success rate (%) on {args.task}: every method, {len(args.seeds)} seeds",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}, torch 1 thread. Online methods: {args.total_env_steps:,} env steps each "
        "(learning rate decayed to 0 over that budget), PPO learner; offline methods: their config's "
        "epochs. Each value: the final 100-episode evaluation (stochastic policy, frozen statistics, "
        "eval seeds 1000..1099), mean +- std over seeds. Untrained: the randomly initialised PPO "
        "policy of each seed, same protocol, measured in the report run.",
        "",
        header,
        "|---|" + "---:|" * (len(args.methods) + 1),
        f"| {args.task} (measured) | {cell(baseline)} | "
        + " | ".join(cell(list(methods[m]["final_per_seed"].values())) for m in args.methods)
        + " |",
    ]
    if args.task in PAPER:
        paper = PAPER[args.task]
        lines.append(
            f"| {args.task} (paper, converged) | - | "
            + " | ".join(f"{paper[m]:.1f}" if m in paper else "-" for m in args.methods)
            + " |"
        )
    lines += ["", "Per seed (final evaluation):", ""]
    for m in args.methods:
        per_seed = methods[m]["final_per_seed"]
        text = ", ".join(f"seed {s}: {v:.0f}" for s, v in per_seed.items()) or "none finished"
        lines.append(f"- {LABELS[m]}: {text}")
    carried = [f"{LABELS[m]} seed {s}" for m in args.methods for s in methods[m]["carried"]]
    if carried:
        lines += [
            "",
            f"Carried over from the previous report (run folders not present): {', '.join(carried)}.",
        ]
    if args.note:
        lines += ["", args.note]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    plot(methods, args, out.with_suffix(".png"), statistics.fmean(baseline))
    print(f"wrote {out.with_suffix('.md')}, {out.with_suffix('.json')}, {out.with_suffix('.png')}")


def plot(methods: dict, args: argparse.Namespace, path: Path, untrained: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, method in enumerate(args.methods):
        color = colors[i % len(colors)]
        data = methods[method]
        if method in OFFLINE:
            finals = list(data["final_per_seed"].values())
            if finals:
                ax.axhline(
                    statistics.fmean(finals),
                    color=color,
                    ls="--",
                    lw=1.5,
                    label=f"{LABELS[method]} (offline, final)",
                )
            continue
        curves = data["curves"]
        if not curves:
            continue
        steps = sorted({p[0] for c in curves.values() for p in c})
        stats = []
        for step in steps:
            values = [v for c in curves.values() for s, v in c if s == step]
            stats.append((step, *mean_std(values), len(values)))
        xs = [s[0] for s in stats]
        means = [s[1] for s in stats]
        stds = [s[2] for s in stats]
        ax.plot(xs, means, color=color, lw=2, label=f"{LABELS[method]} ({len(curves)} seeds)")
        ax.fill_between(
            xs,
            [m - s for m, s in zip(means, stds, strict=True)],
            [m + s for m, s in zip(means, stds, strict=True)],
            color=color,
            alpha=0.12,
        )
    ax.axhline(untrained, color="grey", ls=":", lw=1, label="untrained policy")
    ax.set_xlabel("env steps (online methods)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"{args.task}: success rate, mean +- std over seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="maze")
    ap.add_argument("--methods", nargs="+", default=[*OFFLINE, *ONLINE], choices=[*OFFLINE, *ONLINE])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--total_env_steps", type=int, default=5_000_000)
    ap.add_argument("--eval_every", type=int, default=500_000)
    ap.add_argument("--jobs", type=int, default=1, help="runs in parallel (1 per core at most)")
    ap.add_argument("--runs", default="outputs/bench")
    ap.add_argument("--out", default=None, help="default: results/<task>_comparison")
    ap.add_argument("--note", default="", help="a sentence added under the table")
    ap.add_argument("--report_only", action="store_true")
    ap.add_argument("--fresh", action="store_true", help="ignore the previous report's finished runs")
    ap.add_argument("extra", nargs="*", help="extra lerobot-drail-train overrides for every run")
    args = ap.parse_args()
    args.out = args.out or f"results/{args.task}_comparison"
    command = "python " + shlex.join(sys.argv)
    if not args.report_only:
        jobs = {}
        finished = collect(args)
        # Seed-major order, so every method gets a first seed before any gets a third; the
        # diffusion policy (hours of denoiser training and a 1000-step sampler) goes last.
        slow = [m for m in args.methods if m == "diffusion_mlp"]
        order = [(s, m) for s in args.seeds for m in args.methods if m not in slow]
        order += [(s, m) for s in args.seeds for m in slow]
        for seed, method in order:
            folder = Path(args.runs) / f"{args.task}_{method}"
            if seed in finished[method]["final_per_seed"]:
                continue
            config = f"configs/{args.task}/{method}.yaml"
            budget = (None, None) if method in OFFLINE else (args.total_env_steps, args.eval_every)
            jobs[f"{method} seed {seed}"] = partial(launch, config, seed, folder, *budget, args.extra)
        failed = run_queue(jobs, args.jobs)
        if failed:
            print(
                f"{', '.join(failed)} failed; see {args.runs}/{args.task}_<method>/seed<k>.log",
                file=sys.stderr,
            )
    report(args, command)


if __name__ == "__main__":
    main()
