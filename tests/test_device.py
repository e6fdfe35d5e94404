"""The trainer's device option (`--policy.device`): cpu by default and bit for bit unchanged when
given explicitly, one clear error for a device the machine lacks, everything of the online loop
on the configured device, and checkpoints of a GPU run loadable and resumable on the CPU. The
CUDA runs at the end need a GPU and are skipped without one."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from factories import parse_train_config
from safetensors.torch import load_file
from test_train import TINY_ARGS  # a tiny DRAIL run on Maze, a checkpoint after each iteration

from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.runs.checkpoint import load_policy, reproducible_metrics
from lerobot_drail.tasks import get_task
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import OnlineLoop, train
from lerobot_drail.training.run import resolve_device

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def tiny(dataset: Path, output_dir: Path, **overrides: str) -> TrainConfig:
    args = {**TINY_ARGS, "dataset.root": str(dataset), "output_dir": str(output_dir)}
    return parse_train_config("configs/maze/drail.yaml", args | overrides)


def checkpoint_files(checkpoint: Path) -> dict[str, dict[str, torch.Tensor]]:
    """Every safetensors file of a checkpoint (weights, optimizers, RNG, loop tensors)."""
    return {
        str(f.relative_to(checkpoint)): load_file(str(f)) for f in sorted(checkpoint.rglob("*.safetensors"))
    }


def assert_same_checkpoint(a: Path, b: Path) -> None:
    files_a, files_b = checkpoint_files(a), checkpoint_files(b)
    assert files_a.keys() == files_b.keys()
    for name, tensors in files_a.items():
        assert tensors.keys() == files_b[name].keys(), name
        for key, value in tensors.items():
            assert torch.equal(value, files_b[name][key]), f"{name}: {key}"


def test_the_default_device_is_the_cpu_and_the_reward_model_follows_the_policy():
    cfg = TrainConfig()
    assert cfg.policy.device == "cpu" and cfg.reward_model.device is None
    assert resolve_device(cfg) == torch.device("cpu")
    assert cfg.reward_model.device == "cpu"


def test_explicit_cpu_is_the_default_bit_for_bit(maze_dataset, tmp_path):
    default = train(tiny(maze_dataset, tmp_path / "default"))
    explicit = train(
        tiny(maze_dataset, tmp_path / "explicit", **{"policy.device": "cpu", "reward_model.device": "cpu"})
    )
    assert_same_checkpoint(default.checkpoint, explicit.checkpoint)
    assert reproducible_metrics(tmp_path / "default" / "metrics.jsonl") == reproducible_metrics(
        tmp_path / "explicit" / "metrics.jsonl"
    )
    # The saved configs name the device the models ran on.
    for folder in ("pretrained_model", "reward_model"):
        assert json.loads((default.checkpoint / folder / "config.json").read_text())["device"] == "cpu"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lerobot_drail.scripts.train", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy.device=cuda"], "error: policy.device=cuda but CUDA is not available on this machine"),
        (["--reward_model.device=cuda"], "error: reward_model.device=cuda but CUDA is not available"),
        (
            ["--policy.device=mps"],
            "error: policy.device=mps: the trainer runs on 'cpu' (the default) or 'cuda'",
        ),
        (["--policy.device=tpu"], "error: Unknown device tpu"),
    ],
)
def test_an_unavailable_device_is_one_error_line_before_anything_is_written(tmp_path, args, message):
    out = tmp_path / "runs" / "run"
    proc = run_cli("--config_path=configs/maze/drail.yaml", f"--output_dir={out}", *args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]  # one line, no warnings
    assert proc.stderr.startswith(message), proc.stderr
    assert not (tmp_path / "runs").exists()  # no run folder, no lock file


def test_resolve_device_on_a_machine_with_one_gpu(monkeypatch):
    """The checks, with torch told that there is one CUDA device."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    cfg = TrainConfig(policy=PPOConfig(device="cuda"))
    assert resolve_device(cfg) == torch.device("cuda", 0)
    assert cfg.policy.device == "cuda" and cfg.reward_model.device == "cuda"
    assert resolve_device(
        TrainConfig(policy=PPOConfig(device="cuda:0"), reward_model=DrailConfig(device="cuda"))
    )
    with pytest.raises(ValueError, match="reward_model.device=cpu but policy.device=cuda"):
        resolve_device(TrainConfig(policy=PPOConfig(device="cuda"), reward_model=DrailConfig(device="cpu")))
    with pytest.raises(ValueError, match="policy.device=cuda:1 but this machine has 1 CUDA device"):
        resolve_device(TrainConfig(policy=PPOConfig(device="cuda:1")))


