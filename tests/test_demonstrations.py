"""Demonstrations of a gym: task from anywhere: a LeRobot dataset checked against the env before
training, and episodes recorded from a trained policy (`--source=policy:`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lerobot_drail.data.load import actions_outside_bounds, describe_names, load_expert_transitions
from lerobot_drail.scripts import convert as convert_cmd
from lerobot_drail.scripts import train as train_cmd
from lerobot_drail.tasks import get_task

PENDULUM = "gym:InvertedPendulum-v5"
SHORT = ["--env_options={max_episode_steps: 40}"]


def run_cli(main, argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code, captured.out, captured.err


@pytest.fixture(scope="module")
def sine_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "sine"
    convert_cmd.main(["--task=sine", "--n_episodes=2", f"--root={root}"])
    return root


@pytest.fixture(scope="module")
def pendulum_policy(tmp_path_factory):
    """PPO on InvertedPendulum-v5's reward for 512 steps (40-step episodes): a trained checkpoint."""
    run = tmp_path_factory.mktemp("runs") / "pendulum_ppo"
    train_cmd.main(
        [
            "--config=gym/expert_ppo",
            "--total_env_steps=512",
            "--ppo.n_envs=2",
            "--ppo.n_steps=128",
            "--eval.n_episodes=2",
            "--eval.n_envs=2",
            f"--output_dir={run}",
            "--progress=false",
            *SHORT,
        ]
    )
    return run


def test_a_dataset_of_another_env_is_refused_before_training_naming_each_mismatch(
    tmp_path, capsys, sine_dataset
):
    run = tmp_path / "run"
    code, _, err = run_cli(
        train_cmd.main,
        [
            "--config=gym/drail",
            "--task=gym:Hopper-v5",
            f"--dataset.root={sine_dataset}",
            f"--output_dir={run}",
        ],
        capsys,
    )
    assert code == 2 and "Traceback" not in err
    assert "does not match task gym:Hopper-v5" in err
    assert "observation.state has dim 1 where the env gives 11 (observation (11))" in err
    assert "action has dim 1 where the env takes 3 (action (3))" in err
    assert not run.exists()


def test_dataset_check_messages():
    assert (
        describe_names(("observation_0", "observation_1", "desired_goal_0"))
        == "observation (2) + desired_goal (1)"
    )
    assert describe_names(("x", "y")) == "x, y"
    low, high = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    assert actions_outside_bounds(np.array([[0.5, -1.0], [1.0, 0.2]]), low, high) is None
    message = actions_outside_bounds(np.array([[0.5, -3.0], [1.0, 0.2]]), low, high)
    assert (
        message is not None
        and "action[1] in [-3, 0.2] (env [-1, 1])" in message
        and "action[0]" not in message
    )


def test_recording_a_trained_policy_reproduces_its_evaluation(tmp_path, capsys, pendulum_policy):
    """The recorded episodes are the policy's: the same seeds give the returns its evaluation
    reports, the task and options come from the checkpoint, and a rerun is identical."""
    from lerobot_drail.runs.checkpoint import load_policy
    from lerobot_drail.runs.evaluation import evaluate_policy

    root = tmp_path / "demos"
    code, out, err = run_cli(
        convert_cmd.main,
        [f"--source=policy:{pendulum_policy}", "--n_episodes=3", "--seed=7", f"--root={root}"],
        capsys,
    )
    assert code == 0, err
    assert "episodes: 3 kept of 3 (every episode)" in out
    task = get_task(PENDULUM, {"max_episode_steps": 40})
    demos = load_expert_transitions(root, task=task, trim_at_success=False)
    assert demos.n_episodes == 3 and demos.obs.shape[1] == 4

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 3
    card = (root / "README.md").read_text()
    assert f"--source=policy:{pendulum_policy}" in card and "--seed=7" in card and "horizon 40" in card

    policy, pre, post, _ = load_policy(pendulum_policy)
    evaluated = evaluate_policy(
        policy, task, n_episodes=3, seed=7, n_envs=1, preprocessor=pre, postprocessor=post
    )
    recorded = [float(r) for r in card.split("| episode returns | ")[1].split(" |")[0].split(", ")]
    assert recorded == pytest.approx([round(e["sum_reward"], 1) for e in evaluated["per_episode"]], abs=0.051)

    again = tmp_path / "again"
    convert_cmd.main([f"--source=policy:{pendulum_policy}", "--n_episodes=3", "--seed=7", f"--root={again}"])
    assert np.array_equal(load_expert_transitions(again, trim_at_success=False).actions, demos.actions)


