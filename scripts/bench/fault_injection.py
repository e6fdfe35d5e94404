"""Kill -9 (or SIGTERM) a small training run at random moments, fill its disk, resume it each
time, and compare the result with an uninterrupted run of the same config: every metric of
`metrics.jsonl` but the wall-clock ones, and every tensor of every checkpoint both runs have
(policy, reward model, optimizer, RNG and loop state). Then inject a NaN: resume a copy of the uninterrupted run from
a random checkpoint on an expert dataset whose actions are 1e38, which must stop with one
`error: training diverged ...` line, exit status 3 and the checkpoints untouched. Exits 1 on any
difference and writes a markdown report.

    python scripts/bench/fault_injection.py --kills 4 --seed 0 --out results/fault_injection/report.md
    python scripts/bench/fault_injection.py --signal TERM --kills 4 --seed 0 --out results/fault_injection/sigterm.md
    python scripts/bench/fault_injection.py --kills 3 --disk-full 3 --seed 0 --out results/fault_injection/disk_full.md

Kills land anywhere: before the first checkpoint, inside a checkpoint write, in the final
evaluation. Each kill is followed by `lerobot-drail-train ... --resume=true` (a folder killed
before its first checkpoint restarts from scratch). With `--signal TERM` each stopped process
must also have exited with status 143 after one `terminated: ...` line and no traceback.
A full disk (`--disk-full`) is a resumed run whose files may not grow past a random size
(RLIMIT_FSIZE, SIGXFSZ ignored, so the write that crosses it fails with EFBIG as on a full
disk): it must stop with one `error: cannot write ...: file too large` line and exit 2 (or
finish, where the limit was never reached), and be resumed like a kill.
"""

from __future__ import annotations

import argparse
import hashlib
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
    signum: int = signal.SIGKILL,
    file_size_limit: int | None = None,
) -> tuple[str, float]:
    """Run one training process. With `kill_at = (k, delay)` it gets `signum` `delay` seconds
    after its `metrics.jsonl` (as this process writes it: a resume rewrites the file first)
    reaches `k` lines, unless it ends first. With `file_size_limit`, its files may not grow past
    that many bytes (its output goes through a pipe, to which the limit does not apply).
    Returns "killed" or "exit <rc>" (with SIGTERM: "terminated" when it stopped as it should,
    one `terminated:` line and exit status 143; with a file-size limit "exit <rc>: <its error
    line>") and the seconds it ran."""
    metrics = run / "metrics.jsonl"
    stale_inode, _ = metrics_lines(metrics)
    start = time.monotonic()
    log_start = log.stat().st_size if log.exists() else 0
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
            proc.send_signal(signum)
            proc.wait()
            if signum == signal.SIGKILL:
                return "killed", time.monotonic() - start
            if proc.returncode == 0:  # it had finished: a command ignores signals once it is done
                return "exit 0", time.monotonic() - start
            with open(log, "rb") as f:
                f.seek(log_start)
                text = f.read().decode(errors="replace")
            stopped = [line for line in text.splitlines() if line.startswith(("terminated", "error"))]
            clean = proc.returncode == 143 and len(stopped) == 1 and stopped[0].startswith("terminated: ")
            if clean and "Traceback" not in text:
                return "terminated", time.monotonic() - start
            return (
                f"exit {proc.returncode} after SIGTERM ({len(stopped)} stop lines)",
                time.monotonic() - start,
            )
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


