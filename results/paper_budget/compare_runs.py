"""Runs side by side from their committed `metrics.jsonl`: per 0.5M env steps the mean
training-episode env return and success, then the chosen training metrics, and each run's
evaluations, up to the last env step of the `--until` run.

python results/paper_budget/compare_runs.py --until NAME [--columns=METRIC,...] [--judge=return] NAME=RUN [...]

RUN is a run folder (`<...>/seed<k>`) relative to this folder. METRIC is a key of the runs'
`metrics.jsonl` (those of COLUMNS are labelled), shown where a run logs it. `--judge=return`
(a task judged by return, Walker) leaves out the success rates and gives the evaluations' mean
return. The ablation pages:

    python results/paper_budget/compare_runs.py --until "WAIL, disc lr 1e-4" \
        --columns=wasserstein,transport_reg \
        "WAIL (disc lr 1e-5, the original's)=runs/ant_reach/wail/seed1" \
        "WAIL, disc lr 1e-4=ant_reach_wail_ablations/disc_lr_1e-4/seed1" \
        "WAIL, no transport regulariser (epsilon 0)=ant_reach_wail_ablations/epsilon_0/seed1" \
        "DRAIL=runs/ant_reach/drail/seed1"
    python results/paper_budget/compare_runs.py --until "DRAIL, reward offset -1" \
        --columns=train_episode_length,reward_mean,d_expert,d_agent \
        "DRAIL (the original's reward)=runs/fetch_pick/drail/seed1" \
        "DRAIL, reward offset -1=fetch_pick_drail_ablations/reward_offset_-1/seed1"
    python results/paper_budget/compare_runs.py --until "DRAIL, PPO on the raw sample" --judge=return \
        --columns=clip_frac,approx_kl,action_std,d_expert,d_agent \
        "DRAIL (the original's stored clipped action)=runs/walker/drail/seed1" \
        "DRAIL, PPO on the raw sample=walker_drail_ablations/ppo_on_raw_sample/seed1"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
BIN = 500_000
COLUMNS = {
    "wasserstein": "W {:.2f}",
    "transport_reg": "transport {:.0f}",
    "train_episode_length": "length {:.1f}",
    "reward_mean": "reward {:.2f}",
    "d_expert": "D expert {:.3f}",
    "d_agent": "D agent {:.3f}",
    "clip_frac": "clip fraction {:.2f}",
    "approx_kl": "KL {:.2f}",
    "action_std": "std {:.2f}",
}


def load(path: Path) -> tuple[list[dict], list[dict]]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in rows if "train_env_return" in r], [r for r in rows if "eval_pc_success" in r]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("runs", nargs="+", help="NAME=RUN, RUN relative to this folder")
    parser.add_argument("--until", required=True, help="the NAME whose last env step ends the table")
    parser.add_argument("--columns", default="", help="metrics.jsonl keys to add, comma-separated")
    parser.add_argument("--judge", choices=("success", "return"), default="success")
    args = parser.parse_args()
    runs = dict(run.split("=", 1) for run in args.runs)
    loaded = {name: load(HERE / run / "metrics.jsonl") for name, run in runs.items()}
    top = max(r["env_steps"] for r in loaded[args.until][0])
    print("| env steps | " + " | ".join(loaded) + " |")
    print("|---|" + "---|" * len(loaded))
    for lo in range(0, top, BIN):
        cells = []
        for iterations, _ in loaded.values():
            rows = [r for r in iterations if lo < r["env_steps"] <= lo + BIN]
            if not rows:
                cells.append("")
                continue
            cell = f"return {np.mean([r['train_env_return'] for r in rows]):.1f}"
            if args.judge == "success":
                cell += f", success {np.mean([r['train_success_rate'] for r in rows]):.1%}"
            for key in filter(None, args.columns.split(",")):
                if key in rows[0]:
                    cell += ", " + COLUMNS.get(key, key + " {:.3g}").format(np.mean([r[key] for r in rows]))
            cells.append(cell)
        print(f"| {lo / 1e6:.1f}-{(lo + BIN) / 1e6:.1f}M | " + " | ".join(cells) + " |")
    print()
    key, what = (
        ("eval_pc_success", "success %") if args.judge == "success" else ("eval_avg_sum_reward", "return")
    )
    for name, (_, evals) in loaded.items():
        shown = ", ".join(
            f"{e[key]:.0f} ({e['env_steps'] / 1e6:.2f}M)" for e in evals if e["env_steps"] <= top
        )
        print(f"- {name}: evaluations ({what}, 100 episodes) {shown}")


if __name__ == "__main__":
    main()
