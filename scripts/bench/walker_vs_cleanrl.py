"""The Walker expert's PPO (`configs/walker/expert_ppo.yaml`) against CleanRL's
`ppo_continuous_action.py` on `Walker2d-v5`, side by side on the same machine.

All trainers start at once, each in its own process and with the same torch thread count
(`OMP_NUM_THREADS`, and `torch.set_num_threads` in ours): ours runs `OnlineLoop.iteration()` of
the config in a child of this script, CleanRL its own CLI with the config's rollout and update
sizes. The CleanRL script is not part of this repository: pass a local copy with
`--cleanrl_script` (and further copies, e.g. one with wider networks, as `--variant LABEL=PATH`),
with its dependencies on `--cleanrl_pythonpath`.

Start-up and the warm-up iterations run untimed; then every trainer is held with SIGSTOP. Each
round resumes one trainer at a time (order rotating per round) for `--iterations` PPO iterations,
timed from the resume to the arrival of the line it prints at the end of its last iteration
(ours: `ITER`, CleanRL: `SPS:`), and stops it again; the child's CPU time over the same span comes
from /proc.

    python scripts/bench/walker_vs_cleanrl.py --cleanrl_script /tmp/cleanrl/ppo_gym1.py \\
        --variant cleanrl_w256=/tmp/cleanrl/ppo_gym1_w256.py --rounds 3 --iterations 4 \\
        --out results/walker_vs_cleanrl/report
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import platform
import queue
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

REPO = Path(__file__).resolve().parents[2]
CONFIG = "configs/walker/expert_ppo.yaml"
OURS = "ours"
CLK_TCK = os.sysconf("SC_CLK_TCK")
RATES = ("steps_per_s", "steps_per_cpu_s")


@dataclass
class Trainer:
    """One side of the comparison: the command that starts it and the line that ends an iteration."""

    label: str
    command: list[str]
    marker: str
    env: dict[str, str]
    cwd: Path
    script: Path | None = None


def config_sizes(config: str) -> dict[str, Any]:
    """The rollout and update sizes of our config, for CleanRL's CLI and the report."""
    import draccus

    from lerobot_drail.training.config import TrainConfig

    cfg = draccus.parse(TrainConfig, config_path=str(REPO / config), args=[])
    hp = cfg.ppo
    return {
        "n_envs": hp.n_envs,
        "n_steps": hp.n_steps,
        "n_minibatches": hp.n_minibatches,
        "n_epochs": hp.n_epochs,
        "lr": cfg.policy.optimizer_lr,
        "hidden_dims": list(cfg.policy.hidden_dims),
        "activation": cfg.policy.activation,
        "total_env_steps": cfg.total_env_steps,
        "seed": cfg.seed,
        "gamma": hp.gamma,
        "gae_lambda": hp.gae_lambda,
        "clip_range": hp.clip_range,
        "value_coef": hp.value_coef,
        "entropy_coef": hp.entropy_coef,
        "fused_update": hp.fused_update,
        "compile": cfg.compile,
        "torch_threads": cfg.torch_threads,
    }


def run_ours_child(config: str, iterations: int, threads: int, env_threads: int = 1) -> None:
    """Child mode: `OnlineLoop.iteration()` of the config, one `ITER <json>` line per iteration."""
    import logging

    import draccus
    import torch

    import lerobot_drail  # noqa: F401
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.config import TrainConfig
    from lerobot_drail.training.online import OnlineLoop

    logging.getLogger("lerobot_drail.training.online").setLevel(logging.ERROR)
    args = [f"--torch_threads={threads}", f"--env_threads={env_threads}"]
    cfg = draccus.parse(TrainConfig, config_path=str(REPO / config), args=args)
    cfg.resolve_paths()
    torch.set_num_threads(cfg.torch_threads)
    loop = OnlineLoop(cfg, get_task(cfg.task))
    for _ in range(iterations):
        record = loop.iteration()
        phases = {k: record[f"time_{k}_s"] for k in ("rollout", "relabel", "ppo")}
        print("ITER " + json.dumps(phases), flush=True)
    loop.close()


