"""The CarRacing scripted expert's return over seeded tracks (fast observation path), and a
check on a few tracks that the reference path gives the same returns (the expert steers from
the track geometry and the car's body, so the renderer must not change its episodes).

    python scripts/bench/expert_car_racing.py --seeds 1000-1019 2000-2019 --reference_tracks 3 \
        --out results/expert_car_racing/report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from lerobot_drail.tasks.car_racing import CarRacingEnv, CarRacingExpert


def episode(seed: int, renderer: str) -> dict:
    env = CarRacingEnv(renderer=renderer)
    obs, _ = env.reset(seed=seed)
    expert = CarRacingExpert()
    expert.reset(env, obs)
    ret, steps, info = 0.0, 0, {}
    while True:
        obs, reward, terminated, truncated, info = env.step(expert.act(obs))
        ret += reward
        steps += 1
        if terminated or truncated:
            break
    inner = env.car_env
    result = {
        "seed": seed,
        "return": ret,
        "steps": steps,
        "lap_finished": bool(info.get("is_success", False)),
        "tiles_visited": int(inner.tile_visited_count),
        "tiles": len(inner.track),
    }
    env.close()
    return result


def parse_seeds(specs: list[str]) -> list[list[int]]:
    groups = []
    for spec in specs:
        lo, _, hi = spec.partition("-")
        groups.append(list(range(int(lo), int(hi or lo) + 1)))
    return groups


def summary(rows: list[dict]) -> dict:
    returns = np.array([r["return"] for r in rows])
    return {
        "n": len(rows),
        "mean": float(returns.mean()),
        "std": float(returns.std()),
        "min": float(returns.min()),
        "max": float(returns.max()),
        "laps_finished": int(sum(r["lap_finished"] for r in rows)),
        "mean_steps": float(np.mean([r["steps"] for r in rows])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", default=["1000-1019", "2000-2019"], help="seed ranges lo-hi")
    ap.add_argument(
        "--reference_tracks", type=int, default=3, help="first N seeds also run on the reference path"
    )
    ap.add_argument("--out", default="results/expert_car_racing/report")
    args = ap.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    groups = parse_seeds(args.seeds)
    fast = [[episode(s, "fast") for s in seeds] for seeds in groups]
    checked = [r["seed"] for r in fast[0][: args.reference_tracks]]
    reference = [episode(s, "reference") for s in checked]
    agree = [
        {
            "seed": f["seed"],
            "fast": f["return"],
            "reference": r["return"],
            "steps_equal": f["steps"] == r["steps"],
        }
        for f, r in zip(fast[0], reference, strict=False)
    ]
    elapsed = time.perf_counter() - start

    command = "python scripts/bench/expert_car_racing.py " + " ".join(
        [
            "--seeds " + " ".join(args.seeds),
            f"--reference_tracks {args.reference_tracks}",
            f"--out {args.out}",
        ]
    )
    machine = (
        f"{platform.machine()}, {os.cpu_count()} cores, load average at the end {os.getloadavg()[0]:.2f}"
    )
    result = {
        "command": command,
        "machine": machine,
        "expert": "CarRacingExpert() defaults (pure pursuit + curvature speed profile, no noise)",
        "renderer": "fast",
        "groups": [
            {"seeds": spec, "summary": summary(rows), "episodes": rows}
            for spec, rows in zip(args.seeds, fast, strict=True)
        ],
        "reference_check": agree,
        "seconds": elapsed,
    }
    out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")

    lines = [
        "# CarRacing scripted expert: return over seeded tracks",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}; {elapsed:.0f} s in all.",
        "",
        "Expert: `CarRacingExpert()` (pure pursuit on the track centre line, curvature-based speed",
        "profile, less gas while steering; reads the track and the car's Box2D body, not the pixels),",
        "no action noise. Env: `car_racing` task (CarRacing-v3, horizon 1000), fast observation path.",
        "Paper's expert: 933 +- 0.9.",
        "",
        "| seeds | tracks | return mean +- std | min | max | laps finished | mean steps |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for group in result["groups"]:
        s = group["summary"]
        lines.append(
            f"| {group['seeds']} | {s['n']} | {s['mean']:.1f} +- {s['std']:.1f} | {s['min']:.1f} | {s['max']:.1f} | "
            f"{s['laps_finished']}/{s['n']} | {s['mean_steps']:.0f} |"
        )
    lines += [
        "",
        "Seeds 1000-1019 are the project's evaluation seeds; the expert's parameters were chosen on",
        "seeds 0-4 and 1000-1019, so 2000-2019 are tracks it was not tuned on.",
        "",
        "Reference observation path on the first tracks (same expert, same seeds):",
        "",
        "| seed | return (fast) | return (reference) | same episode length |",
        "|---:|---:|---:|---|",
    ]
    lines += [f"| {a['seed']} | {a['fast']:.3f} | {a['reference']:.3f} | {a['steps_equal']} |" for a in agree]
    lines += ["", "Per-track returns are in the JSON file.", ""]
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
