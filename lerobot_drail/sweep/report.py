"""The report of a sweep: per task, setting and method the final evaluations over seeds (mean and
sample std, IQM with a 95 % bootstrap CI, or the range below 5 seeds; see `lerobot_drail.sweep.stats`),
aggregates across tasks (stratified bootstrap), learning curves, one plot per study axis, the
paper's numbers beside ours, the provenance of each cell's runs (commits, machines, datasets:
`lerobot_drail.runs.provenance`), marking cells whose runs mix commits or datasets, and the
training signals of each online run (the discriminator on expert against agent samples, the
reward scale, the training episodes' success, the expert data as the run loaded it) over
training and at its last iteration; md + png + json.

With `untrained=True`, an `untrained` column: each seed's randomly initialised PPO policy,
evaluated with the protocol of that seed's online runs. Also reads the JSON that the former
comparison script (`0812e49:scripts/bench/comparison.py`, since removed) wrote, untrained
column included."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from lerobot_drail.runs import provenance
from lerobot_drail.sweep.grid import final_eval_info, format_value, run_progress, task_metric
from lerobot_drail.sweep.stats import BOOTSTRAP, MIN_BOOTSTRAP_RUNS, iqm_interval, mean_std
from lerobot_drail.tasks.paper import paper_result
from lerobot_drail.training.config import task_slug

UNTRAINED = "untrained"
LABELS = {
    UNTRAINED: "untrained",
    "bc": "BC",
    "diffusion_mlp": "Diffusion Policy",
    "gail": "GAIL",
    "gail_gp": "GAIL-GP",
    "wail": "WAIL",
    "diffail": "DiffAIL",
    "drail": "DRAIL",
    "ppo": "PPO",
}
METHOD_ORDER = list(LABELS)
OFFLINE = ("bc", "diffusion_mlp")
_AXIS_PART = re.compile(r"^(?P<axis>[^=]+)=(?P<value>.+)$")
_SEED_PART = re.compile(r"^seed(?P<seed>-?\d+)$")
MIXED = "†"  # marks a table cell whose runs mix commits or datasets
MIXING = ("commits", "datasets")  # the provenance labels whose mixing a cell's mark shows
# The per-iteration fields of an online run's metrics.jsonl that the training signals show:
# d_expert / d_agent are the discriminator's mean output (probability; WAIL: the critic's value)
# on the update's expert and agent samples, reward_mean the relabelled rollout reward PPO saw.
TRAINING_SIGNALS = (
    "d_expert",
    "d_agent",
    "reward_mean",
    "train_success_rate",
    "train_env_return",
    "action_std",
)


@dataclass
class RunResult:
    """One run: its grid point, final score (None while unfinished) and evaluation curve."""

    task: str
    method: str
    seed: int
    axis: str | None
    value: float | None
    metric: str  # "success" (%) or "return"
    final: float | None
    curve: list[tuple[int, float]] = field(default_factory=list)
    run_dir: str | None = None  # the run folder, for runs read from a sweep
    # `provenance.labels` of the run's last checkpoint (None: not a run folder, e.g. untrained)
    provenance: dict[str, list[str]] | None = None
    progress: str | None = None  # an unfinished run's `grid.run_progress`
    # an online run's `TRAINING_SIGNALS` at its last iteration, with that iteration's env_steps
    training: dict[str, float] | None = None
    # the expert data as the run loaded it (after trimming and the fraction): n_episodes, n_transitions
    expert: dict[str, int] | None = None


def _curve(metrics_path: Path, metric: str) -> list[tuple[int, float]]:
    key = "eval_pc_success" if metric == "success" else "eval_avg_sum_reward"
    points = []
    if metrics_path.is_file():
        for line in metrics_path.read_text().splitlines():
            record = json.loads(line)
            if key in record and "env_steps" in record:
                points.append((int(record["env_steps"]), float(record[key])))
    return points


def training_series(metrics_path: Path) -> dict[str, list[tuple[int, float]]]:
    """Each of `TRAINING_SIGNALS` over a run's iterations (env_steps, value); {} without any."""
    series: dict[str, list[tuple[int, float]]] = defaultdict(list)
    if metrics_path.is_file():
        for line in metrics_path.read_text().splitlines():
            record = json.loads(line) if line.strip() else {}
            if "env_steps" not in record:
                continue
            for key in TRAINING_SIGNALS:
                if isinstance(record.get(key), int | float):
                    series[key].append((int(record["env_steps"]), float(record[key])))
    return dict(series)


