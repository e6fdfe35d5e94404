"""`lerobot-drail-sweep --address=...` on a real Ray cluster of two nodes, a head and a second
node started with `ray start` on this machine: the run on the second node, killed with it, is
retried on the head within the same sweep and resumes from its last checkpoint to the same
metrics and weights as an uninterrupted run; the sweep's output stays one line per run (and one
per retry), Ray's own messages go to `<sweep>/ray.log`; each run records its nodes."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs Ray (the sweep extra)")

REPO = Path(__file__).resolve().parents[1]
# The second node on a loopback address of its own, as on another machine (the head takes the
# machine's address; it listens on all of them).
HEAD_IP, NODE_IP = "127.0.0.1", "127.0.0.2"
AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")
N_PORTS = 60  # per cluster: a block of free ports, each node's services and workers in its half


def port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("", port))
        except OSError:
            return False
    return True


def free_port_block(n: int) -> int:
    """The first of `n` consecutive ports that are free now."""
    for _ in range(100):
        base = random.randrange(20000, 60000 - n)
        if all(port_free(p) for p in range(base, base + n)):
            return base
    raise RuntimeError(f"no {n} consecutive free ports")


def processes() -> dict[int, tuple[int, str, str]]:
    """Every live process (zombies aside): pid -> (parent pid, command line, where its stdout and
    stderr go)."""
    table = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            outputs = " ".join(os.readlink(entry / "fd" / fd) for fd in ("1", "2"))
        except OSError:
            continue
        state, ppid = stat.rsplit(")", 1)[1].split()[:2]
        if state != "Z":
            table[int(entry.name)] = (int(ppid), cmdline, outputs)
    return table


class Cluster:
    """A Ray head and a second node on this machine, each with 1 CPU and its own temp dir and
    ports (never the machine's other Ray instances). Its processes are found by their temp dir
    (raylet, GCS, agents, log monitor, workers) and their descendants (the trainers)."""

    def __init__(self, log: Path):
        # Short: Ray's socket paths live under the temp dir and have a length limit.
        self.root = Path(f"/tmp/rc-{uuid.uuid4().hex[:8]}")
        self.base = free_port_block(N_PORTS)
        self.address = f"{HEAD_IP}:{self.base}"
        self.log = log
        self.env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        # The GCS notices a dead node within about 10 s; agents may start slowly on a busy machine.
        self.env |= {
            "RAY_health_check_period_ms": "1000",
            "RAY_health_check_timeout_ms": "1000",
            "RAY_health_check_failure_threshold": "10",
            "RAY_agent_register_timeout_ms": "120000",
            # The workers (and the trainers) at the test's niceness, not Ray's 15 above it: a
            # trainer at niceness 19 beside other jobs makes no checkpoint in the test's time.
            "RAY_worker_niceness": "0",
        }

    def node_args(self, offset: int) -> list[str]:
        p = self.base + offset
        return [
            f"--node-manager-port={p + 1}",
            f"--object-manager-port={p + 2}",
            f"--dashboard-agent-listen-port={p + 4}",
            f"--dashboard-agent-grpc-port={p + 5}",
            f"--runtime-env-agent-port={p + 6}",
            f"--metrics-export-port={p + 7}",
            f"--min-worker-port={p + 10}",
            f"--max-worker-port={p + 29}",
            "--num-cpus=1",
            f"--object-store-memory={100 * 1024 * 1024}",
            "--disable-usage-stats",
            # No log monitor (it publishes the workers' output, which the sweep does not take:
            # log_to_driver=False): one Python process less to start beside the agents, which
            # the raylet waits for only about 15 s.
            "--include-log-monitor=false",
        ]

    def ray_start(self, which: str, args: list[str], tries: int = 3) -> None:
        """`ray start` one node; a start that misses Ray's start-up deadlines (the raylet waits
        about 15 s for its agents, `ray start` 30 s for the raylet: a busy machine can miss
        them) is cleaned up and tried again."""
        cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", f"--temp-dir={self.root / which}", *args]
        for _ in range(tries):
            with open(self.log, "a") as f:
                f.write(f"$ {subprocess.list2cmdline(cmd)}\n")
                f.flush()
                rc = subprocess.call(cmd, env=self.env, stdout=f, stderr=subprocess.STDOUT, timeout=300)
            if rc == 0:
                return
            self.kill(which)
            shutil.rmtree(self.root / which, ignore_errors=True)
        raise AssertionError(f"ray start failed {tries} times:\n" + self.log.read_text()[-3000:])

    def start(self) -> None:
        head = [f"--port={self.base}", "--include-dashboard=false", f"--dashboard-port={self.base + 3}"]
        self.ray_start("head", ["--head", *head, *self.node_args(0)])
        node = [f"--address={self.address}", f"--node-ip-address={NODE_IP}"]
        self.ray_start("node", [*node, *self.node_args(N_PORTS // 2)])

    def pids(self, which: str = "") -> dict[int, str]:
        """The processes of one node (`head`, `node`) or of the whole cluster (""), with their
        descendants: those whose command line or output names its temp dir (Ray's workers and
        agents rename themselves `ray::...` but write to its session's logs). pid -> command line."""
        table = processes()
        mark = str(self.root / which)
        found = {pid for pid, (_, cmdline, outputs) in table.items() if mark in cmdline + outputs}
        while children := {pid for pid, (ppid, *_) in table.items() if ppid in found} - found:
            found |= children
        return {pid: table[pid][1] for pid in found - {os.getpid()}}

    def kill(self, which: str = "", spare: tuple[str, ...] = ()) -> None:
        """SIGKILL every process of `which`, but those whose command line starts with one of
        `spare`, until none is left."""
        deadline = time.monotonic() + 30
        while pids := [
            pid for pid, cmdline in self.pids(which).items() if not (spare and cmdline.startswith(spare))
        ]:
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            assert time.monotonic() < deadline, f"processes of {which or 'the cluster'} survive SIGKILL"
            time.sleep(0.2)

    def stop(self) -> None:
        self.kill()
        shutil.rmtree(self.root, ignore_errors=True)


def nodes(folder: Path) -> list[dict]:
    path = folder.with_name(folder.name + ".nodes.jsonl")
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_run_lost_with_its_node_is_retried_on_the_head_and_ends_as_if_uninterrupted(maze_dataset, tmp_path):
    from safetensors.torch import load_file

    from lerobot_drail.runs import checkpoint as ckpt
    from lerobot_drail.sweep.grid import RunState, run_state

    out = tmp_path / "sweep"
    config = tmp_path / "cluster.yaml"
    # Two DRAIL runs of one config and seed (`copy` changes nothing but the folder), a
    # checkpoint every 2 PPO iterations of 256 env steps; and a run with a bad config.
    config.write_text(
        f"""output_dir: {out}
max_concurrent: 2
overrides: [--dataset.root={maze_dataset}, --dataset.repo_id=test/maze_expert, --eval.n_episodes=2,
            --eval.n_envs=2, --ppo.n_envs=4, --ppo.n_steps=64, --ppo.n_epochs=2, --ppo.n_minibatches=4]
online_overrides: [--total_env_steps=4096, --save_every_env_steps=512, --eval.every_env_steps=0]
grids:
  - tasks: [maze]
    methods: [drail]
    seeds: [1]
    axis: {{name: copy, also: {{dataset.repo_id: test/maze_expert}}, values: [1, 2]}}
  - tasks: [maze]
    methods: [drail]
    seeds: [7]
    overrides: [--ppo.n_envs=0]
"""
    )
    runs = [out / "maze" / "drail" / f"copy={k}" / "seed1" for k in (1, 2)]
    bad = out / "maze" / "drail" / "seed7"
    cluster = Cluster(tmp_path / "cluster.log")
    sweep = None
    stdout, stderr = tmp_path / "sweep.out", tmp_path / "sweep.err"
    started = time.monotonic()
    try:
        cluster.start()
        with open(stdout, "w") as o, open(stderr, "w") as e:
            sweep = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "lerobot_drail.scripts.sweep",
                    f"--config_path={config}",
                    f"--address={cluster.address}",
                ],
                cwd=REPO,
                env=cluster.env,
                stdout=o,
                stderr=e,
            )

        def sweep_output() -> str:
            return stdout.read_text() + stderr.read_text()[-3000:] + cluster.log.read_text()[-2000:]

        # Wait until the run placed on the second node has a checkpoint, then kill that node.
        deadline = time.monotonic() + 600  # about 30 s on an idle machine
        while True:
            assert sweep.poll() is None, sweep_output()
            assert time.monotonic() < deadline, (
                "the run on the second node made no checkpoint\n" + sweep_output()
            )
            on_node = [r for r in runs if any(n["node_ip"] == NODE_IP for n in nodes(r))]
            if on_node and ckpt.last_checkpoint(on_node[0]) is not None:
                break
            time.sleep(0.2)
        (killed,) = on_node
        # The raylet, its workers and the trainer die at once. The node's agents (Ray names
        # them in their command lines) outlive their raylet for a moment and report its death to
        # the driver, with the last lines of its log: the state dumps a sweep used to print.
        cluster.kill("node", spare=AGENTS)
        assert run_state(killed) is RunState.RESUMABLE, "it finished before the kill: raise its budget"
        at_kill = ckpt.last_checkpoint(killed).name
        (other,) = [r for r in runs if r != killed]

        assert sweep.wait(timeout=900) == 1, sweep_output()  # the bad config's run failed
    finally:
        if sweep is not None and sweep.poll() is None:
            sweep.kill()
            sweep.wait()
        cluster.stop()
    elapsed = time.monotonic() - started

    # One line per run and per retry; Ray's own messages (the raylet's death notice and state
    # dumps, its C++ logging lines) are in ray.log, not in the sweep's output.
    lines = stdout.read_text().splitlines()
    name = "maze/drail copy=" + killed.parent.name.split("=")[1] + " seed 1"
    assert lines[0].endswith("3 runs, 0 finished, 0 to resume, 3 to start"), lines
    assert lines[1].startswith("Ray: 2 CPUs on 2 node(s), 2 runs at once"), lines
    retries = [line for line in lines if line.startswith("retrying")]
    assert len(retries) == 1 and retries[0].startswith(f"retrying {name} after node failure (attempt 2/4): ")
    assert f"on {NODE_IP}" in retries[0], retries
    assert sum(line.startswith("[") and " finished maze/drail copy=" in line for line in lines) == 2, lines
    # A run that fails on its own is reported once, not retried.
    assert (
        sum(line.startswith("[") and "FAILED maze/drail seed 7 (exit status 2;" in line for line in lines)
        == 1
    )
    assert len(lines) == 6, lines
    assert len(nodes(bad)) == 1 and "must be positive" in (bad.parent / "seed7.log").read_text()
    err = stderr.read_text()
    assert err.splitlines()[-1].startswith("error: 1 of 3 runs failed (maze/drail seed 7)"), err[-3000:]
    ray_noise = re.compile(r"raylet|state-dump|\.cc:\d+|\(pid=|ray\.|Ray ")
    assert not [line for line in err.splitlines()[:-1] if ray_noise.search(line)], err[-3000:]
    ray_log = (out / "ray.log").read_text()
    assert "lerobot-drail-sweep (pid" in ray_log and "Connecting to existing Ray cluster" in ray_log
    assert "Raylet is terminated" in ray_log and "[state-dump]" in ray_log
    assert "has been marked dead" in ray_log  # the GCS's notice of the dead node

    # The node record: the killed run started on the second node, then resumed on the head
    # from the checkpoint it had at the kill (or a later one); the other ran once, on the head.
    first, second = nodes(killed)
    assert (first["attempt"], first["state"], first["node_ip"]) == (1, "new", NODE_IP)
    assert (second["attempt"], second["state"]) == (2, "resumable") and second["node_ip"] != NODE_IP
    assert first["node_id"] != second["node_id"] and second["checkpoint"] == at_kill
    assert second["hostname"] == socket.gethostname()
    (only,) = nodes(other)
    assert (only["attempt"], only["node_ip"], only["node_id"]) == (1, second["node_ip"], second["node_id"])
    log = (killed.parent / "seed1.log").read_text()
    assert "attempt 1/4 lost on 127.0.0.2" in log and f"attempt 2 on {second['hostname']}" in log
    assert "resumable: " in log and "--resume=true" in log

    # Both finished, identical to the last bit: the retry resumed exactly.
    assert run_state(killed) is RunState.FINISHED and run_state(other) is RunState.FINISHED
    assert ckpt.reproducible_metrics(killed / "metrics.jsonl") == ckpt.reproducible_metrics(
        other / "metrics.jsonl"
    )
    a, b = ckpt.last_checkpoint(killed), ckpt.last_checkpoint(other)
    assert a.name == b.name
    for part in ("pretrained_model", "reward_model"):
        wa, wb = (
            load_file(str(a / part / "model.safetensors")),
            load_file(str(b / part / "model.safetensors")),
        )
        assert wa.keys() == wb.keys() and all((wa[k] == wb[k]).all() for k in wa), part
    print(f"cluster sweep with a node killed: {elapsed:.0f} s")
