"""Faults the commands must survive: kill -9, Ctrl-C and SIGTERM of real training and conversion
processes, a run that diverges, a second writer, corrupt or foreign artefacts (one `error:` line,
exit 2, nothing changed on disk)."""

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file
from test_train import TINY_ARGS, tiny_config

from lerobot_drail.io import locks
from lerobot_drail.io.locks import BusyError
from lerobot_drail.runs.checkpoint import reproducible_metrics
from lerobot_drail.runs.divergence import DivergenceError
from lerobot_drail.scripts import eval as eval_cmd
from lerobot_drail.scripts import train as train_cmd
from lerobot_drail.training.offline import train_offline
from lerobot_drail.training.online import train

REPO = Path(__file__).resolve().parents[1]
# Five iterations of 8 envs x 256 steps, a checkpoint after each: Maze episodes (horizon 400)
# end in iterations 2 and 4, so the window of recent episodes matters after a resume at 2.
KILL_RUN = {"ppo.n_steps": 256, "total_env_steps": 5 * 8 * 256, "save_every_env_steps": 8 * 256}


def cli_args(cfg_overrides: dict, dataset: Path, out: Path) -> list[str]:
    """The `lerobot-drail-train` arguments of `tiny_config(dataset, out, **cfg_overrides)`."""
    args = {**TINY_ARGS, "dataset.root": str(dataset), "output_dir": str(out), **cfg_overrides}
    return ["--config_path=configs/maze/drail.yaml", *(f"--{k}={v}" for k, v in args.items())]


def start_command(module: str, args: list[str], log: Path, sigint=signal.SIG_DFL) -> subprocess.Popen:
    """`lerobot-drail-<module>` in a real child process that runs this worktree's code, with
    SIGINT handled as in a terminal, or with `sigint=signal.SIG_IGN` ignored as a non-interactive
    shell's background job inherits it (Python then never raises KeyboardInterrupt)."""
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    with open(log, "w") as f:
        return subprocess.Popen(
            [sys.executable, "-m", f"lerobot_drail.scripts.{module}", *args],
            cwd=REPO,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
            preexec_fn=lambda: signal.signal(signal.SIGINT, sigint),
        )


def start_training(args: list[str], log: Path, sigint=signal.SIG_DFL) -> subprocess.Popen:
    return start_command("train", args, log, sigint)


def stop_lines(log: Path) -> list[str]:
    """The lines a command printed about how it stopped."""
    return [
        line
        for line in log.read_text().splitlines()
        if line.startswith(("interrupted", "terminated", "error"))
    ]