def _last_training(series: dict[str, list[tuple[int, float]]]) -> dict[str, float] | None:
    if not series:
        return None
    last = max(s for points in series.values() for s, _ in points)
    return {"env_steps": last} | {k: v for k, points in series.items() for s, v in points if s == last}


def _loaded_expert(run_dir: Path) -> dict[str, int] | None:
    """The dataset size the run's last checkpoint records (None without demonstrations)."""
    from lerobot_drail.runs import checkpoint as ckpt

    last = ckpt.last_checkpoint(run_dir)
    dataset = (
        None if last is None else ckpt.read_training_summary(last / ckpt.PRETRAINED_MODEL_DIR).get("dataset")
    )
    if not isinstance(dataset, dict) or "n_transitions" not in dataset:
        return None
    return {"n_episodes": int(dataset["n_episodes"]), "n_transitions": int(dataset["n_transitions"])}


def collect_sweep(sweep_dir: Path) -> list[RunResult]:
    """Every run folder `<task>/<method>[/<axis>=<value>]/seed<k>` under `sweep_dir`. The task is
    the one the run's last checkpoint records, else the folder's name (a `gym:<env id>` task's
    runs may sit in a folder named without the `:`, e.g. `hopper/`)."""
    results = []
    metrics: dict[str, str] = {}
    for seed_dir in sorted(p for p in sweep_dir.glob("**/seed*") if p.is_dir()):
        parts = seed_dir.relative_to(sweep_dir).parts
        match = _SEED_PART.match(parts[-1])
        if match is None or len(parts) not in (3, 4):
            continue
        axis = value = None
        if len(parts) == 4:
            axis_match = _AXIS_PART.match(parts[2])
            if axis_match is None:
                continue
            axis, value = axis_match["axis"], float(axis_match["value"])
        task, method = _recorded_task(seed_dir) or parts[0], parts[1]
        metric = metrics.setdefault(task, task_metric(task))
        info = final_eval_info(seed_dir)
        final = None
        if info is not None:
            overall = info["overall"]
            final = overall["pc_success"] if metric == "success" else overall["avg_sum_reward"]
        curve = _curve(seed_dir / "metrics.jsonl", metric)
        origin = provenance.labels(_run_provenance(seed_dir))
        progress = run_progress(seed_dir) if final is None else None
        training = _last_training(training_series(seed_dir / "metrics.jsonl"))
        results.append(
            RunResult(
                task,
                method,
                int(match["seed"]),
                axis,
                value,
                metric,
                final,
                curve,
                str(seed_dir),
                origin,
                progress,
                training,
                _loaded_expert(seed_dir),
            )
        )
    return results


def _recorded_task(run_dir: Path) -> str | None:
    """The task of a run's last checkpoint (None without one)."""
    from lerobot_drail.runs import checkpoint as ckpt

    last = ckpt.last_checkpoint(run_dir)
    return None if last is None else ckpt.recorded_task(last / ckpt.PRETRAINED_MODEL_DIR)


def _run_provenance(run_dir: Path) -> dict[str, Any] | None:
    """The provenance saved with a run's last checkpoint (None without one)."""
    from lerobot_drail.runs import checkpoint as ckpt

    last = ckpt.last_checkpoint(run_dir)
    return None if last is None else ckpt.read_provenance(last / ckpt.PRETRAINED_MODEL_DIR)