def cleanrl_args(sizes: dict[str, Any]) -> list[str]:
    """CleanRL's CLI arguments for the same rollout and update sizes as our config."""
    return [
        "--env-id",
        "Walker2d-v5",
        "--seed",
        str(sizes["seed"]),
        "--num-envs",
        str(sizes["n_envs"]),
        "--num-steps",
        str(sizes["n_steps"]),
        "--num-minibatches",
        str(sizes["n_minibatches"]),
        "--update-epochs",
        str(sizes["n_epochs"]),
        "--learning-rate",
        str(sizes["lr"]),
        "--total-timesteps",
        str(sizes["total_env_steps"]),
        "--no-cuda",
        "--no-track",
        "--no-capture-video",
    ]


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process (its threads included)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


class Child:
    """A started trainer whose reader thread stops it (SIGSTOP) at the end of a chosen iteration."""

    def __init__(self, trainer: Trainer, err: IO[str], stop_at: int):
        self.trainer, self.err = trainer, err
        self.stop_at = stop_at
        self.iterations = 0
        self.lines: queue.Queue[tuple[float, float, dict[str, float]] | None] = queue.Queue()
        self.started = time.perf_counter()
        self.proc = subprocess.Popen(
            trainer.command,
            cwd=trainer.cwd,
            env=trainer.env,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            bufsize=1,
        )
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        """Timestamp every iteration line as it arrives; stop the process at `stop_at`."""
        assert self.proc.stdout is not None
        marker = self.trainer.marker
        for line in self.proc.stdout:
            if not line.startswith(marker):
                continue
            now, cpu = time.perf_counter(), self.cpu_s()
            self.iterations += 1
            if self.iterations == self.stop_at:
                self.proc.send_signal(signal.SIGSTOP)
            self.lines.put((now, cpu, json.loads(line[len(marker) :]) if marker == "ITER " else {}))
        self.lines.put(None)

    def next_iteration(self) -> tuple[float, float, dict[str, float]]:
        """(arrival time, CPU seconds, phase times of ours or {}) of the next iteration line."""
        item = self.lines.get()
        if item is None:
            self.err.seek(0)
            raise RuntimeError(
                f"{self.trainer.label} stopped after {self.iterations} iterations:\n{self.err.read()[-3000:]}"
            )
        return item

    def cpu_s(self) -> float:
        """User + system CPU seconds of the process (its threads included)."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK

    def timed(self, iterations: int, steps_per_iteration: int) -> dict[str, Any]:
        """Resume the stopped process for its next `iterations` iterations and time them."""
        self.stop_at = self.iterations + iterations
        cpu0, start = self.cpu_s(), time.perf_counter()
        self.proc.send_signal(signal.SIGCONT)
        lines = [self.next_iteration() for _ in range(iterations)]
        wall, cpu = lines[-1][0] - start, lines[-1][1] - cpu0
        row: dict[str, Any] = {
            "label": self.trainer.label,
            "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3),
            "steps_per_s": iterations * steps_per_iteration / wall,
            "steps_per_cpu_s": iterations * steps_per_iteration / cpu,
        }
        # The first iteration after a resume spans the time the process was held stopped.
        clean = [p for *_, p in lines[1:] if p]
        if clean:
            row["phases_s"] = {k: statistics.mean(p[k] for p in clean) for k in clean[0]}
        return row

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.terminate()
        self.proc.wait(timeout=30)
        self.reader.join(timeout=30)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def machine() -> dict[str, Any]:
    import mujoco
    import torch
    from bench_report import cpu_model

    return {
        "cpu": cpu_model(),
        "arch": platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": __import__("gymnasium").__version__,
    }


DIFFERENCES = [
    "Networks: ours two separate 2 x 256 tanh MLPs (policy and value), state-independent log-std "
    "initialised at -0.5; CleanRL two separate 2 x 64 tanh MLPs, log-std initialised at 0 (the "
    "`cleanrl_w256` variant widens CleanRL's four hidden layers to 256 and changes nothing else).",
    "Envs: ours the package's batched Walker2d-v5 runner (one object stepping 16 MuJoCo models: "
    "`mj_step` x 4 per env, observations, rewards and terminations in numpy for the batch, no "
    "`mj_rnePostConstraint`, bit for bit gymnasium's results); CleanRL gymnasium's SyncVectorEnv "
    "of 16 `gym.make('Walker2d-v5')` envs, each wrapped in FlattenObservation, "
    "RecordEpisodeStatistics, ClipAction, NormalizeObservation, TransformObservation (clip 10), "
    "NormalizeReward and TransformReward (clip 10), with gymnasium 1.x's next-step autoreset (one "
    "extra `step` call per episode end that returns the reset observation).",
    "Normalisation: ours one running observation mean/std shared by the 16 envs, updated and applied "
    "in the collector (clip 10), and the rewards divided by the running std of the discounted "
    "return once per rollout (clip 10); CleanRL per-env running statistics in the wrappers, every "
    "step.",
    "Returns: ours bootstraps time-limit truncations with V(final observation) (a value forward "
    "for the truncated envs) and normalises the advantages once over the 4096-step batch; CleanRL "
    "treats truncation as termination and normalises the advantages per minibatch.",
    "PPO update: ours the fused minibatch step (`ppo.fused_update`: hand-written forward, backward, "
    "gradient clip and Adam on flat buffers), not compiled; CleanRL autograd through "
    "`torch.distributions.Normal`, `clip_grad_norm_` and `torch.optim.Adam`, a `.item()` per "
    "minibatch and tensorboard scalars (an event file) every iteration.",
    "Same in both: 16 envs x 256 steps per iteration, 10 epochs x 16 minibatches of 256, lr 3e-4 "
    "linearly decayed over the same 20M-step budget, gamma 0.99, GAE 0.95, clip 0.2 (policy and "
    "value), value coefficient 0.5, entropy coefficient 0, gradient norm clip 0.5, Adam eps 1e-5, "
    "seed 1, CPU (the thread counts are in the machine line above).",
    "Gymnasium 1.x adaptation of the CleanRL copy: `TransformObservation` needs the observation "
    "space as its third argument in gymnasium 1.x, so the copy passes `env.observation_space` "
    "there; CleanRL pins gymnasium 0.29.1, which has no Walker2d-v5. Under gymnasium 1.x its "
    "episode-return printing (`final_info`) never fires, so it prints no per-episode lines.",
]


def _x(ratio: float | None) -> str:
    return "-" if ratio is None else f"{ratio:.2f}x"


def _ours_threads(report: dict[str, Any]) -> str:
    threads = report.get("ours_threads") or {"torch": report["torch_threads"], "env": 1}
    return f"{threads['torch']} torch thread(s) and {threads['env']} env thread(s)"


def write_report(report: dict[str, Any], out: Path) -> None:
    m = report["machine"]
    lines = [
        "# Walker expert PPO vs CleanRL's ppo_continuous_action (Walker2d-v5)",
        "",
        f"Command: `{report['command']}`",
        "",
        f"Machine: {m['cpu']} ({m['arch']}), {m['cores']} cores, Python {m['python']}, torch {m['torch']}, "
        f"MuJoCo {m['mujoco']}, gymnasium {m['gymnasium']}; {report['torch_threads']} torch thread(s) per "
        f"CleanRL process, ours {_ours_threads(report)}; 1/5/15-minute load average {' '.join(f'{x:.2f}' for x in report['load_before'])} before, "
        f"{' '.join(f'{x:.2f}' for x in report['load_after'])} after.",
        "",
        f"CleanRL: {report['cleanrl_source']}",
        "",
        "Scripts run (sha256):",
        "",
        *[f"- {label}: `{s['path']}` ({s['sha256'][:16]})" for label, s in report["scripts"].items()],
        "",
        "All trainers start together (start-up and "
        f"{report['warmup']} warm-up iteration(s) each, untimed; then each is held with SIGSTOP). Each round "
        f"resumes one trainer at a time, order rotating per round, for {report['iterations']} PPO iterations "
        f"of {report['steps_per_iteration']} env steps, timed from the resume to the arrival of the last "
        "iteration's line, and stops it again. CPU: the child's user + system time over the same span.",
        "",
        "Time to be warm (s, concurrent start-up): "
        + ", ".join(f"{k} {v:.1f}" for k, v in report["warm_after_s"].items()),
        "",
        "| round | trainer | env steps/s (wall) | env steps/s (CPU) | wall s | CPU s |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    for i, rnd in enumerate(report["rounds"]):
        for row in rnd:
            lines.append(
                f"| {i} | {row['label']} | {row['steps_per_s']:,.0f} | {row['steps_per_cpu_s']:,.0f} | "
                f"{row['wall_s']:.2f} | {row['cpu_s']:.2f} |"
            )
    lines += [
        "",
        "Medians over rounds; ratios are medians of the per-round ratios ours / trainer.",
        "",
        "| trainer | env steps/s (wall) | ours / trainer (wall) | env steps/s (CPU) | ours / trainer (CPU) |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, med in report["median"].items():
        ratio = report["median_ratio"].get(label, {})
        lines.append(
            f"| {label} | {med['steps_per_s']:,.0f} | {_x(ratio.get('steps_per_s'))} | "
            f"{med['steps_per_cpu_s']:,.0f} | {_x(ratio.get('steps_per_cpu_s'))} |"
        )
    phases = report.get("ours_phases_s")
    if phases:
        total = sum(phases.values())
        lines += [
            "",
            "Ours, seconds per iteration by phase (median over rounds of the per-run means of the "
            "iterations after the first of each run, whose own clock spans the time it was held stopped): "
            + ", ".join(f"{k} {v:.3f} ({v / total:.0%})" for k, v in phases.items()),
        ]
    lines += ["", "Configuration differences:", "", *[f"- {d}" for d in report["differences"]]]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cleanrl_script", type=Path, help="a local copy of CleanRL's ppo_continuous_action.py")
    ap.add_argument("--variant", action="append", default=[], help="LABEL=PATH: another CleanRL copy to time")
    ap.add_argument("--cleanrl_pythonpath", default="/tmp/cleanrl_deps", help="CleanRL's extra dependencies")
    ap.add_argument("--cleanrl_source", default="", help="where the CleanRL copy came from (for the report)")
    ap.add_argument("--config", default=CONFIG)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=4, help="timed PPO iterations per run")
    ap.add_argument("--warmup", type=int, default=1, help="untimed PPO iterations per run")
    ap.add_argument("--torch_threads", type=int, default=1)
    ap.add_argument(
        "--ours_threads",
        default=None,
        help="T/E: our trainer's torch_threads T and env_threads E (default: --torch_threads and 1 env "
        "thread); CleanRL keeps --torch_threads",
    )
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--ours_child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.warmup < 1 or args.iterations < 1 or args.rounds < 1:
        ap.error("--warmup, --iterations and --rounds must be positive")
    ours_torch, ours_env = args.torch_threads, 1
    if args.ours_threads is not None:
        try:
            ours_torch, ours_env = (int(p) for p in args.ours_threads.split("/"))
        except ValueError:
            ap.error(f"--ours_threads wants T/E, got {args.ours_threads!r}")
        if min(ours_torch, ours_env) < 1:
            ap.error("--ours_threads must be positive")
    if args.ours_child:
        run_ours_child(args.config, args.warmup + args.rounds * args.iterations + 1, ours_torch, ours_env)
        return
    if args.cleanrl_script is None:
        ap.error("--cleanrl_script is required")
    sizes = config_sizes(args.config)
    steps_per_iteration = sizes["n_envs"] * sizes["n_steps"]
    threads = str(args.torch_threads)
    base_env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads, "PYTHONUNBUFFERED": "1"}
    ours_path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    workdir = Path(tempfile.mkdtemp(prefix="walker_vs_cleanrl_"))
    trainers = [
        Trainer(
            OURS,
            [
                sys.executable,
                str(Path(__file__).resolve()),
                "--ours_child",
                "--config",
                args.config,
                "--iterations",
                str(args.iterations),
                "--rounds",
                str(args.rounds),
                "--warmup",
                str(args.warmup),
                "--torch_threads",
                threads,
                "--ours_threads",
                f"{ours_torch}/{ours_env}",
            ],
            "ITER ",
            {
                **base_env,
                "OMP_NUM_THREADS": str(ours_torch),
                "MKL_NUM_THREADS": str(ours_torch),
                "PYTHONPATH": ours_path,
            },
            REPO,
        )
    ]
    scripts = [("cleanrl", args.cleanrl_script)]
    for item in args.variant:
        label, _, path = item.partition("=")
        if not path:
            ap.error(f"--variant wants LABEL=PATH, got {item!r}")
        scripts.append((label, Path(path)))
    for label, path in scripts:
        path = path.resolve()
        trainers.append(
            Trainer(
                label,
                [sys.executable, str(path), *cleanrl_args(sizes)],
                "SPS:",
                {**base_env, "PYTHONPATH": args.cleanrl_pythonpath},
                workdir,
                path,
            )
        )
    load_before = os.getloadavg()
    rounds = []
    warm_after: dict[str, float] = {}
    with contextlib.ExitStack() as stack:
        children: list[Child] = []
        for trainer in trainers:
            err = stack.enter_context(tempfile.TemporaryFile("w+"))
            children.append(Child(trainer, err, stop_at=args.warmup))
            stack.callback(children[-1].close)
        for child in children:  # start-up and warm-up, concurrently and untimed
            arrival = [child.next_iteration()[0] for _ in range(args.warmup)][-1]
            warm_after[child.trainer.label] = round(arrival - child.started, 1)
            print(f"{child.trainer.label}: warm after {warm_after[child.trainer.label]} s", flush=True)
        for r in range(args.rounds):
            rows = {}
            for child in children[r % len(children) :] + children[: r % len(children)]:
                rows[child.trainer.label] = row = child.timed(args.iterations, steps_per_iteration)
                print(f"round {r} {row['label']}: {row['steps_per_s']:.0f} env steps/s", flush=True)
            rounds.append([rows[t.label] for t in trainers])
    load_after = os.getloadavg()
    labels = [t.label for t in trainers]
    per_label = {label: [next(x for x in rnd if x["label"] == label) for rnd in rounds] for label in labels}
    ours = per_label[OURS]
    phase_keys = ours[0].get("phases_s", {}).keys()
    report = {
        "command": "python " + " ".join(sys.argv),
        "machine": machine(),
        "torch_threads": args.torch_threads,
        "ours_threads": {"torch": ours_torch, "env": ours_env},
        "load_before": load_before,
        "load_after": load_after,
        "warm_after_s": warm_after,
        "cleanrl_source": args.cleanrl_source,
        "scripts": {
            t.label: {"path": str(t.script), "sha256": sha256(t.script)} for t in trainers if t.script
        },
        "config": args.config,
        "sizes": sizes,
        "cleanrl_args": cleanrl_args(sizes),
        "steps_per_iteration": steps_per_iteration,
        "warmup": args.warmup,
        "iterations": args.iterations,
        "rounds": rounds,
        "median": {
            label: {k: statistics.median(x[k] for x in rows) for k in RATES}
            for label, rows in per_label.items()
        },
        "median_ratio": {
            label: {k: statistics.median(o[k] / x[k] for o, x in zip(ours, rows, strict=True)) for k in RATES}
            for label, rows in per_label.items()
            if label != OURS
        },
        "ours_phases_s": {k: statistics.median(x["phases_s"][k] for x in ours) for k in phase_keys},
        "differences": DIFFERENCES,
    }
    if args.out is not None:
        write_report(report, args.out)
    else:
        print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
