"""LeRobot's own `lerobot-train` trains our BC policy on one of our datasets (LeRobot 0.7)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

LEROBOT_TRAIN = shutil.which("lerobot-train", path=str(Path(sys.executable).parent))


@pytest.mark.skipif(LEROBOT_TRAIN is None, reason="no lerobot-train")
def test_lerobot_train_bc_on_our_dataset(maze_dataset, tmp_path):
    out = tmp_path / "bc"
    cmd = [
        LEROBOT_TRAIN,
        "--policy.type=bc",
        "--dataset.repo_id=test/maze_expert",
        f"--dataset.root={maze_dataset}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--steps=20",
        "--batch_size=16",
        "--num_workers=0",
        "--save_freq=20",
        "--log_freq=10",
        "--trackio.enable=false",  # on by default in 0.7, and needs lerobot[training]
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    model = out / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((model / "config.json").read_text())
    assert config["type"] == "bc"
    assert config["input_features"]["observation.state"]["shape"] == [6]
    assert (model / "model.safetensors").is_file()

    from lerobot_drail.runs.checkpoint import load_policy

    policy, preprocessor, _, _ = load_policy(str(model))
    assert policy.config.type == "bc"
    batch = preprocessor({"observation.state": torch.zeros(1, 6)})
    assert policy.select_action(batch).shape == (1, 2)
