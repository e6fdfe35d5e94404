"""Walker2d task and PPO on the env reward (the RL-expert trainer): learning, exact resume."""

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch
from factories import assert_resumes_exactly, parse_train_config
from safetensors.torch import load_file

from lerobot_drail.blocks.nn import RunningMeanStd
from lerobot_drail.data.record import keeps_episode
from lerobot_drail.data.writer import Episode
from lerobot_drail.experts import MissingExpertError, PolicyExpert, export_expert
from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.walker import WalkerEnv
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.online import train
from lerobot_drail.training.ppo import scale_by_return_std


def walker_config(output_dir, **overrides) -> TrainConfig:
    args = {
        "output_dir": str(output_dir),
        "total_env_steps": 20 * 8 * 128,
        "policy.hidden_dims": "[64,64]",
        "policy.optimizer_lr": 0.001,
        "ppo.n_envs": 8,
        "ppo.n_steps": 128,
        "ppo.n_minibatches": 4,
        "ppo.n_epochs": 10,
        "save_every_env_steps": 8 * 8 * 128,
        "eval.n_episodes": 2,
        "eval.n_envs": 2,
        "eval.every_env_steps": 0,
        "progress": "false",
    }
    return parse_train_config("configs/walker/expert_ppo.yaml", args | overrides)


def test_walker_matches_gymnasium_walker2d():
    task = get_task("walker")
    assert (task.obs_dim, task.action_dim, task.horizon, task.success_metric) == (17, 6, 1000, False)
    ours, ref = WalkerEnv(), gym.make("Walker2d-v5").unwrapped
    obs, info = ours.reset(seed=0)
    assert obs.shape == (17,) and obs.dtype == np.float32 and info["is_success"] is False
    ref.reset(seed=0)
    ref.set_state(ours.walker.data.qpos.copy(), ours.walker.data.qvel.copy())
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-1, 1, 6).astype(np.float32)
        obs, reward, terminated, _, info = ours.step(action)
        ref_obs, ref_reward, ref_terminated, _, _ = ref.step(action)
        np.testing.assert_allclose(obs, ref_obs, rtol=1e-6, atol=1e-6)
        assert reward == pytest.approx(ref_reward) and terminated == ref_terminated
        assert info["is_success"] is False


def test_walker_state_resumes_exactly():
    assert_resumes_exactly(WalkerEnv, 40, seed=3, action_seed=1)


def test_demonstrations_keep_only_full_episodes_above_the_return_floor():
    task = get_task("walker")

    def episode(length: int, reward: float) -> Episode:
        return Episode(
            np.zeros((length, 17), np.float32),
            np.zeros((length, 6), np.float32),
            np.full(length, reward, np.float32),
            np.zeros(length, bool),
        )

    assert keeps_episode(task, episode(1000, 5.1))
    assert not keeps_episode(task, episode(1000, 4.9))  # return 4900
    assert not keeps_episode(task, episode(999, 6.0))  # fell before the horizon


def test_return_std_scaling_hand_computed():
    rewards = torch.tensor([[1.0], [2.0]])
    done = torch.tensor([[0.0], [1.0]])
    running, norm = torch.zeros(1), RunningMeanStd((), epsilon=0.0, clip=None)
    scaled = scale_by_return_std(rewards, done, running, norm, gamma=0.5)
    # returns seen: 1, then 0.5 * 1 + 2 = 2.5; their variance after each update: 0 then 0.5625
    assert scaled[0, 0].item() == pytest.approx(1.0 / (1e-8) ** 0.5, rel=1e-3)
    assert scaled[1, 0].item() == pytest.approx(2.0 / 0.75, rel=1e-6)
    assert running.item() == 0.0  # reset at the episode end


