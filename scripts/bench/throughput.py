"""Training throughput for every task in one run: the bare simulator, the batched env the trainer
steps, and training (an adversarial method + PPO, or PPO on the env reward for a config with
`reward_model: null`), with the per-phase split of an iteration.

For each task, rounds interleave three wall-clock measurements on the same process and thread
settings as `lerobot-drail-train` (`torch_threads` and `env_threads` of the config, or each of
`--threads`, interleaved in the same rounds):
- bare simulator: `mj_step` of the task's substeps (+ `mj_rnePostConstraint` where the
  observation reads contact forces) with the controls set, for the same number of envs, no
  observation and no resets (MuJoCo tasks only; `scripts/bench/batched_env.py` defines them);
- env: the task's batched env (`TaskSpec.make_batched_env`, the trainer's runner) with uniformly
  random actions, resets included;
- training: `OnlineLoop.iteration()` of the task's config (rollout, discriminator, relabel, PPO).
Medians over the rounds. Each task's expert dataset is `<data_dir>/<task>_expert` when
`--data_dir` is given (record it with `lerobot-drail-convert --task=<task> --root=...`), else the
config's default dataset.

    python scripts/bench/throughput.py --task all --data_dir outputs/datasets --out results/throughput/report
    python scripts/bench/throughput.py --task maze --rounds 5 --iterations 8 --out results/throughput/maze
    python scripts/bench/throughput.py --task ant_reach,fetch_push --threads 1,1/2,2 --out results/throughput/threads
    python scripts/bench/throughput.py --task walker --config configs/walker/expert_ppo.yaml \\
        --out results/throughput/walker_expert_ppo -- --compile=true
    python scripts/bench/throughput.py --task maze,car_racing --devices cpu,cuda --out results/throughput/gpu

`--devices` times training with the models on each device in turn (`--policy.device`; the envs
step on the CPU either way), in the same rounds as the thread settings; the phase times of a
CUDA loop are taken after synchronising the device.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import draccus
import mujoco
import numpy as np
import torch
from batched_env import SIMS, bare_us
from bench_report import PHASES, cpu_model, phase_cells

import lerobot_drail  # noqa: F401
from lerobot_drail.tasks import TaskSpec, get_task, task_names
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import OnlineLoop
from lerobot_drail.training.run import available_device, resolve_device

# Iterations per training measurement, and per-task overrides that keep a round short. CarRacing's
# U-Net makes one iteration of its config take minutes on 2 cores: a smaller rollout is timed
# (the rates are per env step; the table says so).
ITERATIONS = {"ant_reach": 1, "car_racing": 1}
TASK_OVERRIDES = {"car_racing": ["--ppo.n_envs=8", "--ppo.n_steps=32", "--ppo.n_minibatches=2"]}


def env_rate(envs: Any, steps: int, rng: np.random.Generator) -> float:
    """Env steps/s of a batched env under uniformly random actions."""
    space = envs.single_action_space
    actions = rng.uniform(space.low, space.high, (steps, envs.num_envs, space.shape[0])).astype(np.float32)
    start = time.perf_counter()
    for batch in actions:
        envs.step(batch)
    return steps * envs.num_envs / (time.perf_counter() - start)


def bare_rate(task: TaskSpec, n_envs: int, steps: int, rng: np.random.Generator) -> float | None:
    """Env steps/s of the bare MuJoCo step loop over `n_envs` freshly reset envs (None off MuJoCo)."""
    sim = SIMS.get(task.name)
    if sim is None:
        return None
    envs = [task.build_env() for _ in range(n_envs)]
    actions = rng.uniform(-1, 1, (steps, n_envs, task.action_dim))
    return 1e6 / bare_us(envs, sim, actions, clock=time.perf_counter)


def _setting(
    name: str, args: argparse.Namespace, threads: tuple[int, int] | None, device: str | None
) -> dict[str, Any]:
    """A task's training loop and batched env at one thread setting and device (None: the
    config's)."""
    task = get_task(name)
    config = args.config or f"configs/{name}/{args.method}.yaml"
    overrides = [f"--task={name}", *TASK_OVERRIDES.get(name, []), *args.overrides]
    if args.data_dir is not None:
        root = Path(args.data_dir) / f"{name}_expert"
        overrides += [f"--dataset.root={root}", f"--dataset.repo_id=lerobot_drail/{name}_expert"]
    if threads is not None:
        overrides += [f"--torch_threads={threads[0]}", f"--env_threads={threads[1]}"]
    if device is not None:
        overrides.append(f"--policy.device={device}")
    cfg = draccus.parse(TrainConfig, config_path=config, args=overrides)
    resolve_device(cfg)
    cfg.resolve_paths()
    cfg.seed = 0
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(0)
    loop = OnlineLoop(cfg, task)
    envs = task.make_batched_env(cfg.ppo.n_envs, threads=cfg.env_threads, **cfg.env_options)
    envs.reset(seed=1)
    loop.iteration()  # warm-up: first-call allocations, compilation where enabled
    return {
        "task": task,
        "cfg": cfg,
        "config": config,
        "overrides": overrides[1:],
        "loop": loop,
        "envs": envs,
    }