DEVICES = ["cpu", pytest.param("cuda", marks=CUDA)]


@pytest.mark.parametrize("device", DEVICES)
def test_the_online_loop_keeps_everything_on_the_configured_device(maze_dataset, tmp_path, device):
    cfg = tiny(maze_dataset, tmp_path / "run", **{"policy.device": device})
    expected = resolve_device(cfg)
    loop = OnlineLoop(cfg, get_task("maze"))
    try:
        loop.iteration()
        tensors = {
            **{f"policy.{k}": v for k, v in loop.policy.state_dict().items()},
            **{f"reward_model.{k}": v for k, v in loop.reward_model.state_dict().items()},
            **{f"rollout.{k}": v for k, v in vars(loop.collector.rollout).items()},
            **{f"loop.{k}": v for k, v in loop.tensors().items()},
            "expert.obs": loop.expert.obs,
            "expert.actions": loop.expert.actions,
        }
        for name, optimizer in loop.optimizers.items():
            for i, state in enumerate(optimizer.state.values()):
                tensors.update({f"{name}.state{i}.{k}": v for k, v in state.items() if k != "step"})
        misplaced = [name for name, t in tensors.items() if t.device != expected]
        assert misplaced == []
    finally:
        loop.close()


def test_the_phase_times_wait_for_the_gpu_and_not_on_the_cpu(maze_dataset, tmp_path, monkeypatch):
    """CUDA kernels run asynchronously: each phase boundary of an iteration synchronises the
    loop's CUDA device before it reads the clock (checked here by the calls, on a CPU loop whose
    device is then said to be cuda); a CPU loop never synchronises."""
    calls: list[torch.device] = []
    monkeypatch.setattr(torch.cuda, "synchronize", lambda device=None: calls.append(device))
    loop = OnlineLoop(tiny(maze_dataset, tmp_path / "run"), get_task("maze"))
    try:
        record = loop.iteration()
        assert calls == [] and record["time_relabel_s"] > 0
        loop.device = torch.device("cuda", 0)
        loop.iteration()
        assert calls == [torch.device("cuda", 0)] * 5  # before the rollout and after each phase
    finally:
        loop.close()


def test_a_gpu_run_s_checkpoint_loads_and_resumes_on_the_cpu(maze_dataset, tmp_path):
    """A checkpoint whose configs say cuda (as a GPU run writes them; safetensors hold no device)
    loads on the CPU, and a CPU run resumes from it: the device may change on resume."""
    full = train(tiny(maze_dataset, tmp_path / "full"))
    gpu_run = tmp_path / "gpu_run"
    shutil.copytree(tmp_path / "full", gpu_run, symlinks=True)
    shutil.rmtree(gpu_run / "checkpoints" / "000000768")
    (gpu_run / "checkpoints" / "last").unlink()
    (gpu_run / "checkpoints" / "last").symlink_to("000000512")
    checkpoint = gpu_run / "checkpoints" / "000000512"
    for config in (
        "pretrained_model/config.json",
        "reward_model/config.json",
        "pretrained_model/train_config.json",
    ):
        data = json.loads((checkpoint / config).read_text())
        for section in (data, data.get("policy", {}), data.get("reward_model") or {}):
            if "device" in section:
                section["device"] = "cuda"
        (checkpoint / config).write_text(json.dumps(data))
    assert (
        json.loads((checkpoint / "pretrained_model/train_config.json").read_text())["policy"]["device"]
        == "cuda"
    )
    policy = PPOPolicy.from_pretrained(checkpoint / "pretrained_model")
    assert {p.device.type for p in policy.parameters()} == {"cpu"}
    loaded, *_ = load_policy(checkpoint, device="cpu")
    assert {p.device.type for p in loaded.parameters()} == {"cpu"}
    resumed = train(tiny(maze_dataset, gpu_run, resume="true"))
    assert_same_checkpoint(full.checkpoint, resumed.checkpoint)


@CUDA
def test_a_cuda_run_trains_saves_for_the_cpu_and_resumes_on_the_cpu(maze_dataset, tmp_path):
    run = tmp_path / "run"
    result = train(tiny(maze_dataset, run, **{"policy.device": "cuda", "total_env_steps": str(2 * 8 * 32)}))
    loaded, *_ = load_policy(result.checkpoint, device="cpu")
    assert {p.device.type for p in loaded.parameters()} == {"cpu"}
    resumed = train(tiny(maze_dataset, run, resume="true", **{"policy.device": "cpu"}))
    assert resumed.env_steps == 3 * 8 * 32
