"""Reward map of the Sine toy: the learned D(s, a) of DRAIL and GAIL next to the expert data.

Records the Sine expert dataset (2000 pairs on the ten intervals) if it is missing, trains DRAIL
and GAIL from `configs/sine/{drail,gail}.yaml` with `lerobot-drail-train` (a CPU-sized budget;
an existing finished run folder is reused, an unfinished one resumed), then evaluates each
discriminator on an (s, a) grid through the reward models' public API (`predict_reward`, raw
states) and plots D = sigmoid(reward - offset). DRAIL's D is stochastic (one diffusion timestep
and noise draw per evaluation), so its map is the mean over `--draws` evaluations.

    python scripts/bench/sine_reward_map.py                      # train both (1M env steps each), plot
    python scripts/bench/sine_reward_map.py --steps 300000 --out_dir outputs/sine_map_short
    python scripts/bench/sine_reward_map.py --drail_run <run> --gail_run <run>   # plot existing runs

Writes `results/sine_reward_map/report.png` and `results/sine_reward_map/report.json` (grid summary numbers).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from bench_report import cpu_model

REPO = Path(__file__).resolve().parents[2]
METHODS = ("drail", "gail")


def _sh(cmd: list[str], log: Path) -> None:
    print("$", " ".join(cmd), f"> {log}", flush=True)
    with open(log, "a") as f:
        rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=REPO)
    if rc != 0:
        sys.exit(f"command failed with exit code {rc}; see {log}")


def _bin(name: str) -> str:
    candidate = Path(sys.executable).parent / name
    return str(candidate) if candidate.exists() else name


def ensure_dataset(root: Path) -> list[str]:
    cmd = [_bin("lerobot-drail-convert"), "--task=sine", f"--root={root}"]
    if not (root / "meta" / "info.json").is_file():
        root.parent.mkdir(parents=True, exist_ok=True)
        _sh(cmd, root.parent / "convert.log")
    return cmd


def finished_steps(run: Path) -> int | None:
    summary = run / "checkpoints" / "last" / "pretrained_model" / "training_summary.json"
    if not summary.is_file():
        return None
    return int(json.loads(summary.read_text()).get("env_steps", 0))


def ensure_run(method: str, run: Path, dataset: Path, steps: int, seed: int) -> list[str]:
    cmd = [
        _bin("lerobot-drail-train"),
        f"--config_path=configs/sine/{method}.yaml",
        f"--dataset.root={dataset}",
        f"--total_env_steps={steps}",
        f"--seed={seed}",
        f"--output_dir={run}",
        "--progress=false",
        "--eval.every_env_steps=0",
    ]
    done = finished_steps(run)
    if done is not None and done >= steps - steps % 4096:
        print(f"{method}: reusing {run} ({done} env steps)")
        return cmd
    run.parent.mkdir(parents=True, exist_ok=True)
    _sh(cmd + (["--resume=true"] if done is not None else []), run.parent / f"train_{method}.log")
    return cmd


def load_reward_model(run: Path):
    from lerobot.configs import RewardModelConfig
    from lerobot.rewards.factory import get_reward_model_class

    folder = run / "checkpoints" / "last" / "reward_model"
    if not (folder / "config.json").is_file():
        sys.exit(f"{run} has no checkpoints/last/reward_model")
    rtype = RewardModelConfig.from_pretrained(folder).type
    model = get_reward_model_class(rtype).from_pretrained(folder)
    return model.eval()


@torch.no_grad()
def discriminator_map(model, s: np.ndarray, a: np.ndarray, draws: int) -> np.ndarray:
    """Mean over `draws` evaluations of D(s, a) = sigmoid(reward - offset), same shape as s."""
    batch = {
        "observation.state": torch.as_tensor(s.reshape(-1, 1), dtype=torch.float32),
        "action": torch.as_tensor(a.reshape(-1, 1), dtype=torch.float32),
    }
    total = np.zeros(s.size)
    for _ in range(draws):
        logits = model.predict_reward(batch) - model.config.reward_offset
        total += torch.sigmoid(logits).numpy()
    return (total / draws).reshape(s.shape)


def summarise(model, draws: int, rng: np.random.Generator, expert_s, expert_a) -> dict[str, float]:
    """Mean D on the expert pairs, on the sine curve inside the gaps (unseen states, the
    expert's function), and at actions 0.5 and 1.0 away from the curve (all s)."""
    from lerobot_drail.tasks.sine import in_expert_intervals, target_action

    s = rng.uniform(0, 10, 20000)
    gap = s[~in_expert_intervals(s)]
    inside = s[in_expert_intervals(s)]
    curve = target_action
    out = {
        "expert_pairs": discriminator_map(model, expert_s, expert_a, draws).mean(),
        "curve_in_intervals": discriminator_map(model, inside, curve(inside), draws).mean(),
        "curve_in_gaps": discriminator_map(model, gap, curve(gap), draws).mean(),
    }
    for offset in (0.5, 1.0):
        sign = rng.choice([-1.0, 1.0], size=s.size)
        out[f"off_curve_{offset}"] = discriminator_map(model, s, curve(s) + sign * offset, draws).mean()
    return {k: round(float(v), 4) for k, v in out.items()}


def _machine() -> str:
    return (
        f"{platform.machine()} {cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__} CPU, 1 thread"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out_dir", type=Path, default=REPO / "outputs" / "sine_reward_map")
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps per training run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--drail_run", type=Path, help="existing DRAIL run folder (skips training)")
    parser.add_argument("--gail_run", type=Path, help="existing GAIL run folder (skips training)")
    parser.add_argument("--draws", type=int, default=64, help="evaluations averaged for DRAIL's stochastic D")
    parser.add_argument("--grid", type=int, nargs=2, default=(401, 241), metavar=("NS", "NA"))
    parser.add_argument("--a_range", type=float, nargs=2, default=(-1.5, 1.5))
    parser.add_argument("--output", type=Path, default=REPO / "results" / "sine_reward_map" / "report.png")
    args = parser.parse_args()
    torch.set_num_threads(1)

    dataset = args.out_dir / "sine_expert"
    commands = {"dataset": " ".join(ensure_dataset(dataset))}
    runs = {"drail": args.drail_run, "gail": args.gail_run}
    for method in METHODS:
        if runs[method] is None:
            runs[method] = args.out_dir / method
            commands[method] = " ".join(ensure_run(method, runs[method], dataset, args.steps, args.seed))
        else:
            commands[method] = f"(existing run {runs[method]})"

    from lerobot_drail.data.load import load_expert_transitions

    expert = load_expert_transitions(dataset, trim_at_success=False)
    expert_s, expert_a = expert.obs[:, 0].numpy(), expert.actions[:, 0].numpy()
    ns, na = args.grid
    s_axis = np.linspace(0.0, 10.0, ns)
    a_axis = np.linspace(*args.a_range, na)
    grid_s, grid_a = np.meshgrid(s_axis, a_axis)

    maps, stats, runs_info = {}, {}, {}
    torch.manual_seed(0)  # DRAIL's timestep and noise draws: the same map on every run
    t0 = time.perf_counter()
    for method in METHODS:
        model = load_reward_model(runs[method])
        draws = args.draws if method == "drail" else 1  # GAIL's D is deterministic
        maps[method] = discriminator_map(model, grid_s, grid_a, draws)
        stats[method] = summarise(model, draws, np.random.default_rng(0), expert_s, expert_a)
        summary = json.loads(
            (runs[method] / "checkpoints" / "last" / "pretrained_model" / "training_summary.json").read_text()
        )
        lines = (runs[method] / "metrics.jsonl").read_text().strip().splitlines()
        last = next(row for row in map(json.loads, reversed(lines)) if "disc_loss" in row)
        final_eval = next((row for row in map(json.loads, reversed(lines)) if row.get("final")), {})
        runs_info[method] = {
            "run": str(runs[method]),
            "env_steps": summary.get("env_steps"),
            "wall_time_s": summary.get("wall_time_s"),
            "final_d_expert": round(last.get("d_expert", math.nan), 4),
            "final_d_agent": round(last.get("d_agent", math.nan), 4),
            "final_disc_loss": round(last.get("disc_loss", math.nan), 4),
            "final_action_std": round(last.get("action_std", math.nan), 4),
            "final_train_env_return": round(last.get("train_env_return", math.nan), 3),
            # mean diagnostic env return -sum (a - sin(2 pi 0.1 s))^2 over 100-step episodes
            "final_eval_avg_return": final_eval.get("eval_avg_sum_reward"),
        }
        print(method, stats[method], runs_info[method], flush=True)
    eval_s = time.perf_counter() - t0

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(21, 4.6), constrained_layout=True)
    axes[0].scatter(expert_s, expert_a, s=2, c="tab:blue")
    axes[0].set_title(f"(a) expert data ({len(expert_s)} pairs)")
    panels = [
        ("gail", "(b) GAIL: D(s, a)", (0.0, 1.0)),
        ("drail", f"(c) DRAIL: D(s, a), mean of {args.draws} draws", (0.0, 1.0)),
        # The same DRAIL map with the colour range stretched to its own 1st-99th percentiles.
        ("drail", "(d) DRAIL, colour range stretched", tuple(np.percentile(maps["drail"], [1, 99]))),
    ]
    for ax, (method, title, (vmin, vmax)) in zip(axes[1:], panels, strict=True):
        image = ax.pcolormesh(
            s_axis, a_axis, maps[method], vmin=vmin, vmax=vmax, cmap="viridis", shading="auto"
        )
        ax.scatter(expert_s[::4], expert_a[::4], s=0.3, c="white", alpha=0.5)
        ax.set_title(f"{title}\n{runs_info[method]['env_steps']:,} env steps")
        if title.startswith("(c)"):
            fig.colorbar(image, ax=axes[1:3], label="D(s, a)")
        if title.startswith("(d)"):
            fig.colorbar(image, ax=ax, label="D(s, a)")
    for ax in axes:
        ax.set_xlim(0, 10)
        ax.set_ylim(*args.a_range)
        ax.set_xlabel("state s")
        ax.set_ylabel("action a")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")

    report = {
        "commands": commands,
        "plot_command": "python scripts/bench/sine_reward_map.py " + " ".join(sys.argv[1:]),
        "steps": args.steps,
        "seed": args.seed,
        "draws": args.draws,
        "grid": [ns, na],
        "a_range": list(args.a_range),
        "runs": runs_info,
        "mean_D": stats,
        "map_percentiles_1_99": {
            m: [round(float(v), 4) for v in np.percentile(maps[m], [1, 99])] for m in METHODS
        },
        "map_eval_s": round(eval_s, 1),
        "machine": _machine(),
    }
    # Paths relative to the repository, so the commands run from any clone.
    report = json.loads(json.dumps(report).replace(str(REPO) + "/", ""))
    args.output.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.output.with_suffix('.json')}")


if __name__ == "__main__":
    main()
