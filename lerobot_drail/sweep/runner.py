"""Running a sweep's training runs as Ray tasks (one `lerobot-drail-train` subprocess each)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TextIO

from lerobot_drail.sweep import worker
from lerobot_drail.sweep.grid import Run, RunState, final_eval_info, run_state


def log_path(run: Run) -> Path:
    """The run's training log, beside its folder (which a clean restart removes)."""
    return run.folder.with_name(run.folder.name + ".log")


def convert_dataset(run: Run, cwd: str) -> None:
    """Record the dataset a run's axis value needs (`axis.convert`) when it is missing."""
    if run.convert is None or run.dataset_root is None:
        return
    root = run.dataset_root if run.dataset_root.is_absolute() else Path(cwd) / run.dataset_root
    if root.exists():
        return
    cmd = [sys.executable, "-m", "lerobot_drail.scripts.convert", f"--task={run.task}", f"--root={root}"]
    cmd += [a for a in run.convert if not a.startswith(("--root=", "--task="))]
    print(f"recording the dataset {root}: {subprocess.list2cmdline(cmd)}", flush=True)
    rc = worker.call(cmd, cwd=cwd)
    if rc != 0:
        raise RuntimeError(f"recording {root} failed (exit status {rc})")


# Ray's setting (an environment variable its raylet reads): how much the workers it starts add to its niceness.
RAY_WORKER_NICENESS = "RAY_worker_niceness"


def init_ray(address: str | None, num_cpus: float | None) -> None:
    """Connect to `address` (or $RAY_ADDRESS), else start an embedded local Ray. The process's
    SIGTERM handler stays as it was (`ray.init` replaces it with an exit, which would leave the
    sweep's trainers to be killed rather than stopped, see `run_all`)."""
    import ray

    if ray.is_initialized():
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    sigterm_handler = signal.getsignal(signal.SIGTERM)
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        # Ray raises its workers' niceness by 15, and the trainers inherit it; an embedded sweep's
        # trainers run at the sweep's own priority instead.
        os.environ.setdefault(RAY_WORKER_NICENESS, "0")
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    if sigterm_handler is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, sigterm_handler)


# Where an embedded or connected Ray's own output goes: `<sweep folder>/ray.log`.
RAY_LOG = "ray.log"


def _writes_to_fd(stream: TextIO, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError):  # pytest's capture, io.StringIO
        return False


@contextlib.contextmanager
def ray_output(path: Path) -> Iterator[Callable[[str], None]]:
    """Send everything this process prints while Ray runs to `path` (appended): Ray's own
    messages (its driver's C++ `logging.cc` lines on fd 2, the raylet death notices with their
    state dumps that it prints on stdout, its Python loggers' lines, those of the Ray processes
    an embedded Ray starts). Yields `echo`, which prints one line of the sweep's own to the real
    stdout (and to `path`, for context). Ray offers no switch for its error messages to the
    driver (`log_to_driver=False` covers only the workers' output), so the process's stdout and
    stderr, file descriptors and Python streams alike, point at the file until the block ends."""
    path.parent.mkdir(parents=True, exist_ok=True)
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    log = open(path, "a", buffering=1)  # noqa: SIM115 (closed below)
    log.write(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} lerobot-drail-sweep (pid {os.getpid()})\n")
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    streams = sys.stdout, sys.stderr
    # The real stdout: a copy of fd 1 when sys.stdout writes there, else sys.stdout itself.
    out: TextIO = sys.stdout
    if _writes_to_fd(sys.stdout, 1):
        out = open(os.dup(saved[1]), "w", buffering=1, encoding=sys.stdout.encoding, errors="replace")  # noqa: SIM115

    def echo(line: str) -> None:
        print(line, file=out, flush=True)
        print(line, file=log, flush=True)

    try:
        for fd in saved:
            os.dup2(log.fileno(), fd)
        sys.stdout = sys.stderr = log
        yield echo
    finally:
        sys.stdout, sys.stderr = streams
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        if out is not streams[0]:
            out.close()
        log.close()


def shutdown_ray() -> None:
    """Disconnect from Ray (an embedded Ray stops), inside `ray_output` so that its last words
    go to the file too."""
    import ray

    ray.shutdown()


def cluster_nodes() -> int:
    import ray

    return sum(1 for node in ray.nodes() if node.get("Alive"))


def node_failure(exc: BaseException) -> bool:
    """Whether `exc`, raised by `ray.get` of a run's task, means the run was lost with its node
    or its Ray worker (the node died or was unreachable, the worker crashed, its raylet died,
    the result's owner or the result was lost, the task was cancelled, or a Ray system error,
    also wrapped in a `RayTaskError`), rather than failing on its own: a trainer that fails
    returns its exit status, and an exception of the task's own code is a `RayTaskError`
    wrapping that exception. A cancelled task is one whose Ray worker was interrupted (with its
    node going down): the sweep's own cancels, when it stops (`stop_tasks`), end `run_all`, so
    their results never reach this test and are never retried."""
    from ray import exceptions as rex

    lost = (
        rex.NodeDiedError,
        rex.WorkerCrashedError,
        rex.LocalRayletDiedError,
        rex.ObjectLostError,  # OwnerDiedError, ObjectFetchTimedOutError, ...
        rex.TaskCancelledError,  # not by the sweep: its own cancels end run_all
        rex.RaySystemError,
    )
    if isinstance(exc, rex.RayTaskError):
        cause = getattr(exc, "cause", None)
        return isinstance(cause, lost) and not isinstance(cause, rex.RayTaskError)
    return isinstance(exc, lost)


def last_node(run: Run) -> dict[str, Any] | None:
    """The last record of the run's `worker.nodes_path` (where its latest attempt started)."""
    path = worker.nodes_path(run.folder)
    try:
        lines = path.read_text().splitlines()
        return json.loads(lines[-1]) if lines else None
    except (OSError, ValueError):
        return None