def collect_comparison(path: Path) -> list[RunResult]:
    """The runs recorded in a comparison JSON of the former comparison script (finished runs only)."""
    data = json.loads(path.read_text())
    task = data["task"]
    results = []
    for method, entry in data["methods"].items():
        curves = entry.get("curves", {})
        for seed, final in entry.get("final_per_seed", {}).items():
            curve = [(int(s), float(v)) for s, v in curves.get(seed, [])]
            results.append(RunResult(task, method, int(seed), None, None, "success", float(final), curve))
    seeds = data.get("seeds") or sorted({r.seed for r in results})
    for seed, value in zip(seeds, data.get("untrained_per_seed", []), strict=False):
        results.append(RunResult(task, UNTRAINED, seed, None, None, "success", float(value)))
    return results


def untrained_results(results: list[RunResult]) -> list[RunResult]:
    """For every task, setting and seed with an online run that has a checkpoint: the freshly
    initialised PPO policy of that run's config and seed (the policy its training started
    from, up to the draws made before it), evaluated with the run's evaluation settings and
    env options. Runs whose evaluation-relevant config is the same share one evaluation."""
    import draccus

    from lerobot_drail.runs import checkpoint as ckpt
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.config import TrainConfig

    baselines, done = [], {}
    online = sorted(
        (r for r in results if r.method not in (*OFFLINE, UNTRAINED) and r.run_dir is not None),
        key=lambda r: (r.task, r.axis or "", r.value or 0.0, r.seed, _method_key(r.method)),
    )
    seen: set[tuple] = set()
    for r in online:
        task, axis, value, seed = r.task, r.axis, r.value, r.seed
        if (task, axis, value, seed) in seen:
            continue
        last = ckpt.last_checkpoint(Path(r.run_dir))
        if last is None:
            continue
        seen.add((task, axis, value, seed))
        cfg = draccus.parse(
            TrainConfig, config_path=str(last / ckpt.PRETRAINED_MODEL_DIR / ckpt.TRAIN_CONFIG_NAME), args=[]
        )
        key = json.dumps(
            [cfg.task, cfg.seed, cfg.env_options, draccus.encode(cfg.eval), draccus.encode(cfg.policy)],
            sort_keys=True,
            default=str,
        )
        if key not in done:
            done[key] = _evaluate_untrained(cfg, get_task(cfg.task, cfg.env_options))
        baselines.append(RunResult(task, UNTRAINED, seed, axis, value, task_metric(task), done[key]))
    return baselines


def _evaluate_untrained(cfg: Any, task: Any) -> float:
    import torch
    from lerobot.utils.random_utils import set_seed

    from lerobot_drail.training.online import configure_models
    from lerobot_drail.training.run import run_evaluation

    torch.set_num_threads(cfg.torch_threads)
    set_seed(cfg.seed)
    policy, _ = configure_models(cfg, task)
    overall = run_evaluation(policy, task, cfg)["overall"]
    return float(overall["pc_success"] if task.success_metric else overall["avg_sum_reward"])


def collect(source: Path) -> list[RunResult]:
    if source.is_file():
        return collect_comparison(source)
    if not source.is_dir():
        raise FileNotFoundError(f"{source} is neither a sweep folder nor a comparison JSON")
    results = collect_sweep(source)
    if not results:
        raise FileNotFoundError(f"{source} holds no run folders (<task>/<method>[/<axis>=<value>]/seed<k>)")
    return results


def _method_key(method: str) -> tuple[int, str]:
    return (METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER), method)


