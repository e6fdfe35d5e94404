"""`lerobot-drail-score`: a trained discriminator scores every frame of a dataset into a copy."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_drail.data.writer import Episode, write_episodes_dataset
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel
from lerobot_drail.scripts import score as score_cmd

COLUMN = "score.drail"


def run_cli(argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        score_cmd.main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code, captured.out, captured.err


def _frames(root: Path) -> tuple[torch.Tensor, torch.Tensor]:
    from lerobot_drail.data.load import load_expert_transitions

    data = load_expert_transitions(root, trim_at_success=False)
    return data.obs, data.actions


@pytest.fixture(scope="module")
def random_dataset(tmp_path_factory, maze_task) -> Path:
    """Five episodes of a uniformly random policy in Maze (seeded), written by our dataset writer."""
    env = maze_task.make_env(**maze_task.train_options)
    rng = np.random.default_rng(0)
    episodes = []
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        rows, actions = [], []
        for _ in range(120):
            action = rng.uniform(-1, 1, size=2).astype(np.float32)
            rows.append(obs.astype(np.float32))
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        n = len(actions)
        episodes.append(
            Episode(np.stack(rows), np.stack(actions), np.zeros(n, np.float32), np.zeros(n, bool))
        )
    root = tmp_path_factory.mktemp("random") / "maze_random"
    write_episodes_dataset(maze_task, root, "test/maze_random", episodes, "# test/maze_random\n")
    return root


@pytest.fixture(scope="module")
def trained_drail(tmp_path_factory, maze_dataset, random_dataset) -> Path:
    """A small DRAIL discriminator trained (seeded, 800 steps) to tell the expert from the random
    policy (its labels separate after about 400 steps, see test_drail)."""
    torch.manual_seed(0)
    config = DrailConfig(hidden_dims=[64, 64], device="cpu")
    config.set_dims(6, 2)
    model = DrailRewardModel(config)
    expert, agent = _frames(maze_dataset), _frames(random_dataset)
    model.obs_normalizer.update(torch.cat([expert[0], agent[0]]))
    optimizer = model.make_optimizer()
    g = torch.Generator().manual_seed(0)
    for _ in range(800):
        e = torch.randint(len(expert[0]), (128,), generator=g)
        a = torch.randint(len(agent[0]), (128,), generator=g)
        loss, _ = model(
            {
                "expert": {"observation.state": expert[0][e], "action": expert[1][e]},
                "agent": {"observation.state": agent[0][a], "action": agent[1][a]},
            }
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    path = tmp_path_factory.mktemp("reward") / "reward_model"
    model.save_pretrained(path)
    return path


def _score(capsys, reward: Path, dataset: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    return run_cli(
        [f"--reward_model.path={reward}", f"--dataset.root={dataset}", f"--output_root={out}", *extra], capsys
    )


def test_scored_copy_round_trip(tmp_path, capsys, maze_dataset, trained_drail):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source_info = (maze_dataset / "meta" / "info.json").read_text()
    out = tmp_path / "scored"
    code, stdout, err = _score(capsys, trained_drail, maze_dataset, out, "--output_repo_id=test/scored")
    assert code == 0, err
    assert f"wrote {out}" in stdout and COLUMN in stdout
    ds = LeRobotDataset("test/scored", root=out)
    source = LeRobotDataset("test/maze_expert", root=maze_dataset)
    assert COLUMN in ds.meta.features and ds.meta.features[COLUMN]["dtype"] == "float32"
    assert len(ds) == len(source) and ds.meta.total_episodes == source.meta.total_episodes
    assert torch.equal(ds[5]["observation.state"], source[5]["observation.state"])
    assert ds[5][COLUMN].shape == () and torch.isfinite(ds[5][COLUMN])
    assert COLUMN in json.loads((out / "meta" / "stats.json").read_text())
    assert f"## Scores: `{COLUMN}`" in (out / "README.md").read_text()
    assert (maze_dataset / "meta" / "info.json").read_text() == source_info  # the source is untouched
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporary folder left

    # Same seed, same scores; an existing copy is replaced only with --overwrite=true.
    again = tmp_path / "again"
    assert _score(capsys, trained_drail, maze_dataset, again)[0] == 0
    first = LeRobotDataset("x", root=out).hf_dataset.with_format("numpy")[COLUMN]
    second = LeRobotDataset("y", root=again).hf_dataset.with_format("numpy")[COLUMN]
    np.testing.assert_array_equal(first, second)
    code, _, err = _score(capsys, trained_drail, maze_dataset, out)
    assert code == 2 and err.startswith("error:") and "already exists" in err
    assert _score(capsys, trained_drail, maze_dataset, out, "--overwrite=true")[0] == 0


def test_a_dataset_of_one_dimensional_states_and_actions_is_scored(tmp_path, capsys):
    """Sine's states and actions have one dimension each (LeRobot gives them as scalars per frame)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.record import record_expert_dataset
    from lerobot_drail.tasks import get_task

    dataset = tmp_path / "sine"
    record_expert_dataset(get_task("sine"), dataset, repo_id="test/sine", n_episodes=2, seed=0)
    config = DrailConfig(hidden_dims=[16], device="cpu")
    config.set_dims(1, 1)
    reward = tmp_path / "reward_model"
    DrailRewardModel(config).save_pretrained(reward)
    code, stdout, err = _score(capsys, reward, dataset, tmp_path / "scored", "--n_samples=1")
    assert code == 0, err
    assert len(_frames(tmp_path / "scored")[0]) == len(_frames(dataset)[0])
    column = LeRobotDataset("x", root=tmp_path / "scored").hf_dataset.with_format("numpy")[COLUMN]
    assert np.isfinite(column).all() and len(np.unique(column)) > 1