def garbage_actions(dataset: Path, out: Path) -> None:
    """A copy of `dataset` whose actions are all 1e38: the discriminator's loss overflows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    shutil.copytree(dataset, out)
    for path in (out / "data").rglob("*.parquet"):
        table = pq.read_table(path)
        index = table.schema.get_field_index("action")
        actions = [[1e38] * len(a) for a in table.column("action").to_pylist()]
        pq.write_table(
            table.set_column(index, "action", pa.array(actions, table.schema.field(index).type)), path
        )


def tree_hash(folder: Path) -> str:
    """One hash of every path, file and link under `folder`."""
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        digest.update(str(path.relative_to(folder)).encode())
        if path.is_symlink():
            digest.update(os.readlink(path).encode())
        elif path.is_file():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def inject_nan(
    config: str, dataset: Path, full: Path, work: Path, iterations: int, rng: random.Random
) -> tuple[str, list[str]]:
    """Resume a copy of `full` from a random checkpoint before its last on an expert dataset of
    1e38 actions; returns a report line and the problems (it must stop with exit status 3 and one
    `error: training diverged` line, its checkpoints untouched)."""
    run, garbage, log = work / "diverged", work / "maze_expert_garbage", work / "diverged.log"
    shutil.copytree(full, run, symlinks=True)
    garbage_actions(dataset, garbage)
    names = [p.name for p in checkpoints_in(run)]
    resume_at = rng.choice(names[:-1])
    (run / "checkpoints" / "last").unlink()
    (run / "checkpoints" / "last").symlink_to(resume_at)
    before = tree_hash(run / "checkpoints")
    args = [*run_args(config, garbage, run, iterations), "--resume=true"]
    outcome, seconds = train_once(args, run, log, None)
    errors = [line for line in log.read_text().splitlines() if line.startswith("error")]
    problems = []
    if outcome != "exit 3" or len(errors) != 1 or not errors[0].startswith("error: training diverged in "):
        problems.append(f"the injected NaN gave {outcome} and {len(errors)} error line(s); see {log}")
    if tree_hash(run / "checkpoints") != before:
        problems.append("the diverged run changed its checkpoints")
    line = errors[0] if errors else "(none)"
    row = f"| resumed from {resume_at} on 1e38 actions | {outcome} after {seconds:.1f} s | `{line}` |"
    return row, problems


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
    parser.add_argument("--kills", type=int, default=4, help="kill / resume cycles")
    parser.add_argument(
        "--signal", choices=["KILL", "TERM"], default="KILL", help="the signal each kill sends"
    )
    parser.add_argument(
        "--disk-full", type=int, default=0, help="full-disk (file-size limit) / resume cycles"
    )
    parser.add_argument("--seed", type=int, default=0, help="seeds the kill moments and file-size limits")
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

    signum = signal.SIGKILL if opts.signal == "KILL" else signal.SIGTERM
    fault_name = "kill -9" if opts.signal == "KILL" else "SIGTERM"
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
        outcome, seconds = train_once(args, killed, work / "killed.log", kill_at, signum, limit)
        fault = "none"
        if kill_at is not None:
            fault = f"{fault_name} {kill_at[1]:.2f} s after metrics line {kill_at[0]}"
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
    n_kills = sum(f"| {'killed' if opts.signal == 'KILL' else 'terminated'}" in a for a in attempts)
    n_full = sum("file too large" in a for a in attempts)

    metric_problems, n_lines = compare_metrics(full, killed)
    tensor_problems = compare_checkpoints(full, killed)
    nan_row, nan_problems = inject_nan(opts.config, dataset, full, work, opts.iterations, rng)
    problems = metric_problems + tensor_problems + nan_problems
    n_common = len({p.name for p in checkpoints_in(full)} & {p.name for p in checkpoints_in(killed)})
    verdict = "identical" if not problems else f"{len(problems)} difference(s)"
    invocation = "python scripts/bench/fault_injection.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = [
        f"# Fault injection: {fault_name}{', a full disk' if opts.disk_full else ''} and resume, an injected NaN",
        "",
        f"`{invocation}`",
        "",
        f"A DRAIL run on Maze ({opts.config}, {opts.iterations} PPO iterations of 8 envs x 256 steps, a "
        f"checkpoint after each, an evaluation every 3) trained once uninterrupted ({full_s:.1f} s with "
        f"start-up) and once stopped with SIG{opts.signal} {n_kills} time(s) at random moments (seed "
        f"{opts.seed}), "
        + (f"stopped by a full disk {n_full} time(s), " if opts.disk_full else "")
        + "each stop followed by `--resume=true`"
        + (
            " (each SIGTERM must end with exit status 143 and one `terminated:` line)."
            if opts.signal == "TERM"
            else "."
        ),
        "",
        "| run | flag | fault | outcome | run folder afterwards |",
        "|---|---|---|---|---|",
        *attempts,
        "",
        "The injected NaN: a copy of the uninterrupted run resumed on an expert dataset whose actions "
        "are 1e38 (it must stop with exit status 3, one error line, its checkpoints untouched):",
        "",
        "| fault | outcome | error line |",
        "|---|---|---|",
        nan_row,
        "",
        f"**Result: {verdict}.** Compared: {n_lines} lines of `metrics.jsonl` (every field except "
        f"{', '.join(WALL_CLOCK_FIELDS)} and the `time_*` phase timings) and every tensor of the "
        f"{n_common} checkpoint(s) both runs have (policy, reward model, optimizers, RNG, loop state); "
        "the diverged run's checkpoints before and after.",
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
