"""The Ray task of a sweep: one `lerobot-drail-train` subprocess. Standard library only (and
Ray, which the worker running it has loaded): Ray ships this module to its workers by value, so
a worker starts the trainer without importing `lerobot_drail` itself."""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

PR_SET_PDEATHSIG = 1
# Seconds a child has to stop after SIGTERM before it is killed (a trainer stops within one
# minibatch, then closes its files and environments: seconds, more on a loaded machine).
STOP_GRACE_S = 300.0
# Seconds between checks of a running child (see `call`).
POLL_S = 0.2


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the Ray worker that started it dies (Linux), so killing
    the sweep never leaves a training process writing into a run folder, and the trainer stops
    as on Ctrl-C (at a consistent run folder) rather than being killed in a write."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def call(cmd: list[str], **popen_kwargs) -> int:
    """`subprocess.call(cmd, **popen_kwargs)`, except that an interrupt of this process (Ctrl-C,
    SIGTERM in a command, Ray's `ray.cancel` of the task) stops the child with SIGTERM, so it
    stops as on its own Ctrl-C, rather than with SIGKILL; the interrupt is re-raised once the
    child has exited (after `STOP_GRACE_S`, it is killed)."""
    proc = subprocess.Popen(cmd, **popen_kwargs)
    try:
        # Polled: `ray.cancel` interrupts this thread between bytecodes, which a blocking wait
        # for the child would not return to.
        while (rc := proc.poll()) is None:
            time.sleep(POLL_S)
        return rc
    except BaseException:
        proc.terminate()
        try:
            proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def nodes_path(folder: str | Path) -> Path:
    """The run's node record, beside its folder like its log (`seed<k>.nodes.jsonl`): a new run
    refuses an existing folder, and a restart removes a folder left without a checkpoint."""
    folder = Path(folder)
    return folder.with_name(folder.name + ".nodes.jsonl")


def node_record(folder: str | Path, attempt: int, state: str) -> dict[str, Any]:
    """Where this attempt of the run starts: the Ray node (id and IP), host name, worker pid,
    and the checkpoint it resumes from (None for a new run)."""
    record: dict[str, Any] = {
        "attempt": attempt,
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "state": state,
        "node_id": None,
        "node_ip": None,
        "hostname": socket.gethostname(),
        "worker_pid": os.getpid(),
        "checkpoint": None,
    }
    try:
        import ray

        if ray.is_initialized():
            record["node_id"] = node_id = ray.get_runtime_context().get_node_id()
            # The address the node registered with (`ray start --node-ip-address`), which the
            # worker's own routing address need not be.
            record["node_ip"] = next(
                (n["NodeManagerAddress"] for n in ray.nodes() if n["NodeID"] == node_id),
                ray.util.get_node_ip_address(),
            )
    except Exception:  # outside Ray (or an older one): the host name still says where
        pass
    last = Path(folder) / "checkpoints" / "last"
    if state == "resumable" and last.is_symlink():
        record["checkpoint"] = os.readlink(last)
    return record


def train_run(
    cmd: list[str], folder: str, log: str, restart: bool, cwd: str, attempt: int = 1
) -> tuple[int, float]:
    """Run `cmd` (start or resume one run), its output appended to `log`; `restart` first
    removes a folder left without a checkpoint. Appends this attempt's `node_record` to the
    run's `nodes_path`. Returns (exit status, seconds). Cancelling the task (`ray.cancel`) stops
    the trainer with SIGTERM (see `call`)."""
    start = time.monotonic()
    if threading.current_thread() is threading.main_thread():
        # `ray.cancel` interrupts a task through SIGINT's Python handler, which a worker lacks when
        # the sweep was started with SIGINT ignored (a non-interactive shell's background job).
        signal.signal(signal.SIGINT, signal.default_int_handler)
    run_dir = Path(folder)
    state = "restart" if restart and run_dir.exists() else ("resumable" if "--resume=true" in cmd else "new")
    if restart and run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    record = node_record(run_dir, attempt, state)
    with open(nodes_path(run_dir), "a") as f:
        f.write(json.dumps(record) + "\n")
    where = f"attempt {attempt} on {record['hostname']} (node {record['node_ip']} {record['node_id']})"
    with open(log, "a") as f:
        f.write(f"\n# {time.strftime('%Y-%m-%d %H:%M:%S')} {where} {state}: {subprocess.list2cmdline(cmd)}\n")
        f.flush()
        rc = call(cmd, cwd=cwd, stdout=f, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
    return rc, time.monotonic() - start
