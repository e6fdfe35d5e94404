"""Evaluation: determinism, eval_info schema, success detection, checkpoint loading, the LeRobot
env registration and LeRobot's own `lerobot-eval` on a random-weight PPO checkpoint."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from factories import make_run_checkpoint, random_ppo  # noqa: E402
from lerobot.envs.configs import EnvConfig  # noqa: E402
from torch import nn  # noqa: E402

import lerobot_drail  # noqa: E402, F401
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy  # noqa: E402
from lerobot_drail.runs.checkpoint import load_policy  # noqa: E402
from lerobot_drail.runs.evaluation import evaluate_policy  # noqa: E402
from lerobot_drail.tasks import get_task  # noqa: E402
from lerobot_drail.tasks.maze import MazeExpert  # noqa: E402

MAZE = get_task("maze")


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    import huggingface_hub.constants

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)


def goal_seeking_ppo(eps: float = 0.01, kp: float = 10.0, kd: float = 1.0) -> PPOPolicy:
    """A PPO actor with hand-set weights: a = kp (goal - pos) - kd vel (tanh layers kept in their
    linear range). It reaches goals in sight within tens of steps, which keeps episodes short."""
    policy = random_ppo(stochastic=False)
    trunks = policy.trunks
    with torch.no_grad():
        for t in [*trunks.weights, *trunks.biases, policy.action_head.weight, policy.action_head.bias]:
            t.zero_()
        w1, w2 = trunks.weights  # (2 trunks, fan_in, fan_out); trunk 0 is the actor
        for d in range(2):
            w1[0, 4 + d, d], w1[0, d, d], w1[0, 2 + d, 2 + d] = eps, -eps, eps
            policy.action_head.weight[d, d] = kp / eps
            policy.action_head.weight[d, 2 + d] = -kd / eps
        for j in range(4):
            w2[0, j, j] = 1.0
    return policy


class ExpertPolicy(nn.Module):
    """The noiseless scripted Maze expert behind LeRobot's batched `select_action` API.

    Rows are matched to episodes by their goal (continuous, different in every episode).
    """

    def __init__(self) -> None:
        super().__init__()
        self.env = MAZE.make_env()
        self.experts: dict[tuple[float, float], MazeExpert] = {}
        self.batch_sizes: list[int] = []

    def reset(self) -> None:
        self.experts = {}

    def select_action(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        obs = batch["observation.state"].numpy()
        self.batch_sizes.append(len(obs))
        actions = []
        for row in obs:
            key = (float(row[4]), float(row[5]))
            if key not in self.experts:
                self.experts[key] = MazeExpert(action_noise=0.0, seed=0)
                self.experts[key].reset(self.env, row)
            actions.append(self.experts[key].act(row))
        return torch.from_numpy(np.stack(actions))


class ZeroPolicy(nn.Module):
    def reset(self) -> None:
        pass

    def select_action(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.zeros(len(batch["observation.state"]), 2)


# --- evaluate_policy ---------------------------------------------------------------------------


def test_eval_info_schema_and_expert_success():
    policy = ExpertPolicy()
    info = evaluate_policy(policy, MAZE, n_episodes=6, seed=1000, n_envs=3)
    assert set(info) >= {"per_task", "per_group", "overall", "per_episode", "eval_settings"}
    task_info = info["per_task"][0]
    assert task_info["task_group"] == "drail_maze" and task_info["task_id"] == 0
    assert set(task_info["metrics"]) >= {"sum_rewards", "max_rewards", "successes", "video_paths"}
    assert len(task_info["metrics"]["successes"]) == 6
    assert set(info["per_group"]["drail_maze"]) >= {
        "avg_sum_reward",
        "avg_max_reward",
        "pc_success",
        "n_episodes",
    }
    overall = info["overall"]
    assert set(overall) >= {
        "avg_sum_reward",
        "avg_max_reward",
        "pc_success",
        "n_episodes",
        "eval_s",
        "eval_ep_s",
        "video_paths",
    }
    assert overall["n_episodes"] == 6
    assert overall["pc_success"] >= 80.0
    episodes = info["per_episode"]
    assert [e["episode_ix"] for e in episodes] == list(range(6))
    assert [e["seed"] for e in episodes] == list(range(1000, 1006))
    assert all(
        set(e) >= {"episode_ix", "seed", "success", "sum_reward", "max_reward", "length"} for e in episodes
    )
    # Maze ends the episode on success, so successful episodes are shorter than the horizon.
    assert all(e["length"] < MAZE.horizon for e in episodes if e["success"])
    settings = info["eval_settings"]
    assert settings["task"] == "maze" and settings["n_episodes"] == 6 and settings["seed"] == 1000
    assert settings["options"] == {"coverage": 1.0}
    json.dumps(info)  # JSON-serialisable
    # One batched call per step: 3 envs in the first call, never more than n_envs.
    assert policy.batch_sizes[0] == 3 and max(policy.batch_sizes) == 3


def test_zero_action_policy_never_succeeds():
    info = evaluate_policy(ZeroPolicy(), MAZE, n_episodes=4, seed=1000, n_envs=4)
    assert info["overall"]["pc_success"] == 0.0
    assert all(e["length"] == MAZE.horizon for e in info["per_episode"])


def test_results_do_not_depend_on_n_envs():
    policy = random_ppo(stochastic=False)
    runs = [evaluate_policy(policy, MAZE, n_episodes=5, seed=7, n_envs=n)["per_episode"] for n in (1, 2, 5)]
    assert runs[0] == runs[1] == runs[2]
    expert = [
        evaluate_policy(ExpertPolicy(), MAZE, n_episodes=4, seed=3, n_envs=n)["per_episode"] for n in (1, 3)
    ]
    assert expert[0] == expert[1]


def test_stochastic_policy_is_reproducible_and_isolates_rng():
    policy = random_ppo(stochastic=True)
    policy.train()
    torch.manual_seed(123)
    rng_state = torch.get_rng_state()
    threads = torch.get_num_threads()
    a = evaluate_policy(policy, MAZE, n_episodes=3, seed=11, n_envs=3)
    b = evaluate_policy(policy, MAZE, n_episodes=3, seed=11, n_envs=3)
    c = evaluate_policy(policy, MAZE, n_episodes=3, seed=12, n_envs=3)
    assert a["per_episode"] == b["per_episode"]
    assert a["per_episode"] != c["per_episode"]
    assert a["eval_settings"]["stochastic"] is True
    assert torch.equal(torch.get_rng_state(), rng_state)  # caller's RNG untouched
    assert policy.training  # mode restored
    assert torch.get_num_threads() == threads


def test_processors_are_applied():
    seen = []

    def pre(batch):
        seen.append(sorted(batch))
        return batch

    info = evaluate_policy(
        ExpertPolicy(),
        MAZE,
        n_episodes=2,
        seed=1000,
        n_envs=2,
        preprocessor=pre,
        postprocessor=lambda a: a * 0,
    )
    assert info["overall"]["pc_success"] == 0.0
    assert seen and "observation.state" in seen[0]


def test_video_of_first_episode(tmp_path):
    info = evaluate_policy(
        ExpertPolicy(), MAZE, n_episodes=2, seed=1003, n_envs=2, video_dir=tmp_path, n_videos=1
    )
    video = tmp_path / "eval_episode_0.mp4"
    assert info["overall"]["video_paths"] == [str(video)]
    assert video.stat().st_size > 1000
    assert not (tmp_path / "eval_episode_1.mp4").exists()


def test_bad_arguments():
    with pytest.raises(ValueError):
        evaluate_policy(ZeroPolicy(), MAZE, n_episodes=0)
    with pytest.raises(ValueError, match="video_dir"):
        evaluate_policy(ZeroPolicy(), MAZE, n_episodes=1, n_videos=1)


# --- load_policy ---------------------------------------------------------------------------------


def test_load_policy_accepts_every_checkpoint_form(tmp_path):
    original = make_run_checkpoint(tmp_path / "run")
    step = (tmp_path / "run" / "checkpoints" / "000001000").resolve()
    forms = [
        "run",
        "run/checkpoints/last",
        "run/checkpoints/000001000",
        "run/checkpoints/last/pretrained_model",
    ]
    for form in forms:
        policy, pre, post, ckpt_dir = load_policy(str(tmp_path / form))
        assert ckpt_dir == step
        assert not policy.training
        for key, value in original.state_dict().items():
            assert torch.equal(policy.state_dict()[key], value), key
        out = post(policy.select_action(pre({"observation.state": torch.zeros(3, 6)})))
        assert out.shape == (3, 2)


def test_load_policy_without_processors_falls_back(tmp_path):
    make_run_checkpoint(tmp_path / "run")
    pretrained = tmp_path / "run" / "checkpoints" / "000001000" / "pretrained_model"
    for f in pretrained.glob("policy_*processor*"):
        f.unlink()
    policy, pre, post, _ = load_policy(str(pretrained))
    assert post(policy.select_action(pre({"observation.state": torch.zeros(2, 6)}))).shape == (2, 2)


def test_load_policy_missing(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_policy(str(tmp_path / "nope"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="not a checkpoint"):
        load_policy(str(tmp_path / "empty"))


# --- LeRobot registration --------------------------------------------------------------------------


def test_lerobot_env_registration():
    assert "drail_maze" in EnvConfig.get_known_choices()
    cfg = EnvConfig.get_choice_class("drail_maze")()
    assert cfg.type == "drail_maze" and cfg.gym_id == "lerobot_drail/Maze-v0" and cfg.fps == MAZE.fps
    assert cfg.features["agent_pos"].shape == (6,) and cfg.features["action"].shape == (2,)
    assert cfg.features_map == {"action": "action", "agent_pos": "observation.state"}
    assert cfg.gym_kwargs["render_mode"] == "rgb_array"

    env = gym.make("lerobot_drail/Maze-v0")
    obs, info = env.reset(seed=0, options={"lerobot_new_rollout": True})
    assert (
        set(obs) == {"agent_pos"} and obs["agent_pos"].dtype == np.float32 and obs["agent_pos"].shape == (6,)
    )
    assert env.observation_space["agent_pos"].shape == (6,)
    assert info["is_success"] is False
    assert env.get_wrapper_attr("_max_episode_steps") == MAZE.horizon
    assert env.get_wrapper_attr("task") == env.get_wrapper_attr("task_description") == MAZE.description
    assert env.unwrapped.render_mode == "rgb_array"
    obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert "is_success" in info and obs["agent_pos"].shape == (6,)
    env.close()

    # LeRobot 0.7 builds it from `sim_settings()` (its `gym` integration, no autoreset).
    from lerobot.envs import make_env

    vec = make_env(cfg, n_envs=2, use_async_envs=False)["maze"][0]
    assert vec.call("_max_episode_steps") == (MAZE.horizon, MAZE.horizon)
    names = {f.name: f for f in vec.descriptor.features}
    assert names["observation.state"].shape == (6,) and names["observation.state"].names == MAZE.obs_names
    assert vec.descriptor.action_feature.names == MAZE.action_names
    obs, info = vec.reset(seed=0)
    raw, _ = MAZE.make_env(**MAZE.train_options).reset(seed=0)
    np.testing.assert_array_equal(obs["observation.state"][0], raw)
    assert info["task"] == (MAZE.description, MAZE.description)
    assert obs["observation.images.render"].dtype == np.uint8 and len(vec.render()) == 2
    vec.close()


@pytest.mark.skipif(
    shutil.which("lerobot-eval", path=str(Path(sys.executable).parent)) is None, reason="no lerobot-eval"
)
def test_lerobot_eval_matches_evaluate_policy(tmp_path):
    """LeRobot's own evaluator runs a lerobot_drail PPO checkpoint on `--env.type=drail_maze` and
    agrees with `evaluate_policy` episode by episode.

    lerobot-eval always renders videos (480x480, slow on CPU EGL), so the checkpoint is the
    hand-set goal-seeking PPO and the seeds are two consecutive ones it solves quickly.
    """
    policy = goal_seeking_ppo()
    make_run_checkpoint(tmp_path / "run", policy=policy)
    probe = evaluate_policy(policy, MAZE, n_episodes=40, seed=0, n_envs=10)["per_episode"]
    fast = [e["success"] and e["length"] <= 80 for e in probe]
    seed = next(i for i in range(len(probe) - 1) if fast[i] and fast[i + 1])
    expected = evaluate_policy(policy, MAZE, n_episodes=2, seed=seed, n_envs=1)["per_episode"]
    out = tmp_path / "eval"
    cmd = [
        str(Path(sys.executable).parent / "lerobot-eval"),
        f"--policy.path={tmp_path / 'run' / 'checkpoints' / 'last' / 'pretrained_model'}",
        "--env.type=drail_maze",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        "--eval.use_async_envs=false",
        "--policy.device=cpu",
        f"--output_dir={out}",
        f"--seed={seed}",
    ]
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert info["overall"]["pc_success"] == 100.0
    metrics = info["per_task"][0]["metrics"]
    assert info["per_task"][0]["task_group"] == "maze"
    assert metrics["successes"] == [e["success"] for e in expected]
    assert metrics["sum_rewards"] == pytest.approx([e["sum_reward"] for e in expected])
    assert len(list((out / "videos").rglob("*.mp4"))) == 2