def note_node_failure(run: Run, exc: BaseException, attempt: int, attempts: int) -> str:
    """Record in the run's log that its attempt `attempt` of at most `attempts` was lost with its
    node; returns where it ran ("on <ip> (node <id>)", or "")."""
    node = last_node(run)
    where = ""
    if node is not None and node.get("attempt") == attempt:
        where = f" on {node.get('node_ip') or node.get('hostname')} (node {str(node.get('node_id'))[:12]})"
    message = " ".join(str(exc).split())[:300]
    with contextlib.suppress(OSError), open(log_path(run), "a") as f:
        f.write(
            f"\n# {time.strftime('%Y-%m-%d %H:%M:%S')} attempt {attempt}/{attempts} lost{where}: "
            f"{type(exc).__name__}: {message}\n"
        )
    return where


def cluster_cpus() -> float:
    import ray

    return float(ray.cluster_resources().get("CPU", 1.0))


def duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


def result_text(run: Run) -> str:
    info = final_eval_info(run.folder)
    if info is None:
        return "no final evaluation"
    overall = info.get("overall", {})
    parts = []
    if overall.get("pc_success") is not None:
        parts.append(f"success {overall['pc_success']:.1f}%")
    if overall.get("avg_sum_reward") is not None:
        parts.append(f"return {overall['avg_sum_reward']:.1f}")
    return ", ".join(parts) or "finished"


def run_all(
    runs: list[Run],
    concurrency: int,
    cpus_per_run: float,
    cwd: str,
    n_total: int,
    n_done: int,
    echo: Callable[[str], None] = print,
    max_node_retries: int = 0,
) -> list[Run]:
    """Run `runs` as Ray tasks, at most `concurrency` at once; print one line per finished run
    with the overall count and an ETA. A run lost with its node or Ray worker (`node_failure`)
    is submitted again, up to `max_node_retries` times, and resumes from its last checkpoint
    wherever Ray places it (one line per retry); a trainer's own failure is not retried. An
    interrupt (Ctrl-C, SIGTERM) cancels the running tasks, whose trainers then stop as on their
    own Ctrl-C (see `worker.call`), waits for them and is re-raised with a message that says how
    to continue. Returns the runs that failed."""
    import ray

    ray.cloudpickle.register_pickle_by_value(worker)
    task = ray.remote(num_cpus=cpus_per_run, max_retries=0)(worker.train_run)
    pending = list(runs)
    in_flight: dict[ray.ObjectRef, tuple[Run, float, bool]] = {}
    failed: list[Run] = []
    attempts: dict[Path, int] = {}
    durations: list[float] = []  # of the runs trained from their start: a resumed run's says little
    started = time.monotonic()
    try:
        while pending or in_flight:
            while pending and len(in_flight) < concurrency:
                run = pending.pop(0)
                state = run_state(run.folder)
                attempts[run.folder] = attempt = attempts.get(run.folder, 0) + 1
                ref = task.remote(
                    run.command(state),
                    str(run.folder),
                    str(log_path(run)),
                    state is RunState.NEW,
                    cwd,
                    attempt,
                )
                in_flight[ref] = (run, time.monotonic(), state is RunState.NEW)
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            run, submitted, from_start = in_flight.pop(ready[0])
            try:
                rc, seconds = ray.get(ready[0])
            except Exception as e:  # a node or worker lost, or the task raised
                attempt, limit, lost = attempts[run.folder], 1 + max_node_retries, node_failure(e)
                if lost and run_state(run.folder) is RunState.FINISHED:
                    rc, seconds = 0, time.monotonic() - submitted  # lost after its final checkpoint
                elif lost and attempt < limit:
                    where = note_node_failure(run, e, attempt, limit)
                    echo(
                        f"retrying {run.name} after node failure (attempt {attempt + 1}/{limit}): {type(e).__name__}{where}"
                    )
                    pending.insert(0, run)  # resumes from its last checkpoint (run_state above)
                    continue
                else:  # the run is left to a rerun of the sweep
                    if lost:
                        note_node_failure(run, e, attempt, limit)
                    rc, seconds = -1, 0.0
                    echo(f"  ({type(e).__name__}: {' '.join(str(e).split())[:200]})")
            n_done += 1
            remaining = len(pending) + len(in_flight)
            if rc == 0:
                if from_start and attempts[run.folder] == 1:
                    durations.append(seconds)
                status = f"finished {run.name}: {result_text(run)} ({duration(seconds)})"
            else:
                failed.append(run)
                status = f"FAILED {run.name} (exit status {rc}; log {log_path(run)})"
            eta = remaining * (sum(durations) / len(durations)) / concurrency if durations else None
            eta_text = f", ETA {duration(eta)}" if eta is not None and remaining else ""
            elapsed = duration(time.monotonic() - started)
            echo(f"[{n_done}/{n_total}] {status}; {remaining} to go, {elapsed} elapsed{eta_text}")
    except KeyboardInterrupt as e:
        # The sweep stops: its running runs are cancelled, never retried nor counted as lost.
        stopped = stop_tasks(list(in_flight))
        raise type(e)(
            f"its {stopped} running training run(s) stopped, each keeping its last checkpoint"
        ) from None
    return failed


def stop_tasks(refs: list) -> int:
    """Cancel the Ray tasks `refs` and wait for them to end (their trainers get SIGTERM and stop
    within `worker.STOP_GRACE_S`); returns how many there were."""
    import ray

    for ref in refs:
        ray.cancel(ref)
    if refs:
        ray.wait(refs, num_returns=len(refs), timeout=worker.STOP_GRACE_S + 30)
    return len(refs)
