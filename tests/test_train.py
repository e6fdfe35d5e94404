"""The adversarial trainer: learning signal, exact resume, atomic checkpoints, bad input."""

import json
import shutil
import subprocess
import sys

import draccus
import pytest
import torch
from factories import parse_train_config
from safetensors.torch import load_file

from lerobot_drail.runs.checkpoint import reproducible_metrics
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import train

# A tiny DRAIL run on Maze: 3 iterations of 8 envs x 32 steps, a checkpoint after each.
TINY_ARGS = {
    "dataset.repo_id": "test/maze_expert",
    "total_env_steps": 3 * 8 * 32,
    "ppo.n_envs": 8,
    "ppo.n_steps": 32,
    "ppo.n_minibatches": 4,
    "ppo.n_epochs": 2,
    "reward_model.hidden_dims": "[32,32]",
    "reward_model.batch_size": 32,
    "save_every_env_steps": 8 * 32,
    "eval.n_episodes": 2,
    "eval.n_envs": 2,
    "eval.every_env_steps": 0,
    "progress": "false",
}


def tiny_config(dataset, output_dir, **overrides) -> TrainConfig:
    args = {**TINY_ARGS, "dataset.root": str(dataset), "output_dir": str(output_dir)}
    return parse_train_config("configs/maze/drail.yaml", args | overrides)


def policy_weights(checkpoint):
    return load_file(str(checkpoint / "pretrained_model" / "model.safetensors"))


def test_training_writes_lerobot_run_folder(maze_dataset, tmp_path):
    result = train(tiny_config(maze_dataset, tmp_path / "run"))
    ckpts = tmp_path / "run" / "checkpoints"
    assert sorted(p.name for p in ckpts.iterdir()) == ["000000256", "000000512", "000000768", "last"]
    assert (ckpts / "last").resolve() == result.checkpoint
    pretrained = result.checkpoint / "pretrained_model"
    for name in (
        "config.json",
        "model.safetensors",
        "train_config.json",
        "training_summary.json",
        "policy_preprocessor.json",
    ):
        assert (pretrained / name).exists(), name
    assert (result.checkpoint / "reward_model" / "model.safetensors").exists()
    summary = json.loads((pretrained / "training_summary.json").read_text())
    assert summary["task"] == "maze" and summary["method"] == "drail" and summary["env_steps"] == 768
    json.loads((pretrained / "train_config.json").read_text())  # JSON, as LeRobot writes it
    with draccus.config_type("json"):
        reloaded = draccus.parse(TrainConfig, config_path=str(pretrained / "train_config.json"), args=[])
    assert reloaded.reward_model.type == "drail" and reloaded.total_env_steps == 768
    metrics = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [m["env_steps"] for m in metrics] == [256, 512, 768, 768]
    assert {"disc_loss", "d_expert", "policy_loss", "env_steps_per_s", "train_success_rate"} <= set(
        metrics[0]
    )
    assert "eval_pc_success" in metrics[-1]
    eval_info = json.loads((result.checkpoint / "eval_info.json").read_text())
    assert eval_info["overall"]["n_episodes"] == 2
    assert not list(ckpts.glob(".tmp-*"))


# 8 envs x 256 steps: the first Maze episodes end (400-step horizon) in the second iteration,
# so the resumed third iteration's train_* metrics depend on the window saved with checkpoint 2.
LONG_ITERATIONS = {"ppo.n_steps": 256, "total_env_steps": 3 * 8 * 256, "save_every_env_steps": 8 * 256}


def interrupted_copy(run, dest):
    """A copy of `run` as if interrupted after its second iteration: checkpoint 3 gone, `last` at 2."""
    shutil.copytree(run, dest, symlinks=True)
    shutil.rmtree(dest / "checkpoints" / "000006144")
    (dest / "checkpoints" / "last").unlink()
    (dest / "checkpoints" / "last").symlink_to("000004096")
    return dest


