"""Shared fixtures: everything offline, one small Maze expert dataset per session."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import torch  # noqa: E402

import lerobot_drail  # noqa: E402, F401
from lerobot_drail.tasks import get_task  # noqa: E402

torch.set_num_threads(1)

# Test files that start Ray (an embedded one, or a cluster with `ray start`) run on one worker.
RAY_FILES = {"test_sweep.py", "test_sweep_cluster.py"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """With pytest-xdist (`-n 2 --dist loadgroup`, as scripts/test.sh runs it) each test file runs
    whole on one worker, so its module fixtures are built once; the Ray files share one worker."""
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("ray" if name in RAY_FILES else name))


@pytest.fixture(scope="session")
def maze_task():
    return get_task("maze")


@pytest.fixture(scope="session")
def maze_dataset(tmp_path_factory, maze_task) -> Path:
    """20 successful Maze expert episodes (about 2k frames) as a LeRobotDataset."""
    from lerobot_drail.data.record import record_expert_dataset

    root = tmp_path_factory.mktemp("datasets") / "maze_expert"
    record_expert_dataset(maze_task, root, repo_id="test/maze_expert", n_episodes=20, seed=0)
    return root
