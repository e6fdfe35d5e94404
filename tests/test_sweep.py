"""`lerobot-drail-sweep` on a local Ray and `lerobot-drail-report`: a killed sweep resumes
without redoing finished runs, bad sweep files fail in one line, statistics by hand."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")

from lerobot_drail.io import locks  # noqa: E402
from lerobot_drail.runs import checkpoint as ckpt  # noqa: E402
from lerobot_drail.sweep import worker  # noqa: E402
from lerobot_drail.sweep.grid import RunState, run_progress, run_state  # noqa: E402
from lerobot_drail.sweep.report import collect_comparison, summarise  # noqa: E402
from lerobot_drail.sweep.stats import iqm, iqm_interval, mean_std, stratified_bootstrap_ci  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def in_repo(monkeypatch):
    """Sweeps find `configs/<task>/<method>.yaml` from the working directory."""
    monkeypatch.chdir(REPO)


def sweep_file(
    path: Path, dataset: Path, out: Path, drail_steps: int = 65536, methods: str = "bc, drail"
) -> Path:
    """Two tiny Maze runs: BC (one epoch) and DRAIL (a checkpoint every 1024 env steps)."""
    path.write_text(
        f"""output_dir: {out}
max_concurrent: 2
overrides: [--dataset.root={dataset}, --dataset.repo_id=test/maze_expert, --eval.n_episodes=2,
            --eval.n_envs=2, --ppo.n_envs=4, --ppo.n_steps=64, --ppo.n_epochs=2, --ppo.n_minibatches=4]
online_overrides: [--total_env_steps={drail_steps}, --save_every_env_steps=1024, --eval.every_env_steps=0]
offline_overrides: [--epochs=1]
grids:
  - tasks: [maze]
    methods: [{methods}]
    seeds: [1]
"""
    )
    return path


def training_processes(folder: Path) -> list[int]:
    """Pids of live processes whose command line names `folder`."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if f"--output_dir={folder}" in cmdline:
                pids.append(int(entry.name))
    return pids