def test_resume_continues_exactly(maze_dataset, tmp_path):
    full = train(tiny_config(maze_dataset, tmp_path / "full", **LONG_ITERATIONS))
    interrupted = interrupted_copy(tmp_path / "full", tmp_path / "interrupted")
    resumed = train(tiny_config(maze_dataset, interrupted, resume="true", **LONG_ITERATIONS))
    a, b = policy_weights(full.checkpoint), policy_weights(resumed.checkpoint)
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    ra = load_file(str(full.checkpoint / "reward_model" / "model.safetensors"))
    rb = load_file(str(resumed.checkpoint / "reward_model" / "model.safetensors"))
    assert all(torch.equal(ra[k], rb[k]) for k in ra)
    # The record too: every metric but the wall-clock ones, the train_* window included.
    expected = reproducible_metrics(tmp_path / "full" / "metrics.jsonl")
    assert [m["env_steps"] for m in expected] == [2048, 4096, 6144, 6144]
    assert expected[1]["train_episode_length"] is not None  # the window is not empty at the resume point
    assert reproducible_metrics(interrupted / "metrics.jsonl") == expected


def test_resume_without_the_reward_optimizer_state_starts_it_fresh_and_says_so(
    maze_dataset, tmp_path, caplog
):
    """A checkpoint carried to another machine without `training_state/reward_model/`
    (`scripts/sweep_state.py --max_checkpoint_mb`) resumes: the policy's optimizer and the loop
    continue, the reward model's Adam starts again, and the new provenance segment names it."""
    full = train(tiny_config(maze_dataset, tmp_path / "full", **LONG_ITERATIONS))
    carried = interrupted_copy(tmp_path / "full", tmp_path / "carried")
    shutil.rmtree(carried / "checkpoints" / "000004096" / "training_state" / "reward_model")
    with caplog.at_level("WARNING"):
        resumed = train(tiny_config(maze_dataset, carried, resume="true", **LONG_ITERATIONS))
    assert "holds no state for the reward_model optimizer: it starts fresh" in caplog.text
    assert resumed.checkpoint.name == "000006144"
    segments = json.loads((resumed.checkpoint / "pretrained_model" / "provenance.json").read_text())[
        "segments"
    ]
    assert [s["started_at"]["env_steps"] for s in segments] == [0, 4096]
    assert "fresh_optimizers" not in segments[0] and segments[1]["fresh_optimizers"] == ["reward_model"]
    # The reward model trained on from its saved weights with another optimizer state.
    ra = load_file(str(full.checkpoint / "reward_model" / "model.safetensors"))
    rb = load_file(str(resumed.checkpoint / "reward_model" / "model.safetensors"))
    assert not all(torch.equal(ra[k], rb[k]) for k in ra)
    assert (resumed.checkpoint / "training_state" / "reward_model" / "optimizer_state.safetensors").is_file()


def test_failed_checkpoint_write_keeps_last(maze_dataset, tmp_path, monkeypatch):
    from lerobot_drail.runs import checkpoint as ckpt

    calls = {"n": 0}
    original = ckpt._write_checkpoint

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt  # interrupted while writing the second checkpoint
        return original(*args, **kwargs)

    monkeypatch.setattr(ckpt, "_write_checkpoint", flaky)
    with pytest.raises(KeyboardInterrupt):
        train(tiny_config(maze_dataset, tmp_path / "run"))
    ckpts = tmp_path / "run" / "checkpoints"
    assert (ckpts / "last").resolve().name == "000000256"
    assert not list(ckpts.glob(".tmp-*"))
    assert (ckpts / "last" / "pretrained_model" / "model.safetensors").exists()


