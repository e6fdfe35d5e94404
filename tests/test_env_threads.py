"""Batched envs stepped on several threads: the same results as on one, for every runner."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from test_train import tiny_config

from lerobot_drail.runs.checkpoint import reproducible_metrics
from lerobot_drail.tasks.registry import get_task
from lerobot_drail.training.online import train

FIELDS = ("obs", "reward", "terminated", "truncated", "success", "final_obs")

# (task, envs, steps, short horizon): enough steps that episodes end in several envs.
CASES = [
    ("maze", 7, 300, 60),
    ("walker", 5, 200, 40),
    ("ant_reach", 5, 120, 30),
    ("fetch_push", 5, 120, 30),
    ("fetch_pick", 5, 120, 30),
    ("hand_rotate", 3, 60, 20),
    ("sine", 5, 120, 30),
    ("car_racing", 3, 40, 15),
]


def shorten(runner, horizon: int):
    for env in runner.envs[::2]:
        env.unwrapped.horizon = horizon
    return runner


@pytest.mark.parametrize(("name", "n", "steps", "horizon"), CASES, ids=[c[0] for c in CASES])
def test_threaded_runner_matches_one_thread(name, n, steps, horizon):
    task = get_task(name)
    one = shorten(task.make_batched_env(n), horizon)
    many = shorten(task.make_batched_env(n, threads=3), horizon)
    assert type(one) is type(many) and many.threads == 3 and one.threads == 1
    assert np.array_equal(one.reset(seed=5), many.reset(seed=5))
    rng = np.random.default_rng(0)
    low, high = one.single_action_space.low, one.single_action_space.high
    ends = 0
    for step in range(steps):
        actions = rng.uniform(low, high, (n, *low.shape)).astype(np.float32)
        a, b = one.step(actions), many.step(actions)
        for field in FIELDS:
            assert np.array_equal(getattr(a, field), getattr(b, field)), (step, field)
        ends += int((a.terminated | a.truncated).sum())
    assert ends >= n // 2
    assert json.dumps(one.get_state()) == json.dumps(many.get_state())
    one.close()
    many.close()


def test_more_threads_than_envs_and_bad_thread_counts():
    task = get_task("maze")
    runner = task.make_batched_env(2, threads=8)
    assert runner.threads == 2
    runner.close()
    with pytest.raises(ValueError, match="threads must be positive"):
        task.make_batched_env(2, threads=0)


def test_training_with_env_threads_is_the_same_run(maze_dataset, tmp_path):
    one = train(tiny_config(maze_dataset, tmp_path / "one"))
    two = train(tiny_config(maze_dataset, tmp_path / "two", env_threads="2"))
    a = load_file(str(one.checkpoint / "pretrained_model" / "model.safetensors"))
    b = load_file(str(two.checkpoint / "pretrained_model" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert reproducible_metrics(tmp_path / "one" / "metrics.jsonl") == reproducible_metrics(
        tmp_path / "two" / "metrics.jsonl"
    )