def niceness(pid: int) -> int:
    """The scheduling niceness of process `pid` (field 19 of /proc/<pid>/stat)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return int(stat.rsplit(")", 1)[1].split()[16])


def test_killed_sweep_resumes_and_reports(maze_dataset, tmp_path, capsys):
    from lerobot_drail.scripts.report import main as report_main
    from lerobot_drail.scripts.sweep import main as sweep_main

    out = tmp_path / "sweep"
    config = sweep_file(tmp_path / "sweep.yaml", maze_dataset, out)
    bc, drail = out / "maze" / "bc" / "seed1", out / "maze" / "drail" / "seed1"
    log = open(tmp_path / "first.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "lerobot_drail.scripts.sweep", f"--config_path={config}"],
        cwd=REPO,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + 900
    try:
        while not (run_state(bc) is RunState.FINISHED and ckpt.last_checkpoint(drail) is not None):
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "the sweep made no progress"
            time.sleep(0.2)
        # The trainers run at the sweep's priority, not at the niceness Ray gives its workers.
        assert {niceness(pid) for pid in training_processes(drail)} == {os.nice(0)}
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the sweep, mid-run
        proc.wait()
    assert run_state(drail) is RunState.RESUMABLE, "DRAIL finished before the kill: raise its budget"
    assert locks.lock_path(out).exists()  # stale: the kernel released its flock with the sweep
    # Ray's processes share the sweep's fate, and the trainer dies with its Ray worker.
    deadline = time.monotonic() + 600
    while training_processes(drail):
        assert time.monotonic() < deadline, "a training process outlived the killed sweep"
        time.sleep(0.5)
    bc_eval = ckpt.last_checkpoint(bc) / "eval_info.json"
    bc_written = bc_eval.stat().st_mtime_ns
    bc_log = (out / "maze" / "bc" / "seed1.log").read_text()
    capsys.readouterr()
    sweep_main([f"--config_path={config}", "--dry_run=true"])  # the plan, with where each run stands
    plan = capsys.readouterr().out
    assert re.search(
        r"finished  maze/bc seed 1 \(1 of 1 epochs, last evaluation \d+\.\d % at epoch 1\): ", plan
    ), plan
    assert re.search(
        r"resumable maze/drail seed 1 \([\d,]+ of 65,536 env steps, (not evaluated yet|last evaluation)", plan
    ), plan

    import ray

    try:
        sweep_main([f"--config_path={config}"])
    finally:
        ray.shutdown()
    printed = capsys.readouterr().out
    assert "2 runs, 1 finished, 1 to resume, 0 to start" in printed
    assert "[2/2] finished maze/drail seed 1" in printed and "ETA" not in printed.splitlines()[-2]
    assert bc_eval.stat().st_mtime_ns == bc_written  # not redone
    assert (out / "maze" / "bc" / "seed1.log").read_text() == bc_log
    drail_log = (out / "maze" / "drail" / "seed1.log").read_text()
    assert "resumable:" in drail_log and "--resume=true" in drail_log
    assert run_state(drail) is RunState.FINISHED

    report_main([str(out)])
    for name in ("report.md", "report.json", "report_curves_maze.png", "report_training_maze.png"):
        assert (out / name).is_file(), name
    text = (out / "report.md").read_text()
    assert "| maze | - | mean ± std |" in text and "DRAIL" in text and "61.6 ± 4.0" in text  # paper's BC
    assert "(n=1)" in text and "(no std)" in text  # one seed per cell
    assert "| maze | - | DRAIL | " in text.split("Provenance:")[1]  # the runs' commits, machines, datasets
    assert "| maze | - | DRAIL | 1 | " in text.split("Training signals at")[1]  # DRAIL's, not BC's
    assert "| maze | - | BC |" not in text.split("Training signals at")[1]
    assert "untrained" not in text  # evaluated only when asked

    report_main([str(out), f"--out={tmp_path / 'with_untrained'}", "--untrained=true"])
    data = json.loads((tmp_path / "with_untrained.json").read_text())
    untrained = [r for r in data["runs"] if r["method"] == "untrained"]
    # One evaluation for the seed, with the DRAIL run's protocol (2 episodes: 0, 50 or 100 %).
    assert [(r["task"], r["seed"]) for r in untrained] == [("maze", 1)]
    assert untrained[0]["final"] in (0.0, 50.0, 100.0)
    text = (tmp_path / "with_untrained.md").read_text()
    assert "| task | setting | | untrained | BC | DRAIL |" in text and "randomly initialised" in text


def test_sigterm_stops_a_sweep_and_its_trainers_and_a_second_sweep_is_refused(maze_dataset, tmp_path, capsys):
    from lerobot_drail.scripts.sweep import main as sweep_main

    out, log = tmp_path / "sweep", tmp_path / "sweep.log"
    config = sweep_file(tmp_path / "sweep.yaml", maze_dataset, out, methods="drail")
    drail = out / "maze" / "drail" / "seed1"
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "lerobot_drail.scripts.sweep", f"--config_path={config}"],
            cwd=REPO,
            stdout=f,
            stderr=subprocess.STDOUT,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),  # a background job
        )
    deadline = time.monotonic() + 900
    try:
        while ckpt.last_checkpoint(drail) is None:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the sweep made no progress"
            time.sleep(0.2)
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:  # a second sweep into the same folder
            sweep_main([f"--config_path={config}"])
        err = capsys.readouterr().err.splitlines()
        assert exc.value.code == 2 and len(err) == 1, err
        assert err[0].startswith(
            f"error: sweep folder {out} is being written by another process (pid {proc.pid})"
        )
        trainers = training_processes(drail)
        assert trainers
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=600)
    finally:
        proc.kill()
        proc.wait()
    text = log.read_text()
    assert proc.returncode == 143, text[-3000:]
    assert [line for line in text.splitlines() if line.startswith(("terminated", "error"))] == [
        f"terminated: sweep {out} stopped (its 1 running training run(s) stopped, each keeping its last "
        "checkpoint); run the same command again to resume it"
    ]
    assert "Traceback" not in text
    # A run the sweep cancelled as it stopped is neither retried nor reported as lost or failed.
    ray_log = (out / "ray.log").read_text()
    assert not any(word in t for t in (text, ray_log) for word in ("retrying", "FAILED")), text[-3000:]
    assert [json.loads(line)["attempt"] for line in worker.nodes_path(drail).read_text().splitlines()] == [1]
    assert not training_processes(drail)  # stopped before the sweep exited
    # The trainer got SIGTERM and stopped as on Ctrl-C, not killed in a write.
    trainer_log = (out / "maze" / "drail" / "seed1.log").read_text().splitlines()
    assert trainer_log[-1].startswith(f"terminated: {drail} keeps its checkpoint "), trainer_log[-5:]
    assert not [line for line in trainer_log if " lost" in line and line.startswith("# ")]
    assert run_state(drail) is RunState.RESUMABLE and not list((drail / "checkpoints").glob(".*"))
    assert not locks.lock_path(drail).exists() and not locks.lock_path(out).exists()

    sweep_main([f"--config_path={config}", "--dry_run=true"])  # the rerun's plan
    assert "1 runs, 0 finished, 1 to resume, 0 to start" in capsys.readouterr().out


def test_run_progress_reads_the_last_checkpoint(tmp_path):
    def checkpoint(run: Path, name: str, summary: dict, config: dict) -> None:
        pretrained = run / "checkpoints" / name / "pretrained_model"
        pretrained.mkdir(parents=True)
        (pretrained / "training_summary.json").write_text(json.dumps(summary))
        (pretrained / "train_config.json").write_text(json.dumps(config))
        link = run / "checkpoints" / "last"
        link.unlink(missing_ok=True)
        link.symlink_to(name)

    assert run_progress(tmp_path / "none") is None
    online = tmp_path / "fetch_pick"
    checkpoint(
        online, "000250000", {"task": "fetch_pick", "env_steps": 249856}, {"total_env_steps": 25_000_000}
    )
    assert run_progress(online) == "249,856 of 25M env steps, not evaluated yet"
    last_eval = {"env_steps": 14_991_360, "pc_success": 83.0, "avg_sum_reward": 0.83, "n_episodes": 100}
    summary = {"task": "fetch_pick", "env_steps": 15_740_928, "last_eval": last_eval}
    checkpoint(online, "015740928", summary, {"total_env_steps": 25_000_000})
    assert run_progress(online) == "15.74M of 25M env steps, last evaluation 83.0 % at 14.99M"
    walker = tmp_path / "walker"  # judged by its return
    summary = {
        "task": "walker",
        "env_steps": 2_000_000,
        "last_eval": {**last_eval, "avg_sum_reward": 2505.27},
    }
    checkpoint(walker, "002000000", summary, {"total_env_steps": 25_000_000})
    assert run_progress(walker).endswith("last evaluation return 2505.3 at 14.99M")
    offline = tmp_path / "bc"
    summary = {
        "task": "maze",
        "env_steps": 0,
        "steps": 4000,
        "epochs": 50,
        "last_eval": {"step": 4000, "pc_success": 75.0},
    }
    checkpoint(offline, "000004000", summary, {"epochs": 1000})
    assert run_progress(offline) == "50 of 1000 epochs, last evaluation 75.0 % at epoch 50"


def test_bad_sweep_files_fail_in_one_line(tmp_path, capsys):
    from lerobot_drail.scripts.sweep import main as sweep_main

    cases = {
        "unknown field": ("grids:\n  - {tasks: [maze], methods: [drail], seeds: [1], bogus: 3}\n", "bogus"),
        "empty grid": ("grids:\n  - {tasks: [maze], methods: [], seeds: [1]}\n", "empty"),
        "no grids": ("grids: []\n", "no grids"),
        "unknown axis field": (
            "grids:\n  - {tasks: [maze], methods: [drail], seeds: [1],"
            " axis: {field: reward_model.learning_rat, values: [1]}}\n",
            "learning_rat",
        ),
        "axis without values": (
            "grids:\n  - {tasks: [maze], methods: [drail], seeds: [1], axis: {field: seed}}\n",
            "no values",
        ),
    }
    for name, (text, words) in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.yaml"
        path.write_text(f"output_dir: {tmp_path / 'out'}\n" + text)
        with pytest.raises(SystemExit) as exc:
            sweep_main([f"--config_path={path}", "--dry_run=true"])
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2, name
        assert len(err) == 1 and err[0].startswith("error: ") and words in err[0], (name, err)
    assert not (tmp_path / "out").exists()


def test_axis_arguments(tmp_path, capsys):
    from lerobot_drail.scripts.sweep import main as sweep_main

    path = tmp_path / "lr.yaml"
    path.write_text(
        f"""output_dir: {tmp_path / "out"}
