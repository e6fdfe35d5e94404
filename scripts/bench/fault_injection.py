"""Kill -9 a small training run at random moments, fill its disk, resume it each time, and compare
the result with an uninterrupted run of the same config: every metric of `metrics.jsonl` but the
wall-clock ones, and every tensor of every checkpoint both runs have (policy, reward model,
optimizer, RNG and loop state). Exits 1 on any difference and writes a markdown report.

    python scripts/bench/fault_injection.py --kills 4 --disk-full 3 --seed 0 --out results/fault_injection/report.md

Kills land anywhere: before the first checkpoint, inside a checkpoint write, in the final
evaluation. A full disk is a resumed run whose files may not grow past a random size
(RLIMIT_FSIZE, SIGXFSZ ignored, so the write that crosses it fails with EFBIG as on a full
disk): it must stop with one `error: cannot write ...: file too large` line and exit 2 (or
finish, where the limit was never reached). Each fault is followed by `lerobot-drail-train ...
--resume=true` (a folder killed before its first checkpoint restarts from scratch).
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch
from safetensors.torch import load_file

from lerobot_drail.runs.checkpoint import WALL_CLOCK_FIELDS, checkpoints_in, reproducible_metrics

REPO = Path(__file__).resolve().parents[2]
N_ENVS, N_STEPS = 8, 256  # one PPO iteration


def run_args(config: str, dataset: Path, out: Path, iterations: int) -> list[str]:
    n_envs, n_steps = N_ENVS, N_STEPS
    return [
        f"--config_path={config}",
        f"--dataset.root={dataset}",
        "--dataset.repo_id=fault_injection/maze_expert",
        f"--output_dir={out}",
        f"--total_env_steps={iterations * n_envs * n_steps}",
        f"--ppo.n_envs={n_envs}",
        f"--ppo.n_steps={n_steps}",
        "--ppo.n_minibatches=4",
        "--ppo.n_epochs=2",
        "--reward_model.hidden_dims=[32,32]",
        "--reward_model.batch_size=32",
        f"--save_every_env_steps={n_envs * n_steps}",
        "--eval.n_episodes=4",
        "--eval.n_envs=2",
        f"--eval.every_env_steps={3 * n_envs * n_steps}",
        "--progress=false",
    ]


def command(module: str, args: list[str]) -> list[str]:
    return [sys.executable, "-m", f"lerobot_drail.scripts.{module}", *args]


def environment() -> dict[str, str]:
    """The child processes run this checkout's code, offline."""
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}


def metrics_lines(path: Path) -> tuple[int | None, int]:
    """(inode, number of lines) of a metrics.jsonl; (None, 0) while it does not exist."""
    try:
        return path.stat().st_ino, path.read_text().count("\n")
    except FileNotFoundError:
        return None, 0


def train_once(
    args: list[str],
    run: Path,
    log: Path,
    kill_at: tuple[int, float] | None,
    file_size_limit: int | None = None,
) -> tuple[str, float]:
    """Run one training process. With `kill_at = (k, delay)` it is killed with SIGKILL `delay`
    seconds after its `metrics.jsonl` (as this process writes it: a resume rewrites the file
    first) reaches `k` lines, unless it ends first. With `file_size_limit`, its files may not
    grow past that many bytes (its output goes through a pipe, to which the limit does not
    apply). Returns "killed", "exit <rc>" or, for an exit with an error line, "exit <rc>:
    <line>", and the seconds it ran."""
    metrics = run / "metrics.jsonl"
    stale_inode, _ = metrics_lines(metrics)
    start = time.monotonic()
    if file_size_limit is not None:

        def limit_file_size() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

        proc = subprocess.run(
            command("train", args),
            cwd=REPO,
            env=environment(),
            capture_output=True,
            text=True,
            preexec_fn=limit_file_size,
        )
        with open(log, "a") as f:
            f.write(proc.stdout + proc.stderr)
        errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
        outcome = f"exit {proc.returncode}"
        if "Traceback" in proc.stderr or len(errors) > 1:
            outcome += " with a traceback or several error lines"
        elif errors:
            outcome += f": {errors[0]}"
        return outcome, time.monotonic() - start
    with open(log, "a") as f:
        proc = subprocess.Popen(command("train", args), cwd=REPO, env=environment(), stdout=f, stderr=f)
    if kill_at is not None:
        lines, delay = kill_at
        while proc.poll() is None:
            inode, n = metrics_lines(metrics)
            if inode is not None and inode != stale_inode and n >= lines:
                break
            time.sleep(0.005)
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return "killed", time.monotonic() - start
    proc.wait()
    return f"exit {proc.returncode}", time.monotonic() - start


