"""Expert datasets: recording into LeRobotDataset v3, loading into tensors, the convert CLI."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"  # before anything imports huggingface_hub

import dataclasses
import json
import re
import shutil
import types
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch

from lerobot_drail.data.load import DatasetError, load_expert_transitions
from lerobot_drail.data.record import ExpertFailedError, RecordSummary, record_expert_dataset
from lerobot_drail.scripts import convert
from lerobot_drail.tasks.maze import DESCRIPTION, MAZE, MazeExpert

REPO_ID = "test/maze_expert"


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def _step_expert(n_attempts: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Replays what record_expert_dataset steps, independently of it: episodes end after the step
    the expert calls its last, settled at the goal (or at the 600-step cap); kept when they end at
    the goal with 75 < length < 600."""
    env = MAZE.make_env(**MAZE.record_options)
    expert = MAZE.make_expert(seed=seed)
    episodes = []
    for k in range(n_attempts):
        obs, _ = env.reset(seed=seed + k)
        expert.reset(env, obs)
        rows: dict[str, list] = {"obs": [], "action": [], "reward": [], "success": []}
        done = False
        while not done:
            action = expert.act(obs)
            rows["obs"].append(obs)
            rows["action"].append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            rows["reward"].append(reward)
            rows["success"].append(info["is_success"])
            done = terminated or truncated or expert.ends_episode()
        if rows["success"][-1] and 75 < len(rows["obs"]) < 600:
            episodes.append({k: np.asarray(v) for k, v in rows.items()})
    return episodes


@pytest.fixture(scope="module")
def maze_dataset(tmp_path_factory) -> RecordSummary:
    root = tmp_path_factory.mktemp("ds") / "maze"
    return record_expert_dataset(MAZE, root, REPO_ID, n_episodes=3, seed=0)