grids:
  - tasks: [maze]
    methods: [drail]
    seeds: [1]
    axis: {{field: policy.optimizer_lr, name: lr_multiple, scale: true, values: [0.2, 5]}}
  - tasks: [fetch_push]
    methods: [gail]
    seeds: [2]
    axis: {{field: env_options.noise, values: [1.25]}}
"""
    )
    sweep_main([f"--config_path={path}", "--dry_run=true"])
    lines = capsys.readouterr().out.splitlines()
    assert "3 runs, 0 finished, 0 to resume, 3 to start" in lines[0]
    assert "--policy.optimizer_lr=2e-05 " in lines[1] and "maze/drail/lr_multiple=0.2/seed1" in lines[1]
    assert "--policy.optimizer_lr=0.0005 " in lines[2]
    assert '--env_options={"noise": 1.25} ' in lines[3] and "fetch_push/gail/noise=1.25/seed2" in lines[3]


def test_statistics_by_hand():
    assert iqm([4, 1, 3, 2]) == 2.5  # drop 1 and 4
    assert iqm([0, 1, 2, 3, 4, 5, 6, 100]) == 3.5  # drop 0, 1 and 6, 100
    assert iqm([5, 1, 3]) == 3.0  # fewer than 4: the mean
    mean, std = mean_std([1.0, 2.0, 4.0])
    # mean 7/3; squared deviations 16/9 + 1/9 + 25/9 = 42/9, over n - 1 = 2: 7/3
    assert math.isclose(mean, 2.333, abs_tol=5e-4) and math.isclose(std, 1.528, abs_tol=5e-4)
    assert math.isclose(std, math.sqrt(7 / 3))
    assert mean_std([7.0]) == (7.0, None)  # one seed: no std
    # Below 5 runs the interval is the range of the values (and says so), from 5 a bootstrap CI.
    small = iqm_interval([[1.0, 2.0, 4.0]])
    assert (small.low, small.high, small.method) == (1.0, 4.0, "range")
    assert math.isclose(small.point, 7 / 3)  # fewer than 4 values: the IQM is the mean
    five = iqm_interval([[10, 20, 30, 40, 50]], reps=2000, seed=1)
    assert five.method == "bootstrap" and five.point == 30.0 and 10 <= five.low < 30 < five.high <= 50
    # Stratified: the smallest stratum decides.
    assert iqm_interval([[1, 2, 3, 4, 5], [1, 2, 3]]).method == "range"
    # Mean of two seeds {0, 1}: resamples give 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4, so
    # the 2.5th and 97.5th percentiles are 0 and 1.
    assert stratified_bootstrap_ci([[0.0, 1.0]], np.mean, reps=4000) == (0.5, 0.0, 1.0)
    # Stratified: each task keeps its own runs, so {0, 0} and {1, 1} always average 0.5 (an
    # unstratified resample of the four scores would not).
    assert stratified_bootstrap_ci([[0.0, 0.0], [1.0, 1.0]], np.mean, reps=500) == (0.5, 0.5, 0.5)
    point, low, high = stratified_bootstrap_ci([[10, 20, 30, 40, 50]], iqm, reps=2000, seed=1)
    assert point == 30.0 and 10 <= low < point < high <= 50


def test_report_reads_the_committed_comparison():
    summary = summarise(collect_comparison(REPO / "results" / "archive" / "maze_comparison.json"), reps=200)
    bc = next(c for c in summary["cells"] if c["method"] == "bc")
    assert bc["final_per_seed"] == {1: pytest.approx(57.0), 2: 64.0, 3: 64.0}
    # 57, 64, 64: squared deviations 98/3 over n - 1 = 2
    assert bc["mean"] == pytest.approx(185 / 3) and bc["std"] == pytest.approx(math.sqrt(49 / 3))
    assert bc["iqm"] == pytest.approx(185 / 3)  # 3 seeds: the IQM is the mean
    assert bc["iqm_interval"] == pytest.approx([57.0, 64.0]) and bc["interval_method"] == "range"
    assert bc["provenance"] is None and bc["mixed"] == []  # not run folders
    assert bc["paper"] == [61.6, 3.98]
    assert {c["method"] for c in summary["cells"]} == {
        "untrained",
        "bc",
        "diffusion_mlp",
        "gail",
        "gail_gp",
        "wail",
        "diffail",
        "drail",
    }
    untrained = next(c for c in summary["cells"] if c["method"] == "untrained")
    assert untrained["final_per_seed"] == {1: 6.0, 2: 12.0, 3: 17.0}  # its untrained_per_seed


def test_summary_of_an_axis_study_by_hand():
    from lerobot_drail.sweep.report import RunResult, markdown

    def run(task: str, seed: int, final: float | None, value: float = 0.25) -> RunResult:
        return RunResult(
            task, "drail", seed, "coverage" if task == "maze" else "noise", value, "success", final
        )

    results = [run("maze", 1, 80.0), run("maze", 2, 90.0), run("maze", 3, None)]
    results += [run("fetch_push", 1, 20.0, 0.25), run("fetch_push", 2, 40.0, 0.25)]
    summary = summarise(results, reps=300)
    maze = next(c for c in summary["cells"] if c["task"] == "maze")
    assert (maze["n_runs"], maze["n_finished"], maze["mean"]) == (3, 2, 85.0)
    assert maze["std"] == pytest.approx(math.sqrt(50))  # (25 + 25) / (2 - 1)
    assert maze["paper"] == [91.00, 3.24]  # the paper's DRAIL at 25 % coverage
    fetch = next(c for c in summary["cells"] if c["task"] == "fetch_push")
    assert fetch["paper"] is None  # the paper has no FetchPush at noise 0.25
    # Different axes: no aggregate across these two tasks.
    assert summary["aggregate"] == []
    text = markdown(summary, "synthetic", [])
    assert "| maze | coverage=0.25 | mean ± std | 85.0 ± 7.1 (n=2 of 3) |" in text
    assert "| | | IQM [95 % CI] (range if n < 5) | 85.0 (range 80.0 to 90.0) |" in text
    assert "| | | paper | 91.0 ± 3.2 |" in text and "seed 3: unfinished" in text
    assert "sample standard deviation (ddof=1)" in text and "95 % percentile-bootstrap" in text
    assert "Provenance" not in text  # no run folders


def sweep_run(sweep: Path, seed: int, final: float, provenance: dict | None) -> Path:
    """A finished run folder of a sweep, by hand: `maze/drail/seed<k>` with its final evaluation."""
    import factories

    run = sweep / "maze" / "drail" / f"seed{seed}"
    factories.make_run_checkpoint(run, seed=seed, provenance=provenance)
    overall = {"pc_success": final, "avg_sum_reward": 0.0, "n_episodes": 10}
    (run / "checkpoints" / "last" / "eval_info.json").write_text(json.dumps({"overall": overall}))
    return run


def test_report_says_where_an_unfinished_run_stands(tmp_path):
    import factories

    from lerobot_drail.sweep.report import collect_sweep, markdown

    sweep = tmp_path / "sweep"
    sweep_run(sweep, 1, 80.0, None)
    factories.make_run_checkpoint(sweep / "maze" / "drail" / "seed2", seed=2)  # no evaluation yet
    summary = summarise(collect_sweep(sweep), reps=100)
    (cell,) = summary["cells"]
    assert cell["n_finished"] == 1
    assert cell["progress_per_seed"] == {2: "1,000 env steps, not evaluated yet"}
    line = "- maze - DRAIL: seed 1: 80.0, seed 2: unfinished (1,000 env steps, not evaluated yet)"
    assert line in markdown(summary, str(sweep), []).splitlines()
    # The same from the report's JSON, whose keys are strings.
    assert line in markdown(json.loads(json.dumps(summary)), str(sweep), []).splitlines()


def test_report_marks_cells_that_mix_commits(tmp_path):
    import factories

    from lerobot_drail.sweep.report import collect_sweep, markdown

    sweep = tmp_path / "sweep"
    first, second = "1" * 40, "2" * 40
    sweep_run(sweep, 1, 80.0, factories.provenance_record((first,), cpu="CPU A"))
    sweep_run(sweep, 2, 90.0, factories.provenance_record((first, second), cpu="CPU B"))  # resumed
    sweep_run(sweep, 3, 70.0, None)  # trained before provenance was recorded
    summary = summarise(collect_sweep(sweep), reps=100)
    (cell,) = summary["cells"]
    assert cell["provenance"] == {
        "commits": {"1" * 10: 2, "2" * 10: 1, "unknown": 1},
        "machines": {"CPU A": 1, "CPU B": 1, "unknown": 1},
        "datasets": {"d" * 12: 2, "unknown": 1},
    }
    assert cell["mixed"] == ["commits"]
    text = markdown(summary, str(sweep), [])
    assert "| maze | - | mean ± std | 80.0 ± 10.0 (n=3) † |" in text
    assert "† The runs of this cell mix source commits or datasets (see Provenance)." in text
    assert (
        f"| maze | - | DRAIL | {'1' * 10} (2), {'2' * 10} (1), unknown (1) † | CPU A (1), CPU B (1), unknown (1) | "
        f"{'d' * 12} (2), unknown (1) |"
    ) in text

    # Same commit, another dataset: marked too; one commit and one dataset everywhere: not marked.
    other = tmp_path / "other"
    sweep_run(other, 1, 80.0, factories.provenance_record((first,), dataset_sha256="e" * 64))
    sweep_run(other, 2, 90.0, factories.provenance_record((first,)))
    (cell,) = summarise(collect_sweep(other), reps=100)["cells"]
    assert cell["mixed"] == ["datasets"]
    same = tmp_path / "same"
    sweep_run(same, 1, 80.0, factories.provenance_record((first,), cpu="CPU A"))
    sweep_run(same, 2, 90.0, factories.provenance_record((first,), cpu="CPU B"))
    summary = summarise(collect_sweep(same), reps=100)
    assert summary["cells"][0]["mixed"] == []
    assert "†" not in markdown(summary, "same", [])


def test_report_shows_the_training_signals_of_online_runs(tmp_path):
    from lerobot_drail.sweep.report import write_report

    sweep = tmp_path / "sweep"
    for seed, d_agent in ((1, 0.2), (2, 0.4)):
        run = sweep_run(sweep, seed, 80.0, None)
        records = [
            {"env_steps": 500, "iteration": 1, "lr": 1e-4, "d_expert": 0.6, "d_agent": 0.5,
             "reward_mean": -0.5, "train_success_rate": 0.1, "action_std": 1.0},
            {"env_steps": 500, "iteration": 1, "eval_pc_success": 10.0},  # an evaluation: not a signal
            {"env_steps": 1000, "iteration": 2, "lr": 1e-4, "d_expert": 0.8, "d_agent": d_agent,
             "reward_mean": -0.25, "train_success_rate": 0.5, "action_std": 0.5},
        ]  # fmt: skip
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    written = write_report(sweep, tmp_path / "out" / "report", reps=100)
    assert (tmp_path / "out" / "report_training_maze.png") in written
    text = (tmp_path / "out" / "report.md").read_text()
    table = text.split("Training signals at each online run's last iteration")[1]
    assert "| maze | - | DRAIL | 1 | 1000 | 0.80 | 0.20 | -0.250 | 50 % | 0.50 | 9000 (100) |" in table
    assert "| maze | - | DRAIL | 2 | 1000 | 0.80 | 0.40 | -0.250 | 50 % | 0.50 | 9000 (100) |" in table
    data = json.loads((tmp_path / "out" / "report.json").read_text())
    assert data["runs"][0]["training"]["d_agent"] == 0.2 and data["runs"][0]["expert"]["n_episodes"] == 100

    # A run without iteration records (an offline run's metrics) has no signals, and no plot.
    quiet = tmp_path / "quiet"
    (sweep_run(quiet, 1, 80.0, None) / "metrics.jsonl").write_text(
        json.dumps({"epoch": 1, "loss": 0.5}) + "\n"
    )
    written = write_report(quiet, tmp_path / "quiet_out" / "report", reps=100)
    assert not any("_training_" in p.name for p in written)
    assert "Training signals" not in (tmp_path / "quiet_out" / "report.md").read_text()