def summarise(results: list[RunResult], reps: int = 2000, seed: int = 0) -> dict[str, Any]:
    """The statistics behind the report (its JSON)."""
    groups: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        groups[(r.task, r.axis, r.value, r.method)].append(r)
    cells = []
    for (task, axis, value, method), runs in sorted(
        groups.items(), key=lambda kv: (kv[0][0], kv[0][1] or "", kv[0][2] or 0.0, _method_key(kv[0][3]))
    ):
        finals = [r.final for r in sorted(runs, key=lambda r: r.seed) if r.final is not None]
        cell: dict[str, Any] = {
            "task": task,
            "axis": axis,
            "value": value,
            "method": method,
            "metric": runs[0].metric,
            "n_runs": len(runs),
            "n_finished": len(finals),
            "final_per_seed": {r.seed: r.final for r in sorted(runs, key=lambda r: r.seed)},
            "progress_per_seed": {
                r.seed: r.progress for r in sorted(runs, key=lambda r: r.seed) if r.progress
            },
        }
        if finals:
            mean, std = mean_std(finals)
            interval = iqm_interval([finals], reps, seed=seed)
            cell.update(
                mean=mean,
                std=std,
                iqm=interval.point,
                iqm_interval=[interval.low, interval.high],
                interval_method=interval.method,
            )
        paper = paper_result(task, method, axis, value)
        cell["paper"] = list(paper) if paper is not None else None
        cell.update(cell_provenance(runs))
        cells.append(cell)
    # Across tasks (success tasks only, one stratum per task): IQM with a stratified bootstrap.
    aggregate = []
    by_setting: dict[tuple, dict[str, list[float]]] = defaultdict(dict)
    for c in cells:
        if c["metric"] == "success" and c["n_finished"]:
            finals = [v for v in c["final_per_seed"].values() if v is not None]
            by_setting[(c["axis"], c["value"], c["method"])][c["task"]] = finals
    for (axis, value, method), strata in sorted(
        by_setting.items(), key=lambda kv: (kv[0][0] or "", kv[0][1] or 0.0, _method_key(kv[0][2]))
    ):
        if len(strata) < 2:
            continue
        interval = iqm_interval(list(strata.values()), reps, seed=seed)
        aggregate.append(
            {
                "axis": axis,
                "value": value,
                "method": method,
                "tasks": sorted(strata),
                "n": sum(len(v) for v in strata.values()),
                "iqm": interval.point,
                "iqm_interval": [interval.low, interval.high],
                "interval_method": interval.method,
            }
        )
    return {
        "cells": cells,
        "aggregate": aggregate,
        "bootstrap": {"reps": reps, "seed": seed, "confidence": 0.95, "min_runs": MIN_BOOTSTRAP_RUNS},
    }


def cell_provenance(runs: list[RunResult]) -> dict[str, Any]:
    """The `provenance` of a cell, per label kind the number of its runs with each commit,
    machine and dataset (a resumed run may count under several), and `mixed`: the kinds of
    `MIXING` with more than one known value. Cells of runs without run folders have none."""
    origins = [r.provenance for r in runs if r.provenance is not None]
    if not origins:
        return {"provenance": None, "mixed": []}
    counts: dict[str, dict[str, int]] = {}
    for kind in ("commits", "machines", "datasets"):
        counts[kind] = defaultdict(int)
        for origin in origins:
            for label in origin.get(kind) or [provenance.UNKNOWN]:
                counts[kind][label] += 1
        counts[kind] = dict(counts[kind])
    mixed = [k for k in MIXING if len([v for v in counts[k] if v != provenance.UNKNOWN]) > 1]
    return {"provenance": counts, "mixed": mixed}


def _fmt(x: float, metric: str) -> str:
    return f"{x:.1f}" if metric == "success" else f"{x:.0f}"


def _mean_std_text(mean: float, std: float | None, metric: str) -> str:
    """`mean ± std`, or the mean alone with `no std` for a single seed."""
    return _fmt(mean, metric) + (" (no std)" if std is None else f" ± {_fmt(std, metric)}")


def _interval_text(point: float, low: float, high: float, method: str, n: int, metric: str) -> str:
    """An IQM with its interval: `[low, high]` for a bootstrap CI, `(range low to high)` for the
    range, the IQM alone for a single run."""
    if n == 1:
        return _fmt(point, metric)
    if method == BOOTSTRAP:
        return f"{_fmt(point, metric)} [{_fmt(low, metric)}, {_fmt(high, metric)}]"
    return f"{_fmt(point, metric)} (range {_fmt(low, metric)} to {_fmt(high, metric)})"


def _setting(axis: str | None, value: float | None) -> str:
    return "-" if axis is None or value is None else f"{axis}={format_value(value)}"


def _judged_by(cells: list[dict[str, Any]]) -> str:
    """What the cells' numbers are: success rates, returns for the tasks judged by return."""
    tasks = sorted({c["task"] for c in cells})
    by_return = [t for t in tasks if task_metric(t) == "return"]
    if not by_return:
        return "success rate in %"
    if len(by_return) == len(tasks):
        return "the return"
    return f"success rate in %, the return for {', '.join(by_return)}"