def test_existing_run_without_resume_and_resume_without_run(maze_dataset, tmp_path):
    (tmp_path / "run").mkdir()
    with pytest.raises(FileExistsError, match="--resume=true"):
        train(tiny_config(maze_dataset, tmp_path / "run"))
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(tiny_config(maze_dataset, tmp_path / "nothing", resume="true"))


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "lerobot_drail.scripts.train", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--task=nope"], "unknown task 'nope'"),
        (["--reward_model.type=nope"], "nope"),
        (["--bogus_field=1"], "unrecognized arguments"),
        (["--dataset.root=/nonexistent/dataset"], "no dataset at"),
        (["--env_options={bogus: 1}"], "unknown option(s) bogus for task maze"),
        (["--reward_model.learning_rate=-1"], "reward_model.learning_rate must be positive, got -1.0"),
    ],
)
def test_cli_bad_input(tmp_path, args, message):
    out = tmp_path / "run"
    proc = run_cli("--config_path=configs/maze/drail.yaml", f"--output_dir={out}", *args)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_cli_dataset_of_wrong_dims(tmp_path):
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "ds4"
    features = {
        "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("test/maze4", fps=100, features=features, root=root, use_videos=False)
    for k in range(5):
        last = np.array([k == 4])
        ds.add_frame(
            {
                "observation.state": np.zeros(4, np.float32),
                "action": np.zeros(2, np.float32),
                "next.reward": np.zeros(1, np.float32),
                "next.done": last,
                "next.success": last,
                "task": "t",
            }
        )
    ds.save_episode()
    ds.finalize()
    proc = run_cli(
        "--config_path=configs/maze/drail.yaml", f"--output_dir={tmp_path / 'run'}", f"--dataset.root={root}"
    )
    assert proc.returncode == 2
    assert "dim 4 where the env gives 6" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()


def test_compiled_ppo_loss_matches_eager():
    from factories import random_ppo

    from lerobot_drail.training.config import PPOHyperparameters
    from lerobot_drail.training.ppo import ppo_loss

    torch.manual_seed(0)
    policy, hp = random_ppo(), PPOHyperparameters()
    args = (
        torch.randn(128, 6),
        torch.randn(128, 2),
        torch.randn(128),
        torch.randn(128),
        torch.randn(128),
        torch.randn(128),
    )
    eager, _ = ppo_loss(policy, *args, hp)
    compiled, _ = torch.compile(ppo_loss, dynamic=False)(policy, *args, hp)
    assert compiled.item() == pytest.approx(eager.item(), rel=1e-5, abs=1e-6)


def test_env_options_reach_training_summary_and_evaluation(maze_dataset, tmp_path, capsys):
    from lerobot_drail.scripts import eval as eval_cmd

    run = tmp_path / "run"
    cfg = tiny_config(maze_dataset, run, total_env_steps=8 * 32, env_options="{coverage: 0.5}")
    train(cfg)
    last = run / "checkpoints" / "last"
    summary = json.loads((last / "pretrained_model" / "training_summary.json").read_text())
    assert summary["env_options"] == {"coverage": 0.5}

    out_dir = tmp_path / "eval"
    eval_cmd.main([f"--policy.path={last}", "--n_episodes=2", "--n_envs=2", f"--output_dir={out_dir}"])
    assert "options {'coverage': 0.5}" in capsys.readouterr().out
    settings = json.loads((out_dir / "eval_info.json").read_text())["eval_settings"]
    assert settings["options"] == {"coverage": 0.5}
    eval_cmd.main(
        [
            f"--policy.path={last}",
            "--n_episodes=2",
            "--n_envs=2",
            f"--output_dir={out_dir}",
            "--options={coverage: 1.0}",
        ]
    )
    settings = json.loads((out_dir / "eval_info.json").read_text())["eval_settings"]
    assert settings["options"] == {"coverage": 1.0}


def test_missing_dataset_names_the_setting_and_the_command(tmp_path):
    from lerobot_drail.data.load import DatasetError
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.config import DatasetSettings
    from lerobot_drail.training.run import load_expert

    root = tmp_path / "nope"
    cfg = TrainConfig(task="maze", dataset=DatasetSettings(root=str(root), repo_id="me/maze_expert"))
    with pytest.raises(DatasetError) as error:
        load_expert(cfg, get_task("maze"), trim_at_success=False)
    assert "--dataset.root" in str(error.value)
    assert f"lerobot-drail-convert --task=maze --root={root} --repo_id=me/maze_expert" in str(error.value)


def test_budget_short_of_whole_iterations_says_what_it_trains(caplog):
    import logging

    from lerobot_drail.training.config import PPOHyperparameters
    from lerobot_drail.training.online import iterations_for

    hp = PPOHyperparameters(n_envs=32, n_steps=128)
    with caplog.at_level(logging.WARNING):
        assert iterations_for(1000, hp) == 1
    assert (
        "32 x 128 = 4096 env steps" in caplog.text and "training 4096 env steps (1 iteration)" in caplog.text
    )
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert iterations_for(3 * 4096, hp) == 3
    assert not caplog.text