def wait_for(condition, proc: subprocess.Popen, log: Path, timeout: float = 900.0) -> None:
    """Wait for `condition()` while `proc` runs (generous: a loaded machine is tens of times slower)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert proc.poll() is None, f"training exited early ({proc.returncode}):\n{log.read_text()[-3000:]}"
        assert time.monotonic() < deadline, f"timed out:\n{log.read_text()[-3000:]}"
        time.sleep(0.005)


def last_steps(run: Path) -> int:
    last = run / "checkpoints" / "last"
    return int(last.resolve().name) if last.exists() else 0


def test_child_processes_run_this_worktree():
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import importlib.util; print(importlib.util.find_spec('lerobot_drail').origin)",
        ],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(out.stdout.strip()).resolve().is_relative_to(REPO)


@pytest.fixture(scope="module")
def uninterrupted(maze_dataset, tmp_path_factory) -> Path:
    """The run folder of `KILL_RUN`, trained without interruption."""
    run = tmp_path_factory.mktemp("uninterrupted") / "run"
    train(tiny_config(maze_dataset, run, **KILL_RUN))
    return run


def assert_same_run(resumed: Path, full: Path) -> None:
    """The final weights and the metrics but their wall-clock fields are those of `full`."""
    a, b = full / "checkpoints" / "last", resumed / "checkpoints" / "last"
    for part in ("pretrained_model", "reward_model"):
        wa, wb = (
            load_file(str(a / part / "model.safetensors")),
            load_file(str(b / part / "model.safetensors")),
        )
        assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa), part
    expected = reproducible_metrics(full / "metrics.jsonl")
    assert [m["env_steps"] for m in expected] == [2048, 4096, 6144, 8192, 10240, 10240]
    assert reproducible_metrics(resumed / "metrics.jsonl") == expected


def test_kill9_resume_matches_uninterrupted_run_and_stale_lock_does_not_block(
    maze_dataset, uninterrupted, tmp_path
):
    run, log = tmp_path / "killed", tmp_path / "killed.log"
    proc = start_training(cli_args(KILL_RUN, maze_dataset, run), log)
    try:
        wait_for(lambda: last_steps(run) >= 2 * 8 * 256, proc, log)
        # Stopped there, it holds the folder however fast the rest of its run would go; a
        # second writer is refused at once, fresh or resuming.
        proc.send_signal(signal.SIGSTOP)
        for resume in ("false", "true"):
            with pytest.raises(BusyError, match=f"being written by another process \\(pid {proc.pid}\\)"):
                train(tiny_config(maze_dataset, run, resume=resume, **KILL_RUN))
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert not any('"final": true' in line for line in (run / "metrics.jsonl").read_text().splitlines())
    assert locks.lock_path(run).exists()  # stale: its holder was killed, its flock went with it

    train(tiny_config(maze_dataset, run, resume="true", **KILL_RUN))
    assert_same_run(run, uninterrupted)
    assert not locks.lock_path(run).exists()  # released (and removed) on a clean exit
    assert not list((run / "checkpoints").glob(".*"))


def test_sigterm_stops_training_in_one_line_and_resume_matches_uninterrupted_run(
    maze_dataset, uninterrupted, tmp_path
):
    run, log = tmp_path / "run", tmp_path / "run.log"
    # Started as a non-interactive shell's background job: SIGINT ignored, SIGTERM its stop signal.
    proc = start_training(cli_args(KILL_RUN, maze_dataset, run), log, sigint=signal.SIG_IGN)
    try:
        wait_for(lambda: last_steps(run) >= 2 * 8 * 256, proc, log)
        proc.send_signal(signal.SIGTERM)  # mid-iteration or inside the next checkpoint write
        proc.wait(timeout=600)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 143, log.read_text()[-3000:]
    kept = (run / "checkpoints" / "last").resolve().name
    assert stop_lines(log) == [
        f"terminated: {run} keeps its checkpoint {kept}; run the same command with --resume=true "
        "to continue from there"
    ]
    assert "Traceback" not in log.read_text()
    assert not list((run / "checkpoints").glob(".*")) and not locks.lock_path(run).exists()

    train(tiny_config(maze_dataset, run, resume="true", **KILL_RUN))
    assert_same_run(run, uninterrupted)


def test_ctrl_c_before_first_checkpoint_says_how_to_continue_and_resume_restarts(maze_dataset, tmp_path):
    run, log = tmp_path / "run", tmp_path / "run.log"
    steps = 10 * 8 * 32
    overrides = {"total_env_steps": steps, "save_every_env_steps": 10 * steps}  # only the final checkpoint
    proc = start_training(cli_args(overrides, maze_dataset, run), log)
    try:
        wait_for(lambda: (run / "metrics.jsonl").exists(), proc, log)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=600)
    finally:
        proc.kill()
    stderr = [line for line in log.read_text().splitlines() if line.startswith(("interrupted", "error"))]
    assert proc.returncode == 130, log.read_text()[-3000:]
    assert stderr == [
        f"interrupted: {run} has no checkpoint yet; run the same command with --resume=true to start it again"
    ]
    assert "Traceback" not in log.read_text()
    assert not (run / "checkpoints").exists()

    train(tiny_config(maze_dataset, run, resume="true", **overrides))
    steps_logged = [m["env_steps"] for m in reproducible_metrics(run / "metrics.jsonl")]
    assert steps_logged == [*range(256, steps + 1, 256), steps]  # the interrupted lines are gone


# --- divergence ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def garbage_actions_dataset(maze_dataset, tmp_path_factory) -> Path:
    """The Maze expert dataset with every action 1e38: the discriminator's loss overflows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = tmp_path_factory.mktemp("garbage") / "maze_expert"
    shutil.copytree(maze_dataset, root)
    for path in (root / "data").rglob("*.parquet"):
        table = pq.read_table(path)
        index = table.schema.get_field_index("action")
        actions = [[1e38] * len(a) for a in table.column("action").to_pylist()]
        pq.write_table(
            table.set_column(index, "action", pa.array(actions, table.schema.field(index).type)), path
        )
    return root