def markdown(
    summary: dict[str, Any], source: str, plots: list[str], training: list[str] | None = None
) -> str:
    cells = summary["cells"]
    methods = sorted({c["method"] for c in cells}, key=_method_key)
    min_runs = summary["bootstrap"].get("min_runs", MIN_BOOTSTRAP_RUNS)
    lines = [
        f"# Sweep report: {source}",
        "",
        f"Each cell: the final evaluation of every seed ({_judged_by(cells)}), "
        "mean ± sample standard deviation (ddof=1) over its n seeds (`n=k of m`: k of the "
        "sweep's m seeds finished; one seed has no std); then the interquartile mean (IQM) with "
        f"its 95 % percentile-bootstrap confidence interval ({summary['bootstrap']['reps']} resamples of "
        f"the seeds) where the cell has at least {min_runs} seeds, and with fewer only the range "
        "(lowest to highest) of the seeds' values, since a bootstrap over so few seeds means little; "
        "then the paper's converged mean ± std where the paper reports that setting."
        + (
            " untrained: each seed's randomly initialised PPO policy, evaluated with that seed's runs' "
            "protocol (same env options, episodes and evaluation seeds)."
            if any(c["method"] == UNTRAINED for c in cells)
            else ""
        ),
        "",
        "| task | setting | | " + " | ".join(LABELS.get(m, m) for m in methods) + " |",
        "|---|---|---|" + "---:|" * len(methods),
    ]
    any_mixed = False
    rows: dict[tuple, dict[str, dict]] = defaultdict(dict)
    for c in cells:
        rows[(c["task"], c["axis"], c["value"])][c["method"]] = c
    for (task, axis, value), by_method in rows.items():
        measured, robust, paper = [], [], []
        for m in methods:
            c = by_method.get(m)
            if c is None:
                measured.append("")
                robust.append("")
                paper.append("")
                continue
            metric = c["metric"]
            n, n_runs = c["n_finished"], c["n_runs"]
            mark = f" {MIXED}" if c.get("mixed") else ""
            any_mixed = any_mixed or bool(mark)
            if n:
                count = f"n={n}" if n == n_runs else f"n={n} of {n_runs}"
                measured.append(f"{_mean_std_text(c['mean'], c['std'], metric)} ({count}){mark}")
                low, high = c["iqm_interval"]
                robust.append(_interval_text(c["iqm"], low, high, c["interval_method"], n, metric))
            else:
                measured.append(f"none finished (n=0 of {n_runs}){mark}")
                robust.append("")
            paper.append(
                f"{_fmt(c['paper'][0], metric)} ± {_fmt(c['paper'][1], metric)}" if c["paper"] else "-"
            )
        setting = _setting(axis, value)
        lines.append(f"| {task} | {setting} | mean ± std | " + " | ".join(measured) + " |")
        lines.append(f"| | | IQM [95 % CI] (range if n < {min_runs}) | " + " | ".join(robust) + " |")
        if any(p not in ("", "-") for p in paper):
            lines.append("| | | paper | " + " | ".join(paper) + " |")
    if any_mixed:
        lines += ["", f"{MIXED} The runs of this cell mix source commits or datasets (see Provenance)."]
    if summary["aggregate"]:
        lines += [
            "",
            "Across tasks (success rate, IQM over all n runs of the tasks listed, with its 95 % "
            "stratified bootstrap CI, seeds resampled within each task, where every task has at least "
            f"{min_runs} seeds; with fewer, the range of the runs' values):",
            "",
            f"| setting | method | tasks | n | IQM [95 % CI] (range if a task has < {min_runs}) |",
            "|---|---|---|---:|---:|",
        ]
        for a in summary["aggregate"]:
            low, high = a["iqm_interval"]
            interval = _interval_text(a["iqm"], low, high, a["interval_method"], a["n"], "success")
            lines.append(
                f"| {_setting(a['axis'], a['value'])} | {LABELS.get(a['method'], a['method'])} | "
                f"{', '.join(a['tasks'])} | {a['n']} | {interval} |"
            )
    lines += provenance_lines(cells)
    lines += ["", "Per seed (final evaluation; an unfinished run: where its last checkpoint stands):", ""]
    for c in cells:
        progress = {int(s): p for s, p in (c.get("progress_per_seed") or {}).items()}
        per_seed = ", ".join(
            f"seed {s}: {_fmt(v, c['metric']) if v is not None else _unfinished(progress.get(int(s)))}"
            for s, v in c["final_per_seed"].items()
        )
        lines.append(
            f"- {c['task']} {_setting(c['axis'], c['value'])} {LABELS.get(c['method'], c['method'])}: {per_seed}"
        )
    lines += training or []
    if plots:
        lines += ["", "Plots:", ""] + [f"- `{p}`" for p in plots]
    return "\n".join(lines) + "\n"