def bench_task(name: str, args: argparse.Namespace) -> list[dict[str, Any]]:
    """One result per setting (each thread setting on each device), measured in interleaved rounds."""
    settings = [
        _setting(name, args, threads, device)
        for threads in (args.threads or [None])
        for device in (args.devices or [None])
    ]
    iterations = args.iterations or ITERATIONS.get(name, 4)
    rng = np.random.default_rng(0)
    rounds: list[list[dict[str, Any]]] = [[] for _ in settings]

    def train_round(loop: OnlineLoop, hp: Any) -> dict[str, float]:
        phases = dict.fromkeys(PHASES, 0.0)
        start = time.perf_counter()
        for _ in range(iterations):
            record = loop.iteration()
            for k in PHASES:
                phases[k] += record[f"time_{k}_s"] / iterations
        return {
            "training_steps_per_s": iterations * hp.n_envs * hp.n_steps / (time.perf_counter() - start),
            **phases,
        }

    for r in range(args.rounds):
        for setting, setting_rounds in zip(settings, rounds, strict=True):
            cfg, envs = setting["cfg"], setting["envs"]
            hp = cfg.ppo
            torch.set_num_threads(cfg.torch_threads)
            env_steps = max(hp.n_steps, 2048 // hp.n_envs)
            row = {"env_steps_per_s": env_rate(envs, env_steps, rng)}
            row["bare_steps_per_s"] = bare_rate(setting["task"], hp.n_envs, env_steps, rng)
            row |= train_round(setting["loop"], hp)
            setting_rounds.append(row)
            print(
                f"{name} ({cfg.torch_threads}/{cfg.env_threads} threads, {cfg.policy.device}) round {r}: bare "
                f"{row['bare_steps_per_s'] or float('nan'):.0f}/s, env {row['env_steps_per_s']:.0f}/s, "
                f"training {row['training_steps_per_s']:.0f}/s",
                flush=True,
            )
    results = []
    for setting, setting_rounds in zip(settings, rounds, strict=True):
        setting["loop"].close()
        setting["envs"].close()
        cfg = setting["cfg"]
        med = {
            k: (None if setting_rounds[0][k] is None else statistics.median(r[k] for r in setting_rounds))
            for k in setting_rounds[0]
        }
        results.append(
            {
                "task": name,
                "method": cfg.method,
                "config": setting["config"],
                "overrides": setting["overrides"],
                "n_envs": cfg.ppo.n_envs,
                "n_steps": cfg.ppo.n_steps,
                "iterations_per_round": iterations,
                "torch_threads": cfg.torch_threads,
                "env_threads": cfg.env_threads,
                "device": cfg.policy.device,
                "rounds": setting_rounds,
                "median": med,
                "training_vs_env": med["training_steps_per_s"] / med["env_steps_per_s"],
                "training_vs_bare": None
                if med["bare_steps_per_s"] is None
                else med["training_steps_per_s"] / med["bare_steps_per_s"],
                # Against the first setting's training and env rates in the same rounds.
                "training_vs_first": med["training_steps_per_s"]
                / results[0]["median"]["training_steps_per_s"]
                if results
                else None,
                "training_vs_first_env": med["training_steps_per_s"] / results[0]["median"]["env_steps_per_s"]
                if results
                else None,
            }
        )
    return results


def _rate(value: float | None) -> str:
    return "-" if value is None else f"{value:,.0f}"


def _threads(res: dict[str, Any]) -> str:
    """torch / env threads of a result, and its device where that is not the CPU."""
    device = res.get("device", "cpu")
    return f"{res['torch_threads']} / {res['env_threads']}" + ("" if device == "cpu" else f", {device}")


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def write_report(results: list[dict[str, Any]], args: argparse.Namespace, out: Path) -> list[str]:
    load = os.getloadavg()
    command = "python " + " ".join(sys.argv)
    machine = (
        f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"torch {torch.__version__}, MuJoCo {mujoco.__version__}; 1-minute load average {load[0]:.2f} at the end"
    )
    lines = [
        "# Training throughput per task",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {machine}. Wall-clock env steps/s, medians over {args.rounds} interleaved rounds. Bare: "
        "`mj_step` of the task's substeps (+ `mj_rnePostConstraint` where contact forces are observed) "
        "over the same number of envs, controls set, no observation, no resets; env: the trainer's batched "
        "env with random actions, resets included; training: whole iterations of the config "
        "(rollout + discriminator + relabel + PPO).",
        "",
        "| task | method | envs x steps | threads | bare sim | env | training | training / env "
        "| training / bare |",
        "|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for res in results:
        med = res["median"]
        lines.append(
            f"| {res['task']} | {res['method']} | {res['n_envs']} x {res['n_steps']} | {_threads(res)} | "
            f"{_rate(med['bare_steps_per_s'])} | {_rate(med['env_steps_per_s'])} | "
            f"{_rate(med['training_steps_per_s'])} | {_ratio(res['training_vs_env'])} | "
            f"{_ratio(res['training_vs_bare'])} |"
        )
    compared = [res for res in results if res["training_vs_first"] is not None]
    if compared:
        lines += [
            "",
            "Against the task's first setting, same rounds (training rate / its training rate, "
            "and / its env rate):",
            "",
            "| task | threads | training / first's training | training / first's env |",
            "|---|---|---:|---:|",
        ]
        lines += [
            f"| {res['task']} | {_threads(res)} | {res['training_vs_first']:.2f}x | "
            f"{_ratio(res['training_vs_first_env'])} |"
            for res in compared
        ]
    lines += [
        "",
        "Seconds per iteration, by phase (share of the iteration):",
        "",
        "| task | threads | " + " | ".join(PHASES) + " |",
        "|---|---|" + "---:|" * len(PHASES),
    ]
    for res in results:
        lines.append(f"| {res['task']} | {_threads(res)} | {phase_cells(res['median'])} |")
    notes = [
        f"- {res['task']}: {' '.join(res['overrides'])}; {res['iterations_per_round']} iteration(s) per round, "
        f"{res['torch_threads']} torch thread(s), {res['env_threads']} env thread(s), models on "
        f"{res.get('device', 'cpu')}"
        for res in results
    ]
    lines += ["", "Settings per task (config overrides of the measurement):", "", *notes]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(
        json.dumps({"command": command, "machine": machine, "load_average": load, "tasks": results}, indent=2)
        + "\n"
    )
    return lines


def parse_threads(text: str) -> list[tuple[int, int]]:
    """`--threads`: "1,1/2,2" -> [(1, 1), (1, 2), (2, 2)] as (torch threads, env threads)."""
    settings = []
    for item in text.split(","):
        parts = [int(p) for p in item.split("/")]
        if len(parts) not in (1, 2) or min(parts) <= 0:
            raise argparse.ArgumentTypeError(f"not a thread setting: {item!r} (T or T/E, positive)")
        settings.append((parts[0], parts[-1]))
    return settings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="all", help="a task name, several separated by commas, or 'all'")
    ap.add_argument("--method", default="drail", help="config configs/<task>/<method>.yaml")
    ap.add_argument("--config", default=None, help="one config for a single task (instead of --method)")
    ap.add_argument("--data_dir", default=None, help="datasets as <data_dir>/<task>_expert")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument(
        "--iterations", type=int, default=None, help="training iterations per round (per-task default)"
    )
    ap.add_argument(
        "--threads",
        type=parse_threads,
        default=None,
        help="thread settings to compare in the same rounds, comma-separated, each T (torch_threads = "
        "env_threads = T) or T/E (torch_threads T, env_threads E), e.g. 1,1/2,2 (default: the config's)",
    )
    ap.add_argument(
        "--devices",
        type=lambda text: text.split(","),
        default=None,
        help="devices of the models to compare in the same rounds, comma-separated (cpu, cuda, "
        "cuda:<i>; default: the config's)",
    )
    ap.add_argument("--out", type=Path, default=Path("results/throughput/report"))
    ap.add_argument("overrides", nargs="*", help="lerobot-drail-train overrides for every task, after --")
    args = ap.parse_args()
    # The configs' paper budgets are not whole iterations; the budget plays no part here.
    logging.getLogger("lerobot_drail.training.online").setLevel(logging.ERROR)
    names = task_names() if args.task == "all" else args.task.split(",")
    unknown = [n for n in names if n not in task_names()]
    if unknown:
        ap.error(f"unknown task(s) {', '.join(unknown)}; known: {', '.join(task_names())}")
    if args.config is not None and len(names) != 1:
        ap.error("--config needs a single --task")
    if args.rounds <= 0:
        ap.error("--rounds must be positive")
    for device in args.devices or []:
        try:
            available_device("--devices", device)
        except ValueError as exc:
            ap.error(str(exc))
    results = [res for name in names for res in bench_task(name, args)]
    print("\n".join(write_report(results, args, args.out)))


if __name__ == "__main__":
    main()