def test_diverged_run_stops_in_one_line_and_keeps_its_last_checkpoint(
    base_run, garbage_actions_dataset, tmp_path, capsys
):
    run = tmp_path / "run"
    shutil.copytree(base_run, run, symlinks=True)
    before = snapshot(run / "checkpoints")
    args = [*cli_args({}, garbage_actions_dataset, run), "--resume=true"]
    line = expect_one_error(train_cmd.main, args, capsys, code=3)
    assert line.startswith(
        "error: training diverged in iteration 3 (env_steps 768): the discriminator update left non-finite "
        "disc_loss (nan)"
    ), line
    assert line.endswith(
        f"reward model gradients and weights; nothing of it was saved, {run} keeps its checkpoint 000000512"
    )
    assert snapshot(run / "checkpoints") == before  # nothing written, the last good checkpoint untouched
    assert [m["env_steps"] for m in reproducible_metrics(run / "metrics.jsonl")] == [256, 512]
    assert not locks.lock_path(run).exists()


DIVERGENCES = {
    # name: (overrides of the tiny run, what the error names)
    "PPO update (fused)": ({"policy.optimizer_lr": 1e39}, "the PPO update left non-finite policy_loss (nan)"),
    "PPO update (autograd)": (
        {"policy.optimizer_lr": 1e39, "ppo.fused_update": "false"},
        "the PPO update left non-finite policy_loss (nan)",
    ),
    "discriminator update": (
        {"reward_model.learning_rate": 1e39},
        "the discriminator update left non-finite disc_loss (nan)",
    ),
    "relabelled rewards": ({"reward_model.reward_offset": 1e39}, "the relabelled rewards are not finite"),
}


@pytest.mark.parametrize("case", list(DIVERGENCES))
def test_divergence_names_the_quantity_and_the_step(case, maze_dataset, tmp_path):
    overrides, names = DIVERGENCES[case]
    with pytest.raises(DivergenceError) as exc:
        train(tiny_config(maze_dataset, tmp_path / "run", **overrides))
    assert str(exc.value).startswith(f"training diverged in iteration 1 (env_steps 256): {names}"), exc.value
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_offline_divergence_names_the_epoch(maze_dataset, tmp_path):
    from factories import parse_train_config

    args = {"dataset.root": str(maze_dataset), "dataset.repo_id": "test/maze_expert", "epochs": 2}
    args |= {"output_dir": str(tmp_path / "run"), "policy.optimizer_lr": 1e39, "progress": "false"}
    with pytest.raises(
        DivergenceError, match=r"in epoch 1 \(step \d+\): the epoch's updates left non-finite loss"
    ):
        train_offline(parse_train_config("configs/maze/bc.yaml", args))
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_init_from_non_finite_weights_is_refused(base_run, maze_dataset, tmp_path):
    source = tmp_path / "source"
    shutil.copytree(base_run / CK, source)
    _edit_weights(source / "pretrained_model" / "model.safetensors")
    with pytest.raises(ValueError, match="its policy weights are not finite"):
        train(tiny_config(maze_dataset, tmp_path / "run", init_from=str(source)))
    assert not (tmp_path / "run").exists()


def test_checkpoint_save_refuses_non_finite_tensors(tmp_path):
    import factories

    from lerobot_drail.runs.checkpoint import save_checkpoint

    policy = factories.random_ppo()
    with torch.no_grad():
        policy.log_std[0] = float("inf")
    with pytest.raises(
        DivergenceError, match="refusing to save checkpoint 000000256: non-finite values in policy log_std"
    ):
        save_checkpoint(tmp_path / "run", 256, policy, None, None, {}, {}, {}, {})
    assert not (tmp_path / "run").exists()