def test_the_return_filter_keeps_only_better_episodes(tmp_path, capsys, pendulum_policy):
    """Attempt k is reset with seed k in both recordings, so the filtered one keeps exactly the
    unfiltered episodes whose return (InvertedPendulum's: its length) is above the floor."""
    every = load_expert_transitions(_record(tmp_path / "all", pendulum_policy, capsys), trim_at_success=False)
    lengths = np.bincount(every.episode_index.numpy()).tolist()
    floor = sorted(lengths)[-2] - 0.5  # the two best of four attempts pass
    kept = tmp_path / "kept"
    code, out, err = run_cli(
        convert_cmd.main,
        [f"--source=policy:{pendulum_policy}", "--n_episodes=2", f"--min_return={floor}", f"--root={kept}"],
        capsys,
    )
    assert code == 0, err
    returns = np.bincount(load_expert_transitions(kept, trim_at_success=False).episode_index.numpy()).tolist()
    assert returns == [n for n in lengths if n > floor][:2] and f"have a return above {floor:g}" in out

    # Too high a floor: one error line (exit 1), nothing written.
    nothing = tmp_path / "nothing"
    code, _, err = run_cli(
        convert_cmd.main,
        [f"--source=policy:{pendulum_policy}", "--n_episodes=2", "--min_return=1000", f"--root={nothing}"],
        capsys,
    )
    assert code == 1 and "have a return above 1000" in err and not nothing.exists()


def test_recording_refuses_what_cannot_work(tmp_path, capsys, pendulum_policy):
    cases = [
        (["--task=gym:Hopper-v5"], "contradicts policy"),
        (["--action_noise=0.1"], "--action_noise apply to recording the scripted expert"),
        (["--require_success=true"], "has no success metric"),
        (["--torch_threads=0"], "--torch_threads must be >= 1"),
    ]
    for extra, message in cases:
        code, _, err = run_cli(
            convert_cmd.main,
            [f"--source=policy:{pendulum_policy}", f"--root={tmp_path / 'x'}", *extra],
            capsys,
        )
        assert code == 2 and message in err, (extra, err)
    code, _, err = run_cli(convert_cmd.main, [f"--source=policy:{tmp_path / 'missing'}"], capsys)
    assert code == 2 and "does not exist" in err
    assert not (tmp_path / "x").exists()


def test_the_policy_acts_on_the_requested_torch_threads(tmp_path, capsys, pendulum_policy, monkeypatch):
    """--torch_threads (default 1) while recording; the process's own count comes back after."""
    from lerobot_drail.runs import demonstrator

    seen: list[int] = []
    act = demonstrator.PolicyDemonstrator.act

    def counting_act(self, obs):
        seen.append(torch.get_num_threads())
        return act(self, obs)

    monkeypatch.setattr(demonstrator.PolicyDemonstrator, "act", counting_act)
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        _record(tmp_path / "default", pendulum_policy, capsys, n_episodes=1)
        assert set(seen) == {1} and torch.get_num_threads() == 2
        seen.clear()
        code, _, err = run_cli(
            convert_cmd.main,
            [
                f"--source=policy:{pendulum_policy}",
                "--n_episodes=1",
                "--torch_threads=2",
                f"--root={tmp_path / 'two'}",
            ],
            capsys,
        )
        assert code == 0, err
        assert set(seen) == {2}
    finally:
        torch.set_num_threads(previous)


def _record(root, policy, capsys, n_episodes: int = 4):
    code, _, err = run_cli(
        convert_cmd.main,
        [f"--source=policy:{policy}", f"--n_episodes={n_episodes}", f"--root={root}"],
        capsys,
    )
    assert code == 0, err
    return root