def state_of(run: Path) -> str:
    """Where a run folder stands: its last checkpoint and logged lines."""
    names = [p.name for p in checkpoints_in(run)]
    lines = (run / "metrics.jsonl").read_text().count("\n") if (run / "metrics.jsonl").exists() else 0
    return f"checkpoints {names[-1] if names else 'none'}, {lines} metrics lines"


def compare_checkpoints(a: Path, b: Path) -> list[str]:
    """Differences between the tensors of the checkpoints both runs have."""
    problems = []
    names_a = {p.name for p in checkpoints_in(a)}
    names_b = {p.name for p in checkpoints_in(b)}
    if max(names_a) != max(names_b):
        problems.append(f"final checkpoints differ: {max(names_a)} vs {max(names_b)}")
    for name in sorted(names_a & names_b):
        files_a = sorted(
            p.relative_to(a / "checkpoints" / name) for p in (a / "checkpoints" / name).rglob("*.safetensors")
        )
        files_b = sorted(
            p.relative_to(b / "checkpoints" / name) for p in (b / "checkpoints" / name).rglob("*.safetensors")
        )
        if files_a != files_b:
            problems.append(f"checkpoint {name}: different files {files_a} vs {files_b}")
            continue
        for rel in files_a:
            ta = load_file(str(a / "checkpoints" / name / rel))
            tb = load_file(str(b / "checkpoints" / name / rel))
            bad = [k for k in ta if k not in tb or not torch.equal(ta[k], tb[k])]
            if bad or ta.keys() != tb.keys():
                problems.append(f"checkpoint {name}/{rel}: tensors differ ({', '.join(bad[:3]) or 'keys'})")
    return problems