def test_final_checkpoint_appears_with_its_eval_info(maze_dataset, tmp_path, monkeypatch):
    from lerobot_drail.runs import checkpoint as ckpt

    original = ckpt.save_checkpoint
    seen = {}

    def save_then_die(run_dir, env_steps, *args, **kwargs):
        final = original(run_dir, env_steps, *args, **kwargs)
        seen[env_steps] = (final / "eval_info.json").exists()
        if env_steps == 768:
            raise KeyboardInterrupt  # killed right after the final checkpoint was renamed into place
        return final

    monkeypatch.setattr(ckpt, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt, match="keeps its checkpoint 000000768"):
        train(tiny_config(maze_dataset, tmp_path / "run"))
    assert seen == {256: False, 512: False, 768: True}
    info = json.loads((tmp_path / "run" / "checkpoints" / "last" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2


def test_metrics_rewrite_on_resume_is_atomic(maze_dataset, tmp_path, monkeypatch):
    run = tmp_path / "run"
    train(tiny_config(maze_dataset, run))
    (run / "checkpoints" / "last").unlink()
    (run / "checkpoints" / "last").symlink_to("000000512")
    before = (run / "metrics.jsonl").read_bytes()
    original = Path.write_text

    def disk_full(self, text, *args, **kwargs):
        original(self, text[: len(text) // 2], *args, **kwargs)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(OSError, match="No space left"):
        train(tiny_config(maze_dataset, run, resume="true"))
    assert (run / "metrics.jsonl").read_bytes() == before
    assert not [p.name for p in run.iterdir() if p.name.startswith(".metrics")]


def test_torn_last_metrics_line_is_dropped_on_resume(maze_dataset, tmp_path):
    run = tmp_path / "run"
    train(tiny_config(maze_dataset, run))
    (run / "checkpoints" / "last").unlink()
    (run / "checkpoints" / "last").symlink_to("000000512")
    with open(run / "metrics.jsonl", "a") as f:
        f.write('{"env_steps": 1024, "iteration": 4, "rew')  # an append cut short
    train(tiny_config(maze_dataset, run, resume="true"))
    assert [m["env_steps"] for m in reproducible_metrics(run / "metrics.jsonl")] == [256, 512, 768, 768]


# --- corrupt and foreign artefacts -------------------------------------------------------------


@pytest.fixture(scope="module")
def base_run(maze_dataset, tmp_path_factory) -> Path:
    """A finished tiny run whose `last` points back at its second checkpoint (000000512)."""
    run = tmp_path_factory.mktemp("corrupt") / "run"
    train(tiny_config(maze_dataset, run))
    (run / "checkpoints" / "last").unlink()
    (run / "checkpoints" / "last").symlink_to("000000512")
    return run


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


CK = "checkpoints/000000512"
CORRUPTIONS = {
    # name: (what to do to the run folder, the file the error must name, a phrase it must contain)
    "empty policy weights": (
        lambda r: (r / CK / "pretrained_model/model.safetensors").write_bytes(b""),
        f"{CK}/pretrained_model/model.safetensors",
        "is empty",
    ),
    "truncated policy weights": (
        lambda r: truncate(r / CK / "pretrained_model/model.safetensors"),
        f"{CK}/pretrained_model/model.safetensors",
        "is truncated",
    ),
    "truncated reward weights": (
        lambda r: truncate(r / CK / "reward_model/model.safetensors"),
        f"{CK}/reward_model/model.safetensors",
        "is truncated",
    ),
    "truncated optimizer state": (
        lambda r: truncate(r / CK / "training_state/policy/optimizer_state.safetensors"),
        f"{CK}/training_state/policy/optimizer_state.safetensors",
        "is truncated",
    ),
    "truncated rng state": (
        lambda r: truncate(r / CK / "training_state/rng_state.safetensors"),
        f"{CK}/training_state/rng_state.safetensors",
        "is truncated",
    ),
    "invalid config.json": (
        lambda r: (r / CK / "pretrained_model/config.json").write_text('{"type": "ppo",'),
        f"{CK}/pretrained_model/config.json",
        "is not valid JSON",
    ),
    "invalid train_config.json": (
        lambda r: (r / CK / "pretrained_model/train_config.json").write_text("{bad"),
        f"{CK}/pretrained_model/train_config.json",
        "is not valid JSON",
    ),
    "invalid training_summary.json": (
        lambda r: (r / CK / "pretrained_model/training_summary.json").write_text(""),
        f"{CK}/pretrained_model/training_summary.json",
        "is empty",
    ),
    "invalid processor json": (
        lambda r: (r / CK / "pretrained_model/policy_preprocessor.json").write_text("[1, 2"),
        f"{CK}/pretrained_model/policy_preprocessor.json",
        "is not valid JSON",
    ),
    "invalid reward config": (
        lambda r: (r / CK / "reward_model/config.json").write_text("nope"),
        f"{CK}/reward_model/config.json",
        "is not valid JSON",
    ),
    "invalid loop state": (
        lambda r: (r / CK / "training_state/loop_state.json").write_text('{"iteration": 2'),
        f"{CK}/training_state/loop_state.json",
        "is not valid JSON",
    ),
    "foreign loop state": (
        lambda r: (r / CK / "training_state/loop_state.json").write_text('{"epoch": 2}'),
        f"{CK}/training_state/loop_state.json",
        "lacks iteration",
    ),
    "invalid metrics line": (
        lambda r: (r / "metrics.jsonl").write_text("{oops}\n" + (r / "metrics.jsonl").read_text()),
        "metrics.jsonl: line 1",
        "is not valid JSON",
    ),
    "non-finite policy weights": (
        lambda r: _edit_weights(r / CK / "pretrained_model/model.safetensors"),
        f"{CK}/pretrained_model",
        "are not finite",
    ),
    "last points to a missing folder": (
        lambda r: shutil.rmtree(r / CK),
        "checkpoints/last points to 000000512, which does not exist",
        "checkpoints in",
    ),
    "checkpoint of another task": (
        lambda r: _edit_train_config(r, lambda c: c.update(task="sine")),
        f"{CK}/pretrained_model/train_config.json",
        "task: sine there, maze here",
    ),
    "checkpoint of another config": (
        lambda r: _edit_train_config(r, lambda c: c["reward_model"].update(hidden_dims=[64, 64])),
        f"{CK}/pretrained_model/train_config.json",
        "reward_model.hidden_dims: [64, 64] there, [32, 32] here",
    ),
    "policy weights of another architecture": (
        lambda r: _edit_json(r / CK / "pretrained_model/config.json", lambda c: c.update(hidden_dims=[16])),
        f"{CK}/pretrained_model",
        "its config.json",
    ),
}
EVAL_TOO = {
    "policy weights of another architecture",
    "empty policy weights",
    "truncated policy weights",
    "invalid config.json",
    "invalid train_config.json",
    "invalid training_summary.json",
    "invalid processor json",
    "last points to a missing folder",
}


def _edit_json(path: Path, edit) -> None:
    config = json.loads(path.read_text())
    edit(config)
    path.write_text(json.dumps(config))


def _edit_weights(path: Path) -> None:
    """One weight of a safetensors file set to NaN."""
    from safetensors.torch import save_file

    weights = load_file(str(path))
    name = sorted(weights)[0]
    weights[name].view(-1)[0] = float("nan")
    save_file(weights, str(path))


def _edit_train_config(run: Path, edit) -> None:
    _edit_json(run / CK / "pretrained_model" / "train_config.json", edit)


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under `folder` with its content hash (link targets for links)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink():
            out[rel] = "-> " + os.readlink(path)
        elif path.is_file():
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            out[rel] = "dir"
    return out


def expect_one_error(main, argv: list[str], capsys, code: int = 2) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert exc.value.code == code, err
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0]


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_corrupt_or_foreign_artefact_is_one_clean_error(case, base_run, maze_dataset, tmp_path, capsys):
    corrupt, names, phrase = CORRUPTIONS[case]
    run = tmp_path / "run"
    shutil.copytree(base_run, run, symlinks=True)
    corrupt(run)
    before = snapshot(tmp_path)

    line = expect_one_error(train_cmd.main, [*cli_args({}, maze_dataset, run), "--resume=true"], capsys)
    assert names in line and phrase in line, line
    if case in EVAL_TOO:
        policy = run / ("checkpoints/last" if "last" in case else CK)
        out = tmp_path / "eval_out"
        line = expect_one_error(
            eval_cmd.main, [f"--policy.path={policy}", "--n_episodes=1", f"--output_dir={out}"], capsys
        )
        assert names in line and phrase in line, line
    assert snapshot(tmp_path) == before


# --- one writer per dataset root and per repo; leftovers; hub names ------------------------------


def published_checkpoint(tmp_path: Path) -> Path:
    """A run checkpoint (random PPO weights) with an eval_info.json, ready to publish."""
    import factories

    run = tmp_path / "src_run"
    (run / "checkpoints").mkdir(parents=True)
    factories.make_run_checkpoint(run)
    info = {"overall": {"pc_success": 10.0, "avg_sum_reward": 0.1, "n_episodes": 2}, "eval_settings": {}}
    (run / "checkpoints" / "last" / "eval_info.json").write_text(json.dumps(info))
    return run / "checkpoints" / "last"


def push_args(checkpoint: Path, hub_dir: Path, repo_id: str = "me/maze_drail") -> list[str]:
    return [f"--checkpoint={checkpoint}", f"--repo_id={repo_id}", f"--hub_dir={hub_dir}"]


def test_second_converter_and_publisher_are_refused_at_once(tmp_path, capsys):
    from lerobot_drail.scripts import convert as convert_cmd
    from lerobot_drail.scripts import push as push_cmd

    root = tmp_path / "datasets" / "maze_expert"
    with locks.exclusive(root, "dataset root"):  # another process converting into it
        line = expect_one_error(convert_cmd.main, ["--task=maze", f"--root={root}", "--n_episodes=1"], capsys)
    assert f"dataset root {root} is being written by another process (pid {os.getpid()})" in line
    assert not root.parent.exists()

    checkpoint, hub_dir = published_checkpoint(tmp_path), tmp_path / "hub"
    with locks.exclusive(hub_dir / "me" / "maze_drail", "model repo"):
        line = expect_one_error(push_cmd.main, push_args(checkpoint, hub_dir), capsys)
    assert "model repo" in line and "being written by another process" in line
    assert not (hub_dir / "me" / "maze_drail").exists()


def test_killed_conversion_leaves_only_a_temporary_folder_that_the_next_run_removes(tmp_path, capsys):
    from lerobot_drail.scripts import convert as convert_cmd

    root, log = tmp_path / "maze_expert", tmp_path / "convert.log"
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    with open(log, "w") as f:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lerobot_drail.scripts.convert",
                "--task=maze",
                f"--root={root}",
                "--n_episodes=500",
            ],
            cwd=REPO,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
        )
    try:
        wait_for(lambda: any(tmp_path.glob(".maze_expert.tmp-*/meta")), proc, log)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert not root.exists() and list(tmp_path.glob(".maze_expert.tmp-*"))

    convert_cmd.main(["--task=maze", f"--root={root}", "--n_episodes=1"])
    assert (root / "meta" / "info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["convert.log", "maze_expert"]


def test_sigterm_of_a_conversion_leaves_the_dataset_root_as_it_was(maze_dataset, tmp_path):
    root, log = tmp_path / "maze_expert", tmp_path / "convert.log"
    shutil.copytree(maze_dataset, root)
    before = snapshot(root)
    args = ["--task=maze", f"--root={root}", "--n_episodes=500", "--overwrite=true"]
    proc = start_command("convert", args, log, sigint=signal.SIG_IGN)
    try:
        wait_for(lambda: any(tmp_path.glob(".maze_expert.tmp-*/meta")), proc, log)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=600)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 143, log.read_text()[-3000:]
    assert stop_lines(log) == [
        f"terminated: the dataset at {root} is unchanged (written only once complete); run the same command again"
    ]
    assert "Traceback" not in log.read_text()
    assert snapshot(root) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "convert.log",
        "maze_expert",
    ]  # no leftovers, no lock


