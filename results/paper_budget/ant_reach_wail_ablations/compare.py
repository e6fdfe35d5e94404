"""WAIL's AntReach ablations beside the paper-budget WAIL and DRAIL runs, from their committed
`metrics.jsonl`: per 0.5M env steps the mean training-episode env return and success, the
critic's Wasserstein estimate and transport term (WAIL), and each evaluation.

python results/paper_budget/ant_reach_wail_ablations/compare.py
"""

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
RUNS = {
    "WAIL (disc lr 1e-5, the original's)": HERE.parent / "runs/ant_reach/wail/seed1/metrics.jsonl",
    "WAIL, disc lr 1e-4": HERE / "disc_lr_1e-4/seed1/metrics.jsonl",
    "WAIL, no transport regulariser (epsilon 0)": HERE / "epsilon_0/seed1/metrics.jsonl",
    "DRAIL": HERE.parent / "runs/ant_reach/drail/seed1/metrics.jsonl",
}
BIN = 500_000


def load(path: Path) -> tuple[list[dict], list[dict]]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in rows if "train_env_return" in r], [r for r in rows if "eval_pc_success" in r]


def main() -> None:
    loaded = {name: load(path) for name, path in RUNS.items()}
    top = max(r["env_steps"] for r in loaded["WAIL, disc lr 1e-4"][0])
    print("| env steps | " + " | ".join(loaded) + " |")
    print("|---|" + "---|" * len(loaded))
    for lo in range(0, top, BIN):
        cells = []
        for iterations, _ in loaded.values():
            rows = [r for r in iterations if lo < r["env_steps"] <= lo + BIN]
            if not rows:
                cells.append("")
                continue
            cell = (
                f"return {np.mean([r['train_env_return'] for r in rows]):.1f}, "
                f"success {np.mean([r['train_success_rate'] for r in rows]):.1%}"
            )
            if "wasserstein" in rows[0]:
                cell += f", W {np.mean([r['wasserstein'] for r in rows]):.2f}"
            if "transport_reg" in rows[0]:
                cell += f", transport {np.mean([r['transport_reg'] for r in rows]):.0f}"
            cells.append(cell)
        print(f"| {lo / 1e6:.1f}-{(lo + BIN) / 1e6:.1f}M | " + " | ".join(cells) + " |")
    print()
    for name, (_, evals) in loaded.items():
        shown = ", ".join(
            f"{e['eval_pc_success']:.0f} ({e['env_steps'] / 1e6:.2f}M)"
            for e in evals
            if e["env_steps"] <= top
        )
        print(f"- {name}: evaluations (success %, 100 episodes) {shown}")


if __name__ == "__main__":
    main()
