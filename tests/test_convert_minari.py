"""Converting local Minari datasets (built here with Minari's own DataCollector) into LeRobot datasets."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari")

import gymnasium as gym  # noqa: E402

from lerobot_drail.data.load import load_expert_transitions  # noqa: E402
from lerobot_drail.scripts import convert as convert_cmd  # noqa: E402

POINTMAZE_ID = "D4RL/pointmaze/medium-v2"


def run_cli(argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        convert_cmd.main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code, captured.out, captured.err


@pytest.fixture
def minari_store(tmp_path, monkeypatch) -> Path:
    """An empty local Minari store for this test, and a temp folder of its own: gymnasium-robotics'
    mazes, which Minari also makes internally, leave their model files in the temp folder."""
    store = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(store))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    return store


def collect(env_id: str, dataset_id: str, n_episodes: int, steps: int, record_infos: bool = True, **kwargs):
    """A Minari dataset of `n_episodes` seeded random-action episodes (truncated after `steps`)."""
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = minari.DataCollector(gym.make(env_id, max_episode_steps=steps, **kwargs), record_infos=record_infos)
    env.action_space.seed(0)
    for seed in range(n_episodes):
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                break
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's reminders to name an author, a description, ...
        dataset = env.create_dataset(
            dataset_id=dataset_id, algorithm_name="random", ref_min_score=0.0, ref_max_score=1.0
        )
    env.close()
    return dataset


def test_pointmaze_maps_onto_the_maze_layout(tmp_path, capsys, minari_store, maze_task):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source = collect("PointMaze_Medium-v3", POINTMAZE_ID, n_episodes=3, steps=15)
    root = tmp_path / "maze_minari"
    code, out, err = run_cli(["--task=maze", f"--source=minari:{POINTMAZE_ID}", f"--root={root}"], capsys)
    assert code == 0, err
    assert "observation (4) + desired_goal (2)" in out and "fps: 50" in out

    ds = LeRobotDataset("lerobot_drail/maze_D4RL_pointmaze_medium-v2", root=root)
    assert ds.meta.total_episodes == 3 and len(ds) == 45 and ds.fps == 50
    features = ds.meta.features
    assert features["observation.state"]["names"] == list(maze_task.obs_names)
    assert features["next.observation.state"]["shape"] == (6,)
    assert {"next.truncated", "next.success", "next.done", "next.reward"} <= set(features)

    first = next(source.iterate_episodes())
    flat = np.concatenate([first.observations["observation"], first.observations["desired_goal"]], axis=1)
    frames = ds.hf_dataset.with_format("numpy")[:15]
    np.testing.assert_allclose(frames["observation.state"], flat[:-1], rtol=1e-6)
    np.testing.assert_allclose(frames["next.observation.state"], flat[1:], rtol=1e-6)  # final obs kept
    np.testing.assert_allclose(frames["action"], first.actions, rtol=1e-6)
    np.testing.assert_array_equal(frames["next.truncated"].reshape(-1), first.truncations)
    np.testing.assert_array_equal(frames["next.success"].reshape(-1), first.infos["success"][1:])
    assert frames["next.done"].reshape(-1).tolist() == [False] * 14 + [True]

    card = (root / "README.md").read_text()
    for text in (
        POINTMAZE_ID,
        "PointMaze_Medium-v3",
        minari.__version__,
        "`observation` (4) + `desired_goal` (2)",
    ):
        assert text in card
    # Our trainers accept it as a Maze dataset.
    data = load_expert_transitions(root, task=maze_task, trim_at_success=False)
    assert data.obs.shape == (45, 6) and data.n_episodes == 3

    # A local dataset folder works as well as an id.
    other = tmp_path / "by_path"
    path = minari_store / POINTMAZE_ID
    code, _, err = run_cli(["--task=maze", f"--source=minari:{path}", f"--root={other}"], capsys)
    assert code == 0, err
    assert len(LeRobotDataset("x", root=other)) == 45


def test_missing_infos_leave_success_false(tmp_path, capsys, minari_store):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    collect("PointMaze_Medium-v3", "test/pointmaze/noinfos-v0", n_episodes=2, steps=10, record_infos=False)
    root = tmp_path / "noinfos"
    code, out, err = run_cli(
        ["--task=maze", "--source=minari:test/pointmaze/noinfos-v0", f"--root={root}"], capsys
    )
    assert code == 0, err
    assert "no success info" in out
    success = LeRobotDataset("x", root=root).hf_dataset.with_format("numpy")[:]["next.success"]
    assert not success.any()
    assert "has no `success` / `is_success` info" in (root / "README.md").read_text()


@pytest.mark.parametrize(
    ("env_id", "dataset_id", "n_episodes", "message"),
    [
        ("Pendulum-v1", "test/pendulum/random-v0", 2, "does not fit task maze"),
        ("PointMaze_Medium-v3", "test/pointmaze/empty-v0", 0, "holds no episodes"),
    ],
    ids=["mismatched_dims", "empty"],
)
def test_unfit_datasets_are_refused(tmp_path, capsys, minari_store, env_id, dataset_id, n_episodes, message):
    collect(env_id, dataset_id, n_episodes=n_episodes, steps=5)
    root = tmp_path / "out" / "ds"
    code, _, err = run_cli(["--task=maze", f"--source=minari:{dataset_id}", f"--root={root}"], capsys)
    assert code == 2
    assert err.startswith("error:") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()


def test_unknown_dataset_is_one_error_line(tmp_path, capsys, minari_store):
    code, _, err = run_cli(
        ["--task=maze", "--source=minari:nobody/none-v0", f"--root={tmp_path / 'o'}"], capsys
    )
    assert code == 2 and err.startswith("error:") and "nothing is downloaded" in err
    assert not (tmp_path / "o").exists()