def test_publication_interrupted_between_its_renames_is_put_back_then_replaced(tmp_path):
    from lerobot_drail.scripts import push as push_cmd

    checkpoint, hub_dir = published_checkpoint(tmp_path), tmp_path / "hub"
    push_cmd.main(push_args(checkpoint, hub_dir))
    repo = hub_dir / "me" / "maze_drail"
    card = (repo / "README.md").read_text()

    def interrupted_republication() -> None:
        # Killed after setting the old repo aside and before renaming the new one in, with a
        # staging folder half-written: the repo folder is missing.
        os.rename(repo, repo.with_name(".maze_drail.old-deadbeef"))
        repo.with_name(".maze_drail.tmp-x").mkdir()

    interrupted_republication()
    with locks.exclusive(repo, "model repo"):
        assert locks.clean_leftovers(repo)[0] == repo  # the old copy is put back first
    assert (repo / "README.md").read_text() == card
    assert sorted(p.name for p in repo.parent.iterdir()) == ["maze_drail"]

    interrupted_republication()
    push_cmd.main(push_args(checkpoint, hub_dir))  # the next publication repairs, then replaces
    assert (repo / "config.json").is_file() and (repo / "eval_info.json").is_file()
    assert sorted(p.name for p in repo.parent.iterdir()) == ["maze_drail"]