def _signal(record: dict[str, float], key: str, scale: float = 1.0, digits: int = 2) -> str:
    value = record.get(key)
    return "-" if value is None else f"{scale * value:.{digits}f}"


def training_lines(results: list[RunResult]) -> list[str]:
    """The table of every online run's training signals at its last iteration."""
    runs = sorted(
        (r for r in results if r.training is not None),
        key=lambda r: (r.task, r.axis or "", r.value or 0.0, _method_key(r.method), r.seed),
    )
    if not runs:
        return []
    lines = [
        "",
        "Training signals at each online run's last iteration: the discriminator's mean output on "
        "the update's expert and agent samples (a probability; WAIL: the critic's value), the mean "
        "relabelled reward of the rollout PPO trained on, the last 100 training episodes' success "
        "(or return), the policy's action std, and the expert data as the run loaded it (after "
        "trimming and the trajectory fraction). The plots `*_training_*.png` show them over training.",
        "",
        "| task | setting | method | seed | env steps | D(expert) | D(agent) | reward mean | "
        "training episodes | action std | expert transitions (episodes) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in runs:
        t = r.training or {}
        progress = (
            _signal(t, "train_success_rate", 100, 0) + " %"
            if r.metric == "success" and t.get("train_success_rate") is not None
            else _signal(t, "train_env_return", digits=0)
        )
        expert = "-" if r.expert is None else f"{r.expert['n_transitions']} ({r.expert['n_episodes']})"
        lines.append(
            f"| {r.task} | {_setting(r.axis, r.value)} | {LABELS.get(r.method, r.method)} | {r.seed} | "
            f"{int(t['env_steps'])} | {_signal(t, 'd_expert')} | {_signal(t, 'd_agent')} | "
            f"{_signal(t, 'reward_mean', digits=3)} | {progress} | {_signal(t, 'action_std')} | {expert} |"
        )
    return lines


def _unfinished(progress: str | None) -> str:
    return f"unfinished ({progress})" if progress else "unfinished"


def provenance_lines(cells: list[dict[str, Any]]) -> list[str]:
    """The Provenance table of the report: per cell with run folders, its runs' commits,
    machines and dataset hashes (`provenance.labels`, each with its number of runs)."""
    rows = [c for c in cells if c.get("provenance") is not None]
    if not rows:
        return []
    lines = [
        "",
        "Provenance: the source commits (`-dirty`: the checkout had uncommitted changes), machines "
        "(GPU, else CPU model) and expert datasets (content hash; `none`: no demonstrations) of each "
        "cell's runs, with their number of runs (a resumed run counts once per value it used); "
        "`unknown`: runs trained before provenance was recorded.",
        "",
        "| task | setting | method | commits | machines | datasets |",
        "|---|---|---|---|---|---|",
    ]
    for c in rows:
        shown = []
        for kind in ("commits", "machines", "datasets"):
            text = ", ".join(f"{label} ({n})" for label, n in c["provenance"][kind].items())
            shown.append(text + (f" {MIXED}" if kind in c["mixed"] else ""))
        lines.append(
            f"| {c['task']} | {_setting(c['axis'], c['value'])} | {LABELS.get(c['method'], c['method'])} | "
            + " | ".join(shown)
            + " |"
        )
    return lines


def plot_curves(results: list[RunResult], path: Path, task: str) -> None:
    """Learning curves of one task: one panel per setting, one line per method (mean and sample
    std over seeds at each evaluation); offline methods as a dashed line at their final mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in results if r.task == task]
    settings = sorted({(r.axis, r.value) for r in runs}, key=lambda s: (s[0] or "", s[1] or 0.0))
    methods = sorted({r.method for r in runs}, key=_method_key)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, len(settings), figsize=(5 * len(settings), 3.8), squeeze=False)
    metric = runs[0].metric
    for ax, (axis, value) in zip(axes[0], settings, strict=True):
        for i, method in enumerate(methods):
            color = colors[i % len(colors)]
            these = [r for r in runs if (r.axis, r.value, r.method) == (axis, value, method)]
            if method in (*OFFLINE, UNTRAINED):
                finals = [r.final for r in these if r.final is not None]
                if finals:
                    ax.axhline(
                        mean_std(finals)[0],
                        color=color,
                        ls="--",
                        label=f"{LABELS.get(method, method)} (final)",
                    )
                continue
            steps = sorted({s for r in these for s, _ in r.curve})
            if not steps:
                continue
            stats = [mean_std([v for r in these for s, v in r.curve if s == step]) for step in steps]
            means = [m for m, _ in stats]
            spreads = [s or 0.0 for _, s in stats]  # one seed: no band
            ax.plot(
                steps,
                means,
                color=color,
                lw=2,
                label=f"{LABELS.get(method, method)} ({len(these)} seed{'s' if len(these) != 1 else ''})",
            )
            ax.fill_between(
                steps,
                [m - s for m, s in zip(means, spreads, strict=True)],
                [m + s for m, s in zip(means, spreads, strict=True)],
                color=color,
                alpha=0.12,
            )
        ax.set_title(task if axis is None else f"{task} {_setting(axis, value)}")
        ax.set_xlabel("env steps")
        ax.set_ylabel("success rate (%)" if metric == "success" else "return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mean_over_seeds(series: list[list[tuple[int, float]]]) -> tuple[list[int], list[float]]:
    steps = sorted({s for points in series for s, _ in points})
    by_step: dict[int, list[float]] = defaultdict(list)
    for points in series:
        for s, v in points:
            by_step[s].append(v)
    return steps, [mean_std(by_step[s])[0] for s in steps]


def plot_training(
    results: list[RunResult], path: Path, task: str, axis: str | None, value: float | None
) -> bool:
    """The training signals of one task and setting, mean over seeds at each iteration: per
    online method the discriminator's mean output on expert (solid) and agent (dashed) samples,
    then every method's rollout reward and training-episode success (or return). False (nothing
    written) when no run of that setting recorded them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in results if (r.task, r.axis, r.value) == (task, axis, value) and r.run_dir]
    series = {id(r): training_series(Path(r.run_dir) / "metrics.jsonl") for r in runs}
    methods = sorted({r.method for r in runs if series[id(r)]}, key=_method_key)
    if not methods:
        return False
    metric = runs[0].metric
    progress_key = "train_success_rate" if metric == "success" else "train_env_return"
    scorers = [m for m in methods if any("d_expert" in series[id(r)] for r in runs if r.method == m)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    color = {m: colors[i % len(colors)] for i, m in enumerate(methods)}
    n_panels = len(scorers) + 2
    fig, axes = plt.subplots(1, n_panels, figsize=(4.2 * n_panels, 3.6), squeeze=False)
    panels = list(axes[0])
    for ax, method in zip(panels, scorers, strict=False):
        these = [series[id(r)] for r in runs if r.method == method]
        for key, style, label in (("d_expert", "-", "expert"), ("d_agent", "--", "agent")):
            steps, means = _mean_over_seeds([s.get(key, []) for s in these])
            ax.plot(steps, means, color=color[method], ls=style, label=f"on {label} samples")
        name = LABELS.get(method, method)
        ax.set_title(f"{name}: {'critic value' if method == 'wail' else 'D (probability)'}")
    for ax, key, title in (
        (panels[-2], "reward_mean", "rollout reward PPO sees (mean)"),
        (panels[-1], progress_key, "training episodes: " + ("success" if metric == "success" else "return")),
    ):
        for method in methods:
            these = [series[id(r)].get(key, []) for r in runs if r.method == method]
            steps, means = _mean_over_seeds(these)
            if key == "train_success_rate":
                means = [100 * m for m in means]
            n = len(these)
            ax.plot(
                steps,
                means,
                color=color[method],
                label=f"{LABELS.get(method, method)} ({n} seed{'s' if n != 1 else ''})",
            )
        ax.set_title(title)
    for ax in panels:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        f"{task}{'' if axis is None else ' ' + _setting(axis, value)}: training signals (mean over seeds)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def plot_axis(summary: dict[str, Any], path: Path, task: str, axis: str) -> None:
    """The final score against the axis value, one line per method (error bars: sample std over
    seeds, none for one seed); the paper's values dashed in the same colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [c for c in summary["cells"] if c["task"] == task and c["axis"] == axis and c["n_finished"]]
    methods = sorted({c["method"] for c in cells}, key=_method_key)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, method in enumerate(methods):
        these = sorted((c for c in cells if c["method"] == method), key=lambda c: c["value"])
        xs = [c["value"] for c in these]
        color = colors[i % len(colors)]
        ax.errorbar(
            xs,
            [c["mean"] for c in these],
            yerr=[c["std"] or 0.0 for c in these],
            color=color,
            marker="o",
            capsize=3,
            label=LABELS.get(method, method),
        )
        paper = [(c["value"], c["paper"][0]) for c in these if c["paper"]]
        if paper:
            ax.plot(
                *zip(*paper, strict=True),
                color=color,
                ls="--",
                alpha=0.6,
                label=f"{LABELS.get(method, method)} (paper)",
            )
    ax.set_xlabel(axis)
    ax.set_ylabel("success rate (%)" if cells and cells[0]["metric"] == "success" else "return")
    ax.set_title(f"{task}: final evaluation against {axis} (mean ± sample std over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(
    source: Path, out: Path, reps: int = 2000, seed: int = 0, untrained: bool = False
) -> list[Path]:
    """Write `<out>.md`, `<out>.json` and the plots `<out>_curves_<task>.png`,
    `<out>_<axis>_<task>.png`, `<out>_training_<task>[_<axis>=<value>].png`; returns the files
    written. `untrained`: add the untrained
    column (evaluates policies: minutes)."""
    results = collect(source)
    if untrained and source.is_dir():
        results += untrained_results(results)
    summary = summarise(results, reps, seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for task in sorted({r.task for r in results}):
        if any(r.curve or r.final is not None for r in results if r.task == task):
            path = out.with_name(f"{out.name}_curves_{task_slug(task)}.png")
            plot_curves(results, path, task)
            written.append(path)
        for axis in sorted({r.axis for r in results if r.task == task and r.axis is not None}):
            if any(c["task"] == task and c["axis"] == axis and c["n_finished"] for c in summary["cells"]):
                path = out.with_name(f"{out.name}_{axis}_{task_slug(task)}.png")
                plot_axis(summary, path, task, axis)
                written.append(path)
        for axis, value in sorted(
            {(r.axis, r.value) for r in results if r.task == task and r.training is not None},
            key=lambda s: (s[0] or "", s[1] or 0.0),
        ):
            setting = "" if axis is None else f"_{_setting(axis, value)}"
            path = out.with_name(f"{out.name}_training_{task_slug(task)}{setting}.png")
            if plot_training(results, path, task, axis, value):
                written.append(path)
    data = {"source": str(source), **summary, "runs": [asdict(r) for r in results]}
    json_path, md_path = out.with_name(out.name + ".json"), out.with_name(out.name + ".md")
    json_path.write_text(json.dumps(data, indent=2))
    md_path.write_text(markdown(summary, str(source), [p.name for p in written], training_lines(results)))
    return [md_path, json_path, *written]
