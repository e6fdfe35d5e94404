"""The user's path on Maze with a tiny budget: convert -> train -> eval -> push -> reload."""

import json

import pytest
import torch

from lerobot_drail.runs.checkpoint import load_policy
from lerobot_drail.scripts import convert, push, train
from lerobot_drail.scripts import eval as eval_cmd


@pytest.mark.filterwarnings("ignore")
def test_maze_end_to_end(tmp_path, monkeypatch, capsys):
    hub = tmp_path / "hub"
    monkeypatch.setenv("LEROBOT_DRAIL_HUB", str(hub))
    dataset, run = tmp_path / "maze_expert", tmp_path / "run"

    convert.main(["--task=maze", f"--root={dataset}", "--repo_id=test/maze_expert", "--n_episodes=10"])
    assert (dataset / "meta" / "info.json").exists() and (dataset / "README.md").exists()

    train.main(
        [
            "--config_path=configs/maze/drail.yaml",
            f"--dataset.root={dataset}",
            "--dataset.repo_id=test/maze_expert",
            f"--output_dir={run}",
            "--total_env_steps=2048",
            "--ppo.n_envs=8",
            "--ppo.n_steps=128",
            "--ppo.n_minibatches=8",
            "--eval.n_episodes=4",
            "--eval.n_envs=4",
            "--save_every_env_steps=1024",
            "--progress=false",
        ]
    )
    out = capsys.readouterr().out
    assert "final evaluation: success" in out
    last = run / "checkpoints" / "last"
    assert last.resolve().name == "000002048"

    eval_cmd.main(
        [f"--policy.path={last}", "--n_episodes=6", "--n_envs=3", f"--output_dir={tmp_path / 'eval'}"]
    )
    eval_info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert eval_info["overall"]["n_episodes"] == 6
    assert [e["seed"] for e in eval_info["per_episode"]] == list(range(1000, 1006))
    assert json.loads((last / "eval_info.json").read_text()) == eval_info

    push.main([f"--checkpoint={last}", "--repo_id=me/maze_drail"])
    published = hub / "me" / "maze_drail"
    card = (published / "README.md").read_text()
    assert "model-index" in card and f"{eval_info['overall']['pc_success']:.1f}" in card
    assert (published / "reward_model" / "model.safetensors").exists()

    policy, _, _, _ = load_policy("me/maze_drail")
    trained, _, _, _ = load_policy(str(last))
    for (k, a), (_, b) in zip(policy.state_dict().items(), trained.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    obs = torch.randn(5, 6)
    policy.config.stochastic_eval = trained.config.stochastic_eval = False
    assert torch.equal(
        policy.select_action({"observation.state": obs}), trained.select_action({"observation.state": obs})
    )