def compare_metrics(a: Path, b: Path) -> tuple[list[str], int]:
    ma, mb = reproducible_metrics(a / "metrics.jsonl"), reproducible_metrics(b / "metrics.jsonl")
    problems = []
    if len(ma) != len(mb):
        problems.append(f"metrics.jsonl has {len(ma)} vs {len(mb)} lines")
    for i, (ra, rb) in enumerate(zip(ma, mb, strict=False), 1):
        differ = sorted(k for k in ra.keys() | rb.keys() if ra.get(k) != rb.get(k))
        if differ:
            problems.append(f"metrics.jsonl line {i}: {', '.join(differ)} differ")
    return problems, len(ma)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--config", default="configs/maze/drail.yaml")
    parser.add_argument("--iterations", type=int, default=8, help="PPO iterations of 8 envs x 256 steps")
    parser.add_argument("--kills", type=int, default=4, help="kill -9 / resume cycles")
    parser.add_argument(
        "--disk-full", type=int, default=0, help="full-disk (file-size limit) / resume cycles"
    )
    parser.add_argument("--seed", type=int, default=0, help="seeds the kill moments")
    parser.add_argument("--work", default="outputs/fault_injection", help="scratch folder (replaced)")
    parser.add_argument(
        "--out", default=None, help="markdown report (e.g. results/fault_injection/report.md)"
    )
    opts = parser.parse_args()
    work = (REPO / opts.work).resolve()
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    dataset = work / "maze_expert"
    subprocess.run(
        command(
            "convert",
            ["--task=maze", f"--root={dataset}", "--repo_id=fault_injection/maze_expert", "--n_episodes=20"],
        ),
        cwd=REPO,
        env=environment(),
        check=True,
        capture_output=True,
    )

    full, killed = work / "uninterrupted", work / "killed"
    args = run_args(opts.config, dataset, full, opts.iterations)
    outcome, full_s = train_once(args, full, work / "uninterrupted.log", None)
    if outcome != "exit 0":
        print(f"the uninterrupted run failed ({outcome}); see {work / 'uninterrupted.log'}", file=sys.stderr)
        return 1

    rng = random.Random(opts.seed)
    attempts: list[str] = []
    resume = "false"
    # The full disks come after the first kill and before the others: a later kill may land in
    # the final evaluation and leave the run finished, with no fault left to inject.
    first = ["kill"] * min(opts.kills, 1)
    faults = [*first, *["disk full"] * opts.disk_full, *["kill"] * (opts.kills - len(first)), "none"]
    for attempt, planned in enumerate(faults):
        # The first kill lands before the first checkpoint (right after metrics.jsonl appears);
        # each later one at a random moment between the last checkpoint and the end: up to
        # 1.5 s after a random metrics line k (inside the checkpoint write that follows a line,
        # the next iteration, the final evaluation; the final line is iterations + 1). A full
        # disk is a file-size limit between 2 KiB and 512 KiB (log-uniform): it stops the run
        # at a metrics rewrite, a weights file, an optimizer state or a JSON file.
        done = max((int(p.name) for p in checkpoints_in(killed)), default=0) // (N_ENVS * N_STEPS)
        finished = (killed / "checkpoints" / "last" / "eval_info.json").is_file()
        kill_at, limit = None, None
        if planned == "kill" and not finished:
            kill_at = (
                0 if attempt == 0 else rng.randint(done + 1, opts.iterations + 1),
                rng.uniform(0.0, 1.5),
            )
        elif planned == "disk full" and not finished:
            limit = int(2 ** rng.uniform(11, 19))
        args = [*run_args(opts.config, dataset, killed, opts.iterations), f"--resume={resume}"]
        outcome, seconds = train_once(args, killed, work / "killed.log", kill_at, limit)
        fault = "none"
        if kill_at is not None:
            fault = f"kill -9 {kill_at[1]:.2f} s after metrics line {kill_at[0]}"
        elif limit is not None:
            fault = f"files limited to {limit} bytes"
        shown = outcome.replace(str(work), "<work>").replace("|", "/")
        attempts.append(
            f"| {attempt + 1} | --resume={resume} | {fault} | {shown} after {seconds:.1f} s | {state_of(killed)} |"
        )
        resume = "true" if killed.exists() else "false"
        if (
            limit is not None
            and outcome.startswith("exit 2: error: cannot write")
            and "file too large" in outcome
        ):
            continue  # the promised way to stop on a full disk
        if outcome.startswith("exit"):
            if outcome != "exit 0":
                print(f"a resumed run failed ({outcome}); see {work / 'killed.log'}", file=sys.stderr)
                return 1
            if kill_at is None and limit is None:
                break
    n_kills = sum("| killed" in a for a in attempts)
    n_full = sum("file too large" in a for a in attempts)

    metric_problems, n_lines = compare_metrics(full, killed)
    tensor_problems = compare_checkpoints(full, killed)
    problems = metric_problems + tensor_problems
    n_common = len({p.name for p in checkpoints_in(full)} & {p.name for p in checkpoints_in(killed)})
    verdict = "identical" if not problems else f"{len(problems)} difference(s)"
    invocation = "python scripts/bench/fault_injection.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = [
        "# Fault injection: kill -9, a full disk, and resume",
        "",
        f"`{invocation}`",
        "",
        f"A DRAIL run on Maze ({opts.config}, {opts.iterations} PPO iterations of 8 envs x 256 steps, a "
        f"checkpoint after each, an evaluation every 3) trained once uninterrupted ({full_s:.1f} s with "
        f"start-up) and once killed with SIGKILL {n_kills} time(s) at random moments and stopped by a "
        f"full disk {n_full} time(s) (seed {opts.seed}), each fault followed by `--resume=true`.",
        "",
        "| run | flag | fault | outcome | run folder afterwards |",
        "|---|---|---|---|---|",
        *attempts,
        "",
        f"**Result: {verdict}.** Compared: {n_lines} lines of `metrics.jsonl` (every field except "
        f"{', '.join(WALL_CLOCK_FIELDS)} and the `time_*` phase timings) and every tensor of the "
        f"{n_common} checkpoint(s) both runs have (policy, reward model, optimizers, RNG, loop state).",
        "",
        *(f"- {p}" for p in problems),
    ]
    text = "\n".join(report).rstrip() + "\n"
    print(text)
    if opts.out:
        Path(opts.out).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.out).write_text(text)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