def test_repo_ids_never_resolve_onto_hub_namespaces_or_other_folders(tmp_path, capsys):
    from lerobot_drail.scripts import push as push_cmd

    checkpoint, hub_dir = published_checkpoint(tmp_path), tmp_path / "hub"
    datasets_of_me = hub_dir / "datasets" / "me" / "maze_expert"
    datasets_of_me.mkdir(parents=True)
    (datasets_of_me / "keep.txt").write_text("a dataset repo")
    for owner in ("datasets", "Datasets", "models", "spaces"):
        line = expect_one_error(push_cmd.main, push_args(checkpoint, hub_dir, f"{owner}/me"), capsys)
        assert "one of the hub's own namespaces" in line
    assert (datasets_of_me / "keep.txt").read_text() == "a dataset repo"
    assert sorted(p.name for p in (hub_dir / "datasets").iterdir()) == ["me"]

    not_a_repo = hub_dir / "me" / "notes"
    not_a_repo.mkdir(parents=True)
    (not_a_repo / "todo.txt").write_text("mine")
    line = expect_one_error(push_cmd.main, push_args(checkpoint, hub_dir, "me/notes"), capsys)
    assert f"{not_a_repo} exists and is not a published model repo" in line
    assert (not_a_repo / "todo.txt").read_text() == "mine"