def test_expert_frames_score_above_random_frames(
    tmp_path, capsys, maze_dataset, random_dataset, trained_drail
):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    means = {}
    for name, root in (("expert", maze_dataset), ("random", random_dataset)):
        assert _score(capsys, trained_drail, root, tmp_path / name)[0] == 0
        scores = LeRobotDataset(name, root=tmp_path / name).hf_dataset.with_format("numpy")[COLUMN]
        means[name] = float(np.mean(scores))
    assert means["expert"] > means["random"] + 1.0, means


def test_bad_inputs_give_one_error_line_and_write_nothing(tmp_path, capsys, maze_dataset, trained_drail):
    small = DrailConfig(hidden_dims=[8], device="cpu")
    small.set_dims(4, 2)
    DrailRewardModel(small).save_pretrained(tmp_path / "dims4")
    cases = {
        "dims": (tmp_path / "dims4", maze_dataset, "takes observation.state (4,)"),
        "no model": (tmp_path / "nope", maze_dataset, "does not exist"),
        "no dataset": (trained_drail, tmp_path / "missing", "not a LeRobot dataset"),
        "same folder": (trained_drail, maze_dataset, "already exists"),
    }
    for name, (reward, dataset, message) in cases.items():
        out = maze_dataset if name == "same folder" else tmp_path / f"out_{name.replace(' ', '_')}"
        code, _, err = _score(capsys, reward, dataset, out)
        assert code == 2, name
        assert err.startswith("error:") and err.count("\n") == 1 and message in err, (name, err)
        if name != "same folder":
            assert not out.exists(), name
    code, _, err = _score(capsys, trained_drail, maze_dataset, tmp_path / "o", "--column=next.reward")
    assert code == 2 and "already has a column" in err
    code, _, err = _score(capsys, trained_drail, maze_dataset, tmp_path / "t", "--torch_threads=0")
    assert code == 2 and "--torch_threads must be >= 1" in err and not (tmp_path / "t").exists()


def test_scoring_runs_on_the_requested_torch_threads(
    tmp_path, capsys, maze_dataset, trained_drail, monkeypatch
):
    """--torch_threads (default 1) while scoring; the process's own count comes back after."""
    import torch

    seen: list[int] = []
    score_frames = score_cmd.score_frames

    def counting(scorer, dataset):
        seen.append(torch.get_num_threads())
        return score_frames(scorer, dataset)

    monkeypatch.setattr(score_cmd, "score_frames", counting)
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert _score(capsys, trained_drail, maze_dataset, tmp_path / "one")[0] == 0
        assert _score(capsys, trained_drail, maze_dataset, tmp_path / "two", "--torch_threads=2")[0] == 0
        assert seen == [1, 2] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(previous)


def test_lerobot_finds_our_frame_scorer(trained_drail):
    """LeRobot 0.7's `make_frame_scorer` resolves the `scoring_drail` module (what `lerobot-score` uses)."""
    from lerobot.rewards import make_frame_scorer

    from lerobot_drail.rewards.scoring import AdversarialFrameScorer

    scorer = make_frame_scorer(DrailRewardModel.from_pretrained(trained_drail))
    assert isinstance(scorer, AdversarialFrameScorer) and scorer.n_samples == 8
    assert set(scorer.descriptors) == {"reward"} and scorer.provenance["model"]["type"] == "drail"


def test_reward_model_path_accepts_run_and_checkpoint_folders(tmp_path, trained_drail):
    import shutil

    step = tmp_path / "run" / "checkpoints" / "000100"
    (step / "pretrained_model").mkdir(parents=True)
    (step / "pretrained_model" / "config.json").write_text('{"type": "ppo"}')
    shutil.copytree(trained_drail, step / "reward_model")
    (tmp_path / "run" / "checkpoints" / "last").symlink_to("000100")
    expected = (step / "reward_model").resolve()
    for ref in (tmp_path / "run", step.parent / "last", step, step / "reward_model"):
        assert score_cmd.resolve_reward_dir(str(ref), None).resolve() == expected, ref
    bare = tmp_path / "policy_only"
    shutil.copytree(step / "pretrained_model", bare)
    with pytest.raises(FileNotFoundError, match="no reward model"):
        score_cmd.resolve_reward_dir(str(bare), None)


def test_a_tampered_dataset_is_one_error_naming_its_file_and_column(tmp_path, capsys, random_dataset):
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    config = DrailConfig(hidden_dims=[8], device="cpu")
    config.set_dims(6, 2)
    DrailRewardModel(config).save_pretrained(tmp_path / "reward")
    dataset = tmp_path / "tampered"
    shutil.copytree(random_dataset, dataset)
    data = sorted((dataset / "data").glob("*/*.parquet"))[0]
    table = pq.read_table(data)
    actions = np.array(table.column("action").to_pylist(), dtype=np.float32)
    actions[9, 0] = np.inf
    column = pa.FixedSizeListArray.from_arrays(pa.array(actions.reshape(-1)), 2)
    pq.write_table(table.set_column(table.schema.get_field_index("action"), "action", column), data)
    out = tmp_path / "scored"
    code, _, err = _score(capsys, tmp_path / "reward", dataset, out)
    assert code == 2 and err.startswith("error:") and err.count("\n") == 1, err
    assert str(data) in err and "NaN/Inf values in action (1 frames, first at index 9)" in err, err
    assert not out.exists()
