"""The model zoo: a shipped model loads by its repo id in place, and after `lerobot-drail-zoo
--install=true` from the local hub and from the Hugging Face cache (LeRobot's own loaders)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from factories import parse_train_config

from lerobot_drail.io import repos
from lerobot_drail.io.repos import resolve_pretrained
from lerobot_drail.publishing import zoo
from lerobot_drail.publishing.hub import publish_checkpoint
from lerobot_drail.training.online import train

REPO_ID = "lerobot_drail/maze_drail"


@pytest.fixture(scope="module")
def zoo_dir(tmp_path_factory, maze_dataset) -> Path:
    """A zoo holding one model: a tiny DRAIL run on Maze, published as the zoo's Maze model."""
    root = tmp_path_factory.mktemp("zoo")
    cfg = parse_train_config(
        "configs/maze/drail.yaml",
        {
            "dataset.root": str(maze_dataset),
            "dataset.repo_id": "test/maze_expert",
            "output_dir": str(root / "run"),
            "total_env_steps": 2 * 8 * 32,
            "ppo.n_envs": 8,
            "ppo.n_steps": 32,
            "ppo.n_minibatches": 4,
            "reward_model.hidden_dims": "[32,32]",
            "reward_model.batch_size": 32,
            "eval.n_episodes": 2,
            "eval.n_envs": 2,
            "eval.every_env_steps": 0,
            "progress": "false",
        },
    )
    result = train(cfg)
    eval_info = json.loads((result.checkpoint / "eval_info.json").read_text())
    publish_checkpoint(result.checkpoint, REPO_ID, eval_info, hub_dir=root / "hub")
    return root / "hub"


@pytest.fixture
def shipped(zoo_dir, tmp_path, monkeypatch) -> Path:
    """The package's zoo is `zoo_dir`; the user's local hub and Hugging Face cache are empty."""
    from huggingface_hub import constants

    monkeypatch.setattr(repos, "ZOO_HUB_DIR", zoo_dir)
    monkeypatch.setenv("LEROBOT_DRAIL_HUB", str(tmp_path / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf_cache"))
    return zoo_dir


def test_the_zoo_lists_its_models_with_their_records(shipped):
    (model,) = zoo.zoo_models()
    assert model.repo_id == REPO_ID and model.task == "maze" and model.method == "drail"
    assert model.env_steps == 2 * 8 * 32 and model.seed == 1 and model.n_episodes == 2
    assert model.success in (0.0, 50.0, 100.0)


def test_a_zoo_model_resolves_in_place_until_the_local_hub_has_its_own(shipped, tmp_path):
    assert resolve_pretrained(REPO_ID) == shipped / REPO_ID
    own = tmp_path / "hub" / REPO_ID
    own.mkdir(parents=True)
    assert resolve_pretrained(REPO_ID) == own  # the user's local hub comes first


def test_eval_and_score_take_the_zoo_name(shipped, tmp_path, maze_dataset, capsys):
    from lerobot_drail.scripts.eval import main as eval_main
    from lerobot_drail.scripts.score import main as score_main

    for main, args in (
        (eval_main, [f"--policy.path={REPO_ID}", "--n_episodes=2", f"--output_dir={tmp_path / 'eval'}"]),
        (
            score_main,
            [
                f"--reward_model.path={REPO_ID}",
                f"--dataset.root={maze_dataset}",
                f"--output_root={tmp_path / 's'}",
            ],
        ),
    ):
        with pytest.raises(SystemExit) as exc:
            main(args)
            raise SystemExit(0)
        assert exc.value.code == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]["n_episodes"] == 2
    assert (tmp_path / "s" / "meta" / "info.json").is_file()


def test_install_puts_the_zoo_in_the_local_hub_and_where_lerobot_loads_it_offline(shipped, tmp_path, capsys):
    from huggingface_hub import snapshot_download
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.processor import PolicyProcessorPipeline

    from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
    from lerobot_drail.scripts.zoo import main as zoo_main

    with pytest.raises(SystemExit) as exc:
        zoo_main(["--install=true"])
        raise SystemExit(0)
    assert exc.value.code == 0
    assert f"installed {REPO_ID}" in capsys.readouterr().out
    assert (tmp_path / "hub" / REPO_ID / "reward_model" / "config.json").is_file()
    snapshot = Path(snapshot_download(REPO_ID, local_files_only=True))
    assert snapshot.parent.parent == tmp_path / "hf_cache" / "models--lerobot_drail--maze_drail"
    config = PreTrainedConfig.from_pretrained(REPO_ID, local_files_only=True)
    policy = PPOPolicy.from_pretrained(REPO_ID, config=config, local_files_only=True)
    PolicyProcessorPipeline.from_pretrained(
        REPO_ID, config_filename="policy_preprocessor.json", local_files_only=True
    )
    expected = PPOPolicy.from_pretrained(shipped / REPO_ID)
    assert all(
        (a == b).all()
        for a, b in zip(policy.state_dict().values(), expected.state_dict().values(), strict=True)
    )
    # Installing again changes nothing and keeps one snapshot.
    from lerobot_drail.publishing.zoo import install

    install()
    assert (
        len(list((tmp_path / "hf_cache" / "models--lerobot_drail--maze_drail" / "snapshots").iterdir())) == 1
    )


ZOO_SIZE_BUDGET_MB = 80


def test_the_shipped_zoo_fits_its_size_budget():
    """The zoo ships in the wheel, which must stay under PyPI's default 100 MB file limit.

    One seed per task, weights as trained (float32): the three tasks whose diffusion reward
    has 1024-wide layers with a learned embedding per diffusion step (FetchPush, AntReach,
    Walker) take about 21 MB each, the others under 1 MB. A model that breaks the budget needs
    a decision (fewer tasks, smaller storage), not a silent wheel over the limit.
    """
    files = [path for path in repos.ZOO_HUB_DIR.rglob("*") if path.is_file()]
    total_mb = sum(path.stat().st_size for path in files) / 2**20
    largest = sorted(files, key=lambda path: path.stat().st_size)[-3:]
    assert total_mb < ZOO_SIZE_BUDGET_MB, (
        f"the zoo is {total_mb:.1f} MB (budget {ZOO_SIZE_BUDGET_MB} MB); largest: "
        + ", ".join(
            f"{path.relative_to(repos.ZOO_HUB_DIR)} {path.stat().st_size / 2**20:.1f} MB" for path in largest
        )
    )