def test_resume_config_check_ignores_fields_a_checkpoint_predates(maze_dataset, tmp_path):
    import draccus

    from lerobot_drail.runs.checkpoint import check_same_config

    cfg = tiny_config(maze_dataset, tmp_path / "run")
    saved = json.loads(json.dumps(draccus.encode(cfg)))
    path = tmp_path / "ck" / "pretrained_model" / "train_config.json"
    path.parent.mkdir(parents=True)
    del saved["env_options"]  # written before the field existed
    saved["total_env_steps"] = 10**6  # a longer budget: allowed
    path.write_text(json.dumps(saved))
    check_same_config(tmp_path / "ck", cfg)
    saved["reward_model"] = None  # an offline or env-reward run
    path.write_text(json.dumps(saved))
    with pytest.raises(ValueError, match=r"reward_model\.\w+: <unset> there"):
        check_same_config(tmp_path / "ck", cfg)


# --- a full disk: one error line naming the path, the previous output intact -------------------

FILE_SIZE_LIMIT = 16 << 10  # bytes: above the lock and metrics files, below weights and parquet files


def run_with_file_size_limit(module: str, args: list[str], limit: int = FILE_SIZE_LIMIT) -> tuple[int, str]:
    """`python -m lerobot_drail.scripts.<module> args` in a real child process whose files may
    not grow past `limit` bytes (RLIMIT_FSIZE), as on a full disk; SIGXFSZ is ignored, so an
    over-long write fails with EFBIG instead of killing the process. Returns (exit status, stderr)."""

    def limit_file_size() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, "-m", f"lerobot_drail.scripts.{module}", *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        preexec_fn=limit_file_size,
        timeout=900,
    )
    return proc.returncode, proc.stderr


def assert_one_no_space_error(code: int, stderr: str, path: Path) -> str:
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert code == 2 and len(errors) == 1 and "Traceback" not in stderr, stderr[-3000:]
    assert str(path) in errors[0] and "file too large" in errors[0], errors[0]
    return errors[0]