def _write_dataset(root: Path, episodes: list[dict[str, np.ndarray]], obs_dim: int) -> None:
    """A small synthetic dataset: episodes of obs [T, obs_dim], success [T]."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (obs_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("test/synthetic", fps=10, features=features, root=root, use_videos=False)
    for ep in episodes:
        for t in range(len(ep["success"])):
            ds.add_frame(
                {
                    "observation.state": ep["obs"][t].astype(np.float32),
                    "action": np.full(2, t, dtype=np.float32),
                    "next.success": np.array([ep["success"][t]]),
                    "task": "synthetic",
                }
            )
        ds.save_episode()
    ds.finalize()


def _episode(length: int, successes: list[int], obs_dim: int = 6, start: float = 0.0) -> dict:
    success = np.zeros(length, dtype=bool)
    success[successes] = True
    obs = start + np.arange(length * obs_dim, dtype=np.float32).reshape(length, obs_dim)
    return {"obs": obs, "success": success}


@pytest.fixture(scope="module")
def synthetic_dataset(tmp_path_factory) -> Path:
    # ep 0 first succeeds at frame 2 (and again at 4), ep 1 never, ep 2 on its last frame.
    root = tmp_path_factory.mktemp("syn") / "synthetic"
    _write_dataset(
        root, [_episode(5, [2, 4]), _episode(4, [], start=100), _episode(3, [2], start=200)], obs_dim=6
    )
    return root


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _edit_info(root: Path, edit) -> None:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    edit(info)
    path.write_text(json.dumps(info))


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


# --- recording --------------------------------------------------------------------------------


def test_record_summary(maze_dataset):
    assert maze_dataset.n_episodes == 3
    assert maze_dataset.attempts >= 3
    assert maze_dataset.expert_success_rate == pytest.approx(3 / maze_dataset.attempts)
    assert maze_dataset.options == {"coverage": 0.5, "horizon": 600, "terminate_on_success": False}
    assert maze_dataset.root.is_dir()
    assert _leftovers(maze_dataset.root.parent) == []


def test_round_trip_lerobot_dataset(maze_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(REPO_ID, root=maze_dataset.root)
    expected = _step_expert(maze_dataset.attempts)
    lengths = [len(ep["action"]) for ep in expected]
    assert ds.fps == MAZE.fps == 100
    assert ds.num_episodes == 3 and len(ds) == sum(lengths) == maze_dataset.n_frames
    assert ds.meta.robot_type == "point_mass"
    assert ds.features["observation.state"]["names"] == list(MAZE.obs_names)
    assert ds.features["action"]["names"] == list(MAZE.action_names)
    assert ds[0]["task"] == DESCRIPTION and ds[len(ds) - 1]["task"] == DESCRIPTION

    cols = ["observation.state", "action", "next.reward", "next.done", "next.success", "episode_index"]
    data = ds.hf_dataset.with_format("torch", columns=cols)[:]
    assert data["observation.state"].dtype == torch.float32 and data["action"].dtype == torch.float32
    cat = {k: np.concatenate([ep[k] for ep in expected]) for k in expected[0]}
    np.testing.assert_array_equal(data["observation.state"].numpy(), cat["obs"])
    np.testing.assert_array_equal(data["action"].numpy(), cat["action"])
    np.testing.assert_array_equal(data["next.reward"].numpy().reshape(-1), cat["reward"])
    np.testing.assert_array_equal(data["next.success"].numpy().reshape(-1), cat["success"])
    last = np.cumsum(lengths) - 1
    done = np.zeros(sum(lengths), dtype=bool)
    done[last] = True
    np.testing.assert_array_equal(data["next.done"].numpy().reshape(-1), done)
    np.testing.assert_array_equal(data["episode_index"].numpy(), np.repeat(np.arange(3), lengths))
    assert list(ds.meta.episodes["dataset_to_index"]) == list(np.cumsum(lengths))


def test_round_trip_load_expert_transitions(maze_dataset):
    expected = _step_expert(maze_dataset.attempts)
    data = load_expert_transitions(maze_dataset.root, task=MAZE, trim_at_success=False)
    assert data.obs.shape == (maze_dataset.n_frames, 6) and data.obs.dtype == torch.float32
    assert data.actions.shape == (maze_dataset.n_frames, 2) and data.actions.dtype == torch.float32
    assert data.episode_index.dtype == torch.int64 and data.n_episodes == 3
    assert len(data) == maze_dataset.n_frames and data.fps == 100
    np.testing.assert_array_equal(data.obs.numpy(), np.concatenate([ep["obs"] for ep in expected]))
    np.testing.assert_array_equal(data.actions.numpy(), np.concatenate([ep["action"] for ep in expected]))
    # Demonstrations settle inside the success radius before they end, so cutting each at its
    # first success drops those frames.
    trimmed = load_expert_transitions(maze_dataset.root, task=MAZE, trim_at_success=True)
    first_success = [int(np.argmax(ep["success"])) + 1 for ep in expected]
    assert len(trimmed) == sum(first_success) < len(data)
    assert torch.equal(
        trimmed.obs,
        torch.cat([torch.from_numpy(ep["obs"][:n]) for ep, n in zip(expected, first_success, strict=True)]),
    )


def test_dataset_card(maze_dataset):
    card = (maze_dataset.root / "README.md").read_text()
    assert card.startswith("---\nlicense: apache-2.0\n")
    header = card.split("---")[1]
    for line in ("- robotics", "- LeRobot", "- drail", "- imitation-learning"):
        assert line in header
    assert re.findall(r"\{[A-Za-z_]+\}", card) == []
    assert f"| episodes | {maze_dataset.n_episodes} " in card
    assert f"| frames | {maze_dataset.n_frames} " in card
    assert REPO_ID in card and "PointMaze_Medium" in card
    assert "Start cells (row, column): (1, 6), (2, 1), (2, 2), (2, 5)," in card
    assert "Goal cells: (1, 1), (2, 1), (2, 2), (3, 3)," in card
    assert "lerobot-drail-convert --task=maze --repo_id=test/maze_expert --n_episodes=3 --seed=0" in card


def test_record_refuses_existing_root(maze_dataset):
    with pytest.raises(FileExistsError, match=r"--overwrite=true") as e:
        record_expert_dataset(MAZE, maze_dataset.root, REPO_ID, n_episodes=1)
    assert str(maze_dataset.root) in str(e.value)


def test_record_overwrite_replaces_dataset(tmp_path):
    root = tmp_path / "maze"
    record_expert_dataset(MAZE, root, REPO_ID, n_episodes=1, seed=0)
    summary = record_expert_dataset(MAZE, root, REPO_ID, n_episodes=2, seed=5, overwrite=True)
    assert summary.n_episodes == 2
    assert load_expert_transitions(root).n_episodes == 2
    assert _leftovers(tmp_path) == []


def test_record_overwrite_refuses_non_dataset(tmp_path):
    (tmp_path / "stuff").mkdir()
    (tmp_path / "stuff" / "notes.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match="not a LeRobot dataset"):
        record_expert_dataset(MAZE, tmp_path / "stuff", REPO_ID, n_episodes=1, overwrite=True)
    assert (tmp_path / "stuff" / "notes.txt").read_text() == "keep me"


def test_record_rejects_bad_n_episodes(tmp_path):
    with pytest.raises(ValueError, match="n_episodes"):
        record_expert_dataset(MAZE, tmp_path / "maze", REPO_ID, n_episodes=0)
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_recording_leaves_nothing(tmp_path, monkeypatch):
    calls = {"n": 0}
    act = MazeExpert.act

    def flaky_act(self, obs):
        calls["n"] += 1
        if calls["n"] > 150:  # after the first saved episode
            raise RuntimeError("simulated crash")
        return act(self, obs)

    monkeypatch.setattr(MazeExpert, "act", flaky_act)
    root = tmp_path / "new" / "parents" / "maze"
    with pytest.raises(RuntimeError, match="simulated crash"):
        record_expert_dataset(MAZE, root, REPO_ID, n_episodes=3)
    assert list(tmp_path.iterdir()) == []  # no root, no temporary folder, no created parents


def test_failure_keeps_old_dataset_on_overwrite(tmp_path, monkeypatch):
    root = tmp_path / "maze"
    record_expert_dataset(MAZE, root, REPO_ID, n_episodes=1)
    before = load_expert_transitions(root)

    def crash(self, obs):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(MazeExpert, "act", crash)
    with pytest.raises(RuntimeError):
        record_expert_dataset(MAZE, root, REPO_ID, n_episodes=1, overwrite=True)
    assert torch.equal(load_expert_transitions(root).obs, before.obs)
    assert _leftovers(tmp_path) == []


class _IdleExpert:
    def __init__(self, seed=None, **kwargs):
        pass

    def reset(self, env, obs):
        pass

    def act(self, obs):
        return np.zeros(2, dtype=np.float32)


def test_record_gives_up_on_failing_expert(tmp_path):
    task = dataclasses.replace(MAZE, make_expert=_IdleExpert)
    with pytest.raises(ExpertFailedError, match="fewer than half"):
        record_expert_dataset(task, tmp_path / "maze", REPO_ID, n_episodes=1)
    assert list(tmp_path.iterdir()) == []


# --- loading ----------------------------------------------------------------------------------


def test_trim_at_first_success(synthetic_dataset):
    data = load_expert_transitions(synthetic_dataset)
    assert data.n_episodes == 2 and len(data) == 3 + 3
    assert data.episode_index.tolist() == [0, 0, 0, 2, 2, 2]
    assert data.actions[:, 0].tolist() == [0, 1, 2, 0, 1, 2]
    assert data.obs[3, 0].item() == 200.0

    raw = load_expert_transitions(synthetic_dataset, trim_at_success=False)
    assert raw.n_episodes == 3 and len(raw) == 12
    assert raw.episode_index.tolist() == [0] * 5 + [1] * 4 + [2] * 3


def test_max_transitions(synthetic_dataset):
    data = load_expert_transitions(synthetic_dataset, max_transitions=4)
    assert data.episode_index.tolist() == [0, 0, 0, 2] and data.n_episodes == 2
    assert load_expert_transitions(synthetic_dataset, max_transitions=2).n_episodes == 1
    assert len(load_expert_transitions(synthetic_dataset, trim_at_success=False, max_transitions=7)) == 7


def test_fraction_subsamples_trimmed_transitions(synthetic_dataset):
    # The original's trajectory fraction: a seeded random int(N * f) of the trimmed transitions.
    full = load_expert_transitions(synthetic_dataset)
    half = load_expert_transitions(synthetic_dataset, fraction=0.5, fraction_seed=3)
    assert len(full) == 6 and len(half) == 3
    rows = {tuple(r) for r in torch.cat([full.obs, full.actions], 1).tolist()}
    picked = [tuple(r) for r in torch.cat([half.obs, half.actions], 1).tolist()]
    assert set(picked) <= rows and len(set(picked)) == 3  # without replacement, from the trimmed set
    again = load_expert_transitions(synthetic_dataset, fraction=0.5, fraction_seed=3)
    assert torch.equal(again.obs, half.obs)  # same seed, same subset
    assert half.episode_index.tolist() == sorted(half.episode_index.tolist())  # recording order
    others = {
        tuple(load_expert_transitions(synthetic_dataset, fraction=0.5, fraction_seed=s).obs[:, 0].tolist())
        for s in range(10)
    }
    assert len(others) > 1  # the seed picks the subset
    assert len(load_expert_transitions(synthetic_dataset, trim_at_success=False, fraction=0.5)) == 6
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(DatasetError, match="fraction"):
            load_expert_transitions(synthetic_dataset, fraction=bad)


def test_dataset_settings_fraction_is_checked():
    from lerobot_drail.training.config import DatasetSettings

    assert DatasetSettings().fraction == 1.0
    with pytest.raises(ValueError, match="fraction"):
        DatasetSettings(fraction=0.0)


def test_trainers_pass_fraction_and_seed(monkeypatch, tmp_path):
    import lerobot_drail.training.run as run
    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.config import DatasetSettings, TrainConfig

    seen = {}
    inside = types.SimpleNamespace(actions=torch.zeros(1, 8))  # within the action bounds: no warning
    monkeypatch.setattr(run, "load_expert_transitions", lambda root, **kw: seen.update(kw) or inside)
    cfg = TrainConfig(task="ant_reach", seed=7, dataset=DatasetSettings(root=str(tmp_path), fraction=0.5))
    run.load_expert(cfg, get_task("ant_reach"), trim_at_success=True)
    assert seen["fraction"] == 0.5 and seen["fraction_seed"] == 7


def test_actions_outside_the_env_bounds_are_a_warning(monkeypatch, tmp_path, caplog):
    import logging

    import lerobot_drail.training.run as run
    from lerobot_drail.training.config import DatasetSettings, TrainConfig

    actions = torch.tensor([[0.5, -0.2], [3.0, 0.1]])  # maze's actions lie in [-1, 1]
    monkeypatch.setattr(
        run, "load_expert_transitions", lambda root, **kw: types.SimpleNamespace(actions=actions)
    )
    cfg = TrainConfig(task="maze", dataset=DatasetSettings(root=str(tmp_path)))
    with caplog.at_level(logging.WARNING, logger=run.__name__):
        run.load_expert(cfg, MAZE, trim_at_success=True)
    assert "leave the env's action bounds: action[0] in [0.5, 3] (env [-1, 1])" in caplog.text


def test_error_missing_root(tmp_path):
    with pytest.raises(DatasetError, match=r"no dataset at .*lerobot-drail-convert --task=maze"):
        load_expert_transitions(tmp_path / "nope", task=MAZE)
    assert not (tmp_path / "nope").exists()


def test_error_not_a_dataset(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"not a LeRobot v3 dataset \(no meta/info.json\)"):
        load_expert_transitions(tmp_path / "empty")


def test_error_wrong_version(tmp_path, synthetic_dataset):
    root = _copy(synthetic_dataset, tmp_path / "old")
    _edit_info(root, lambda info: info.update(codebase_version="v2.1"))
    with pytest.raises(DatasetError, match=r"codebase_version 'v2.1'"):
        load_expert_transitions(root)


def test_error_missing_features(tmp_path, synthetic_dataset):
    root = _copy(synthetic_dataset, tmp_path / "nofeat")
    _edit_info(root, lambda info: [info["features"].pop(k) for k in ("action", "next.success")])
    with pytest.raises(DatasetError, match=r"lacks the required feature\(s\) action, next.success"):
        load_expert_transitions(root)


def test_error_wrong_dims(tmp_path):
    root = tmp_path / "dim4"
    _write_dataset(root, [_episode(3, [2], obs_dim=4)], obs_dim=4)
    with pytest.raises(
        DatasetError, match=r"does not match task maze: observation.state has dim 4 where the env gives 6"
    ):
        load_expert_transitions(root, task=MAZE)
    assert load_expert_transitions(root).obs.shape == (3, 4)


def test_error_empty_after_trimming(tmp_path):
    root = tmp_path / "never"
    _write_dataset(root, [_episode(3, []), _episode(2, [])], obs_dim=6)
    with pytest.raises(DatasetError, match="no transitions left after trimming"):
        load_expert_transitions(root)
    assert len(load_expert_transitions(root, trim_at_success=False)) == 5


def test_error_non_finite(tmp_path):
    root = tmp_path / "nan"
    ep = _episode(3, [2])
    ep["obs"][1, 3] = np.nan
    _write_dataset(root, [ep], obs_dim=6)
    with pytest.raises(
        DatasetError, match=r"NaN/Inf values in observation.state \(1 frames, first at index 1\)"
    ):
        load_expert_transitions(root)


def test_error_incomplete(tmp_path, synthetic_dataset):
    root = _copy(synthetic_dataset, tmp_path / "partial")
    _edit_info(root, lambda info: info.update(total_frames=99))
    with pytest.raises(DatasetError, match="incomplete"):
        load_expert_transitions(root)


def test_dataset_error_is_value_error():
    assert issubclass(DatasetError, ValueError)


# --- CLI --------------------------------------------------------------------------------------


def _run_main(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        convert.main(argv)
        code = 0
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--task=nope"], "unknown task 'nope'"),
        (["--coverage=1.5"], "--coverage must be in (0, 1], got 1.5"),
        (["--coverage=0"], "--coverage must be in (0, 1], got 0"),
        (["--n_episodes=0"], "--n_episodes must be positive, got 0"),
        (["--n_episodes=-3"], "--n_episodes must be positive, got -3"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, args, message):
    root = tmp_path / "out"
    code, _, err = _run_main([f"--root={root}", *args], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert list(tmp_path.iterdir()) == []


def test_cli_parse_error(tmp_path, capsys):
    code, _, err = _run_main([f"--root={tmp_path / 'out'}", "--n_episodes=abc"], capsys)
    assert code == 2 and err.startswith("error: ") and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_cli_existing_root(maze_dataset, capsys):
    mtime = (maze_dataset.root / "meta" / "info.json").stat().st_mtime_ns
    code, _, err = _run_main([f"--root={maze_dataset.root}", "--n_episodes=1"], capsys)
    assert code == 2
    assert err.strip() == f"error: {maze_dataset.root} already exists; pass --overwrite=true to replace it"
    assert (maze_dataset.root / "meta" / "info.json").stat().st_mtime_ns == mtime


def test_cli_records_with_config_file(tmp_path, capsys):
    config = tmp_path / "convert.json"
    root = tmp_path / "maze"
    config.write_text(json.dumps({"task": "maze", "root": str(root), "n_episodes": 5, "coverage": 0.25}))
    code, out, err = _run_main([f"--config_path={config}", "--n_episodes=1", "--action_noise=0.1"], capsys)
    assert code == 0, err
    assert f"wrote {root}" in out and "episodes: 1" in out and "load_expert_transitions" in out
    card = (root / "README.md").read_text()
    assert "--coverage=0.25 --action_noise=0.1" in card and "lerobot_drail/maze_expert" in card
    assert load_expert_transitions(root, task=MAZE).n_episodes == 1
    assert _leftovers(tmp_path) == []


def test_cli_defaults():
    cfg = convert.ConvertConfig()
    assert convert.resolve_repo_id(cfg) == "lerobot_drail/maze_expert"
    assert convert.resolve_root(cfg).parts[-2:] == ("lerobot_drail", "maze_expert")
    assert convert.resolve_root(convert.ConvertConfig(root="~/x")) == Path("~/x").expanduser()


def test_cli_unknown_flag(tmp_path, capsys):
    code, _, err = _run_main([f"--root={tmp_path / 'out'}", "--bogus=1"], capsys)
    assert code == 2 and "unrecognized arguments: --bogus=1" in err
    assert list(tmp_path.iterdir()) == []


def test_run_cli_exit_codes(capsys):
    from lerobot_drail.scripts._cli import CommandError, run_cli

    def raising(exc: BaseException):
        def fn():
            raise exc

        return fn

    cases = [
        (KeyError("no such choice"), 2, "error: no such choice"),
        (FileNotFoundError("missing.yaml"), 2, "error: missing.yaml"),
        (ValueError("bad\nvalue"), 2, "error: bad value"),
        (CommandError("expert failed"), 1, "error: expert failed"),
        (SystemExit(1), 1, ""),  # a command's own exit code is kept
    ]
    for exc, code, message in cases:
        with pytest.raises(SystemExit) as e:
            run_cli(raising(exc), [])
        assert e.value.code == code
        assert capsys.readouterr().err.strip() == message
    with pytest.raises(ZeroDivisionError):  # bugs keep their traceback
        run_cli(raising(ZeroDivisionError()), [])


def test_card_template_errors(tmp_path, monkeypatch):
    from lerobot_drail.data import cards

    monkeypatch.setattr(cards, "cards_dir", lambda: tmp_path / "cards")
    with pytest.raises(FileNotFoundError, match=r"dataset card template .*maze.md"):
        record_expert_dataset(MAZE, tmp_path / "maze", REPO_ID, n_episodes=1)
    (tmp_path / "cards").mkdir()
    (tmp_path / "cards" / "maze.md").write_text("# {repo_id} {not_a_field}\n")
    with pytest.raises(ValueError, match=r"unknown placeholders \['not_a_field'\]"):
        record_expert_dataset(MAZE, tmp_path / "maze", REPO_ID, n_episodes=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cards"]


# --- tampered datasets: one error naming the file and the column, before anything is computed ---


def _data_path(root: Path) -> Path:
    return sorted((root / "data").glob("*/*.parquet"))[0]


def _episodes_path(root: Path) -> Path:
    return sorted((root / "meta" / "episodes").glob("*/*.parquet"))[0]


def _edit_parquet(path: Path, edit) -> None:
    import pyarrow.parquet as pq

    pq.write_table(edit(pq.read_table(path)), path)


def _set_column(name: str, make):
    """An edit replacing column `name` of a table by `make(values as numpy, table)`."""
    import pyarrow as pa

    def edit(table):
        column = table.column(name)
        values = np.array(column.to_pylist())
        new = make(values, table)
        new = new if isinstance(new, pa.Array) else pa.array(new)
        return table.set_column(table.schema.get_field_index(name), name, new)

    return edit


def _vectors(values: np.ndarray, dtype=np.float32):
    import pyarrow as pa

    values = np.asarray(values, dtype=dtype)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _float_lists(rows: list):
    import pyarrow as pa

    return pa.array([None if r is None else list(r) for r in rows], type=pa.list_(pa.float32()))


def _with_value(values: np.ndarray, row: int, col: int, value: float) -> np.ndarray:
    values = values.astype(np.float32)
    values[row, col] = value
    return values


TAMPERED = {
    # name: (file edited, its edit, file the error names, phrases of the error)
    "NaN action": (
        "data",
        _set_column("action", lambda v, t: _vectors(_with_value(v, 4, 1, np.nan))),
        "data",
        ["NaN/Inf values in action", "first at index 4"],
    ),
    "Inf state": (
        "data",
        _set_column("observation.state", lambda v, t: _vectors(_with_value(v, 7, 0, -np.inf))),
        "data",
        ["NaN/Inf values in observation.state", "first at index 7"],
    ),
    "float64 action": (
        "data",
        _set_column("action", lambda v, t: _vectors(v, np.float64)),
        "data",
        ["column action holds double values, but meta/info.json declares float32"],
    ),
    "int64 action": (
        "data",
        _set_column("action", lambda v, t: _vectors(v, np.int64)),
        "data",
        ["column action holds int64 values, but meta/info.json declares float32"],
    ),
    "action of 3 values": (
        "data",
        _set_column("action", lambda v, t: _vectors(np.pad(v, ((0, 0), (0, 1))))),
        "data",
        ["column action holds lists of 3 values, but meta/info.json declares shape (2,)"],
    ),
    "a state row of 4 values": (
        "data",
        _set_column(
            "observation.state", lambda v, t: _float_lists([r if i != 2 else r[:4] for i, r in enumerate(v)])
        ),
        "data",
        ["column observation.state (row group 0) holds 70 values for its 12 rows, not 6 per row"],
    ),
    "a missing action": (
        "data",
        _set_column("action", lambda v, t: _float_lists([None if i == 3 else r for i, r in enumerate(v)])),
        "data",
        ["column action (row group 0) holds 23 values for its 12 rows, not 2 per row"],
    ),
    "no action column": (
        "data",
        lambda t: t.remove_column(t.schema.get_field_index("action")),
        "data",
        ["lacks the column action that meta/info.json declares"],
    ),
    "no observation.state column": (
        "data",
        lambda t: t.remove_column(t.schema.get_field_index("observation.state")),
        "data",
        ["lacks the column observation.state that meta/info.json declares"],
    ),
    "no episode_index column": (
        "data",
        lambda t: t.remove_column(t.schema.get_field_index("episode_index")),
        "data",
        ["lacks the column episode_index that meta/info.json declares"],
    ),
    "an undeclared column": (
        "data",
        lambda t: t.append_column("observation.extra", pa.array(np.zeros(t.num_rows, dtype=np.float32))),
        "data",
        ["has the column observation.extra, which meta/info.json does not declare"],
    ),
    "a frame in another episode": (
        "data",
        _set_column("episode_index", lambda v, t: np.where(np.arange(len(v)) == 5, 0, v)),
        "data",
        ["column episode_index is 0 at frame 5", "meta/episodes places that frame in episode 1"],
    ),
    "index with a duplicate": (
        "data",
        _set_column("index", lambda v, t: np.where(np.arange(len(v)) == 6, 5, v)),
        "data",
        ["column index does not number the frames 0..11"],
    ),
    "episodes meta bounds": (
        "episodes",
        _set_column("dataset_to_index", lambda v, t: v + np.array([1, 0, 0])),
        "episodes",
        ["columns dataset_from_index / dataset_to_index do not tile the 12 frames"],
    ),
    "episodes meta of another episode": (
        "episodes",
        _set_column("episode_index", lambda v, t: v[::-1].copy()),
        "data",
        ["column episode_index is 0 at frame 0", "meta/episodes places that frame in episode 2"],
    ),
    "info: one more episode": (
        "info",
        lambda info: info.update(total_episodes=4),
        "info",
        ["declares 4 episodes but", "lists 3"],
    ),
    "info: more frames": (
        "info",
        lambda info: info.update(total_frames=13),
        "info",
        ["meta/info.json declares 13 frames but its data files hold 12"],
    ),
    "info: action shape": (
        "info",
        lambda info: info["features"]["action"].update(shape=[3]),
        "data",
        ["column action holds lists of 2 values, but meta/info.json declares shape (3,)"],
    ),
    "info: state dtype": (
        "info",
        lambda info: info["features"]["observation.state"].update(dtype="float64"),
        "data",
        ["column observation.state holds float values, but meta/info.json declares float64"],
    ),
    "info: a feature the data lacks": (
        "info",
        lambda info: info["features"].update({"observation.extra": {"dtype": "float32", "shape": [1]}}),
        "data",
        ["lacks the column observation.extra that meta/info.json declares"],
    ),
    "info: huge frame count": (
        "info",
        lambda info: info.update(total_frames=10**12),
        "info",
        ["declares 1000000000000 frames", "more than its data files'"],
    ),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_tampered_dataset_is_one_error_naming_file_and_column(case, tmp_path, synthetic_dataset):
    where, edit, named, phrases = TAMPERED[case]
    root = _copy(synthetic_dataset, tmp_path / "tampered")
    path = {"data": _data_path(root), "episodes": _episodes_path(root), "info": root / "meta" / "info.json"}
    if where == "info":
        _edit_info(root, edit)
    else:
        _edit_parquet(path[where], edit)
    with pytest.raises(DatasetError) as e:
        load_expert_transitions(root, trim_at_success=False)
    message = str(e.value)
    assert "\n" not in message and str(path[named]) in message, message
    for phrase in phrases:
        assert phrase in message, message


def test_tampered_dataset_stops_train_and_conversion_before_anything_is_written(
    tmp_path, synthetic_dataset, capsys
):
    from lerobot_drail.data.writer import write_atomically
    from lerobot_drail.scripts import train as train_cmd

    root = _copy(synthetic_dataset, tmp_path / "tampered")
    _edit_parquet(_data_path(root), TAMPERED["NaN action"][1])
    run = tmp_path / "run"
    argv = [
        "--config_path=configs/maze/bc.yaml",
        f"--dataset.root={root}",
        f"--output_dir={run}",
        "--epochs=1",
    ]
    with pytest.raises(SystemExit) as exc:
        train_cmd.main(argv)
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert exc.value.code == 2 and len(errors) == 1 and "Traceback" not in err, err
    assert str(_data_path(root)) in errors[0] and "NaN/Inf values in action" in errors[0]
    assert not (run / "checkpoints").exists() and not (run / "metrics.jsonl").exists()

    # A converter whose output does not pass the loaders' check never replaces anything.
    target = tmp_path / "converted"
    with pytest.raises(DatasetError, match="NaN/Inf values in action"):
        write_atomically(target, lambda tmp: shutil.copytree(root, tmp))
    assert not target.exists() and _leftovers(tmp_path) == []


def _with_page_field(path: Path, column: str, field: tuple, value: int) -> None:
    """Set `field` of the first data page header of `column` in the parquet file `path` to
    `value`, the header kept at its length (scripts/bench/fuzz_inputs.py's forger). A `field`
    starting with `DATA_HEADER` addresses the page's own data-page header, version 1 or 2 (pyarrow
    27 writes version 2 by default), so `(DATA_HEADER, 1)` is its value count."""
    from test_convert_original import _fuzz_inputs

    from lerobot_drail.data import parquet_pages as pp

    fuzz, data = _fuzz_inputs(), path.read_bytes()
    data_pages = (pp.DATA_PAGE, pp.DATA_PAGE_V2)
    page = next(
        p for c, p in fuzz.page_headers(data) if c.split(".")[0] == column and p.page_type in data_pages
    )
    if field[0] == DATA_HEADER:
        header = pp.DATA_PAGE_HEADER if page.page_type == pp.DATA_PAGE else pp.DATA_PAGE_HEADER_V2
        field = (header, *field[1:])
    fields = {**page.fields}
    fuzz._set(fields, field, value)
    path.write_bytes(fuzz.replace_page_header(data, page, fields))


DATA_HEADER = "data page header"


def _with_chunk_field(path: Path, column: str, field: int, value: int) -> None:
    """Set `field` of the ColumnMetaData of `column` (row group 0) in the footer of `path`."""
    from test_convert_original import _fuzz_inputs

    fuzz = _fuzz_inputs()

    def edit(footer: dict) -> None:
        leaf = [name.split(".")[0] for name in fuzz._leaf_names(footer)].index(column)
        fuzz._set(footer, (4, 0, 1, leaf, 3, field), value)

    path.write_bytes(fuzz.replace_footer(path.read_bytes(), edit))


HOSTILE_PAGES = {
    # name: (edit of the data file, phrases of the error)
    "a page decompressing to 1 GiB": (
        lambda path: _with_page_field(path, "action", (2,), 1 << 30),
        [
            "column action (row group 0) has pages declaring 10737418",
            "more than its 10 values in ",
            " bytes can take",
        ],
    ),
    "a page of 2^30 values": (
        lambda path: _with_page_field(path, "action", (DATA_HEADER, 1), 1 << 30),
        ["column action (row group 0) has pages holding 1073741824 values but declares 10"],
    ),
    "a page past its chunk": (
        lambda path: _with_page_field(path, "observation", (3,), 1 << 20),
        ["column observation.state (row group 0) has a page at byte", "past its chunk's end"],
    ),
    "a chunk of 2^40 values": (
        lambda path: _with_chunk_field(path, "action", 5, 1 << 40),
        ["column action (row group 0) holds 1099511627776 values for its 5 rows, not 2 per row"],
    ),
    "a chunk past the file's end": (
        lambda path: _with_chunk_field(path, "index", 7, 1 << 40),
        ["column index (row group 0) declares bytes", "outside the file's"],
    ),
}


@pytest.mark.parametrize("case", list(HOSTILE_PAGES))
def test_parquet_declaring_more_than_it_holds_is_refused_before_decoding(case, tmp_path, synthetic_dataset):
    edit, phrases = HOSTILE_PAGES[case]
    root = _copy(synthetic_dataset, tmp_path / "hostile")
    edit(_data_path(root))
    with pytest.raises(DatasetError) as e:
        load_expert_transitions(root, trim_at_success=False)
    message = str(e.value)
    assert "\n" not in message and message.startswith(f"refusing {_data_path(root)}: "), message
    for phrase in phrases:
        assert phrase in message, message