def test_ppo_on_env_reward_learns_and_resumes_exactly(tmp_path):
    torch.manual_seed(0)
    full = train(walker_config(tmp_path / "full"))
    metrics = [json.loads(line) for line in (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()]
    returns = [m["train_env_return"] for m in metrics if "train_env_return" in m]
    # An untrained walker falls at once (return about 0); PPO on the reward gets it moving.
    assert returns[-1] > returns[0] + 50, returns
    assert "disc_loss" not in metrics[0] and "policy_loss" in metrics[0]
    assert not (full.checkpoint / "reward_model").exists()
    summary = json.loads((full.checkpoint / "pretrained_model" / "training_summary.json").read_text())
    assert summary["method"] == "ppo" and summary["dataset"] is None

    interrupted = tmp_path / "interrupted"
    shutil.copytree(tmp_path / "full", interrupted, symlinks=True)
    shutil.rmtree(interrupted / "checkpoints" / "000020480")
    (interrupted / "checkpoints" / "last").unlink()
    (interrupted / "checkpoints" / "last").symlink_to("000016384")
    resumed = train(walker_config(interrupted, resume="true"))
    a = load_file(str(full.checkpoint / "pretrained_model" / "model.safetensors"))
    b = load_file(str(resumed.checkpoint / "pretrained_model" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)

    # Fine-tuning starts from the run's policy and statistics; at a negligible learning rate
    # only the statistics move.
    tuned = train(
        walker_config(
            tmp_path / "tuned",
            init_from=str(full.checkpoint),
            total_env_steps=8 * 128,
            **{"policy.optimizer_lr": 1e-12},
        )
    )
    c = load_file(str(tuned.checkpoint / "pretrained_model" / "model.safetensors"))
    for k in a:
        if not k.startswith("obs_normalizer."):
            torch.testing.assert_close(c[k], a[k], rtol=0, atol=1e-9)
    assert c["obs_normalizer.count"].item() == pytest.approx(a["obs_normalizer.count"].item() + 8 * 128)
    tuned_state = load_file(str(tuned.checkpoint / "training_state" / "loop_tensors.safetensors"))
    full_state = load_file(str(full.checkpoint / "training_state" / "loop_tensors.safetensors"))
    assert tuned_state["env_return.count"].item() == pytest.approx(
        full_state["env_return.count"].item() + 8 * 128
    )
    with pytest.raises(ValueError, match="does not match"):
        train(
            walker_config(
                tmp_path / "narrow", init_from=str(full.checkpoint), **{"policy.hidden_dims": "[32]"}
            )
        )
    with pytest.raises(FileNotFoundError, match="neither a checkpoint"):
        train(walker_config(tmp_path / "nowhere", init_from=str(tmp_path)))

    # The exported policy acts as the task's expert.
    dest = export_expert("walker", full.checkpoint, {"env_steps": full.env_steps}, dest=tmp_path / "expert")
    expert = get_task("walker").make_expert(path=dest)
    assert isinstance(expert, PolicyExpert)
    env = WalkerEnv()
    obs, _ = env.reset(seed=0)
    action = expert.act(obs)
    assert action.shape == (6,) and np.isfinite(action).all()
    with pytest.raises(MissingExpertError, match="expert_ppo.yaml"):
        get_task("walker").make_expert(path=tmp_path / "nowhere")


def test_convert_records_walker_demonstrations_with_the_shipped_expert(tmp_path, capsys):
    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.scripts import convert

    root = tmp_path / "walker"
    convert.main([f"--root={root}", "--task=walker", "--n_episodes=1", "--min_return=4800"])
    assert "kept 1 of 1 episodes (full length, return above 4800)" in capsys.readouterr().out
    data = load_expert_transitions(root, task=get_task("walker"), trim_at_success=False)
    assert len(data) == 1000 and data.n_episodes == 1
    card = (root / "README.md").read_text()
    assert "--min_return=4800" in card and "return above\n  4800" in card


def test_min_return_is_refused_for_tasks_without_a_floor(tmp_path, capsys):
    from lerobot_drail.scripts import convert

    with pytest.raises(SystemExit) as e:
        convert.main([f"--root={tmp_path / 'out'}", "--task=maze", "--min_return=1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "--min_return applies to return-judged tasks" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_lean_batched_env_matches_the_gymnasium_envs_bit_for_bit():
    from lerobot_drail.tasks.base import BatchedEnv
    from lerobot_drail.tasks.walker import WalkerBatchedEnv

    task, n = get_task("walker"), 6

    def shorten(runner):  # half the envs end by truncation after 40 steps, so both kinds of end occur
        for env in runner.envs[::2]:
            env.horizon = 40
        return runner

    lean = shorten(task.make_batched_env(n))
    assert isinstance(lean, WalkerBatchedEnv)
    generic = shorten(BatchedEnv([task.build_env() for _ in range(n)]))
    assert np.array_equal(lean.reset(seed=11), generic.reset(seed=11))
    rng = np.random.default_rng(0)
    falls = truncations = 0
    for step in range(600):
        # Mostly small torques (the walker stays up for a while), sometimes large ones (it falls).
        scale = 0.3 if step % 100 < 70 else 1.5
        actions = rng.normal(0, scale, (n, 6)).astype(np.float32)
        a, b = lean.step(actions), generic.step(actions)
        for field in ("obs", "reward", "terminated", "truncated", "success", "final_obs"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (step, field)
        falls += int(a.terminated.sum())
        truncations += int(a.truncated.sum())
        if step == 300:  # states cross over both ways and continue exactly
            state_a, state_b = json_round_trip(lean.get_state()), json_round_trip(generic.get_state())
            assert state_a == state_b
            lean, generic = (
                shorten(task.make_batched_env(n)),
                shorten(BatchedEnv([task.build_env() for _ in range(n)])),
            )
            assert np.array_equal(lean.set_state(state_b), generic.set_state(state_a))
    assert falls > 10 and truncations > 10
    assert json_round_trip(lean.get_state()) == json_round_trip(generic.get_state())


def json_round_trip(value):
    return json.loads(json.dumps(value))