def test_a_full_disk_during_a_checkpoint_keeps_the_previous_one(base_run, maze_dataset, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(base_run, run, symlinks=True)
    before = snapshot(run / CK)
    code, stderr = run_with_file_size_limit("train", [*cli_args({}, maze_dataset, run), "--resume=true"])
    line = assert_one_no_space_error(code, stderr, run / "checkpoints" / "000000768")
    assert "keeps its checkpoint 000000512" in line and "--resume=true" in line, line
    assert os.readlink(run / "checkpoints" / "last") == "000000512"
    assert snapshot(run / CK) == before and not list((run / "checkpoints").glob(".tmp-*"))
    train(tiny_config(maze_dataset, run, resume="true"))  # once there is space, it continues from there
    assert os.readlink(run / "checkpoints" / "last") == "000000768"


def test_a_full_disk_during_a_conversion_keeps_the_previous_dataset(tmp_path):
    from test_convert_original import original_dict

    from lerobot_drail.data.load import load_expert_transitions

    source, root = tmp_path / "maze.pt", tmp_path / "datasets" / "maze"
    torch.save(original_dict(), source)
    args = ["--task=maze", f"--source={source}", f"--root={root}"]
    assert run_with_file_size_limit("convert", args, limit=1 << 30)[0] == 0
    before = load_expert_transitions(root, trim_at_success=False)
    files = snapshot(root)
    torch.save(original_dict(seed=1), source)
    code, stderr = run_with_file_size_limit("convert", [*args, "--overwrite=true"])
    line = assert_one_no_space_error(code, stderr, root)
    assert f"the dataset at {root} is unchanged" in line, line
    assert snapshot(root) == files and sorted(p.name for p in root.parent.iterdir()) == ["maze"]
    assert torch.equal(load_expert_transitions(root, trim_at_success=False).obs, before.obs)


def test_a_full_disk_during_a_publication_keeps_the_previous_repo(tmp_path):
    from lerobot_drail.runs.checkpoint import resolve_checkpoint

    checkpoint, hub_dir = published_checkpoint(tmp_path), tmp_path / "hub"
    repo = hub_dir / "me" / "maze_drail"
    code, stderr = run_with_file_size_limit("push", push_args(checkpoint, hub_dir), limit=1 << 30)
    assert code == 0, stderr
    before = snapshot(repo)
    code, stderr = run_with_file_size_limit("push", push_args(checkpoint, hub_dir))
    line = assert_one_no_space_error(code, stderr, repo)
    assert f"the repo at {repo} is unchanged" in line, line
    assert snapshot(repo) == before and sorted(p.name for p in repo.parent.iterdir()) == ["maze_drail"]
    resolve_checkpoint(repo)  # still a complete, loadable repo


def test_no_space_is_recognised_from_a_real_full_device(tmp_path):
    from lerobot_drail.io.files import NoSpaceError, no_space_reason, reporting_full_disk

    with (
        pytest.raises(
            NoSpaceError, match="cannot write /dev/full: no space left on device .*; nothing changed"
        ),
        reporting_full_disk("/dev/full", "nothing changed"),
        open("/dev/full", "w") as f,
    ):
        f.write("x" * 100_000)
        f.flush()
    assert no_space_reason(OSError(5, "Input/output error")) is None


# --- fuzzed inputs -------------------------------------------------------------------------------


def test_fuzzed_inputs_are_converted_or_refused_cleanly(tmp_path):
    """20 seeded mutations of a valid original file through `lerobot-drail-convert --source` and
    20 of a valid dataset through `lerobot-drail-train` (two whole runs, the rest its pre-flight),
    each in a child process with 1 GiB more address space than it starts with: every one is
    converted or loaded correctly or refused with one error line (scripts/bench/fuzz_inputs.py;
    the 1000 + 1000 campaign is results/fuzz_inputs/README.md)."""
    out = tmp_path / "README.md"
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    args = [
        "--cases=20",
        "--seed=0",
        "--timeout-s=600",
        "--full-train-every=10",
        f"--work={tmp_path / 'work'}",
    ]
    proc = subprocess.run(
        [sys.executable, "scripts/bench/fuzz_inputs.py", *args, f"--out={out}"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=3600,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    report = out.read_text()
    assert "| pt | 20 |" in report and "| dataset | 20 |" in report and "**Violations: 0.**" in report, report
