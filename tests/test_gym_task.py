"""Generic `gym:<env id>` tasks: the flattened layout, success detection, horizon and options,
exact resume by replay, converted datasets, and short PPO and DRAIL runs that learn."""

from __future__ import annotations

import json
import tempfile

import gymnasium as gym
import numpy as np
import pytest
from factories import assert_resumes_exactly, parse_train_config
from lerobot.utils.random_utils import set_seed

from lerobot_drail.scripts import train as train_cmd
from lerobot_drail.tasks import UnknownTaskError, get_task
from lerobot_drail.tasks.gym_task import observation_layout

POINTMAZE = "gym:PointMaze_UMaze-v3"
GOAL_LINE_ID = "lerobot_drail_test/GoalLine-v0"
DRAIL_STEPS = 8192


class GoalLineEnv(gym.Env):
    """A point on a line moved by its action; `info[report_key]` is true from x >= 1 on. Its Dict
    observation lists its keys out of order: `velocity`, `desired_goal`, `achieved_goal`, `position`."""

    def __init__(self, report_key: str = "is_success", step_size: float = 0.25):
        box = gym.spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {"velocity": box, "desired_goal": box, "achieved_goal": box, "position": box}
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.report_key, self.step_size = report_key, step_size
        self.x = self.v = 0.0

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "velocity": np.array([self.v]),
            "desired_goal": np.array([1.0]),
            "achieved_goal": np.array([self.x]),
            "position": np.array([self.x]),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.v = float(self.np_random.uniform(-0.1, 0.1)), 0.0
        return self._obs(), {}

    def step(self, action):
        self.v = self.step_size * float(action[0])
        self.x += self.v
        return self._obs(), -abs(1.0 - self.x), False, False, {self.report_key: self.x >= 1.0}


if GOAL_LINE_ID not in gym.registry:
    gym.register(GOAL_LINE_ID, entry_point=GoalLineEnv, max_episode_steps=20)


@pytest.fixture(autouse=True)
def own_temp_folder(tmp_path, monkeypatch):
    """gymnasium-robotics' mazes leave their model file in the temp folder: this test's."""
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))


def test_box_task_from_an_id_horizon_and_options():
    task = get_task("gym:Pendulum-v1")
    assert (task.obs_names, task.action_names) == (
        ("observation_0", "observation_1", "observation_2"),
        ("action_0",),
    )
    assert (task.horizon, task.fps, task.success_metric, task.gym_id) == (200, 30, False, "Pendulum-v1")
    assert get_task("gym:Pendulum-v1") is task  # built once per (name, options)
    skipping = get_task("gym:Pendulum-v1", {"frame_skip": 3, "g": 5.0})
    assert (skipping.horizon, skipping.fps) == (67, 10)  # ceil(200 / 3) actions
    env = skipping.build_env({"frame_skip": 3, "g": 5.0})
    assert env.env.unwrapped.g == 5.0

    limited = get_task("gym:Pendulum-v1", {"max_episode_steps": 7})
    envs = limited.make_batched_env(2, threads=2, max_episode_steps=7)
    envs.reset(seed=0)
    ends = [envs.step(np.zeros((2, 1), np.float32)) for _ in range(7)]
    assert [bool(s.truncated.all()) for s in ends] == [False] * 6 + [True]
    assert not any(s.terminated.any() or s.success.any() for s in ends)
    envs.close()


def test_dict_task_flattens_in_the_documented_order_and_detects_success():
    task = get_task(POINTMAZE)
    names = [f"observation_{i}" for i in range(4)] + ["desired_goal_0", "desired_goal_1"]
    assert list(task.obs_names) == names and task.action_dim == 2
    assert (task.horizon, task.fps, task.success_metric) == (300, 50, True)  # PointMaze reports `success`
    env = task.build_env()
    assert env.success_key == "success"
    obs, _ = env.reset(seed=3)
    raw, _ = gym.make("PointMaze_UMaze-v3").reset(seed=3)
    np.testing.assert_array_equal(
        obs, np.concatenate([raw["observation"], raw["desired_goal"]]).astype(np.float32)
    )
    assert not get_task(POINTMAZE, {"success_key": "none"}).success_metric

    # The one rule, on keys out of order: non-goal keys in the space's (sorted) order, the goal last.
    assert observation_layout(GoalLineEnv().observation_space, "x") == [
        ("position", 1),
        ("velocity", 1),
        ("desired_goal", 1),
    ]


@pytest.mark.parametrize(
    ("report_key", "options", "expected_key"),
    [
        ("is_success", {}, "is_success"),
        ("reached", {}, None),
        ("reached", {"success_key": "reached"}, "reached"),
    ],
)
def test_success_comes_from_the_info_key(report_key, options, expected_key):
    name = f"gym:{GOAL_LINE_ID}"
    task = get_task(name, {"report_key": report_key, **options})
    assert task.success_metric == (expected_key is not None) and task.horizon == 20
    envs = task.make_batched_env(1, report_key=report_key, **options)
    envs.reset(seed=0)
    success = [bool(envs.step(np.ones((1, 1), np.float32)).success[0]) for _ in range(5)]
    # x reaches 1 on the 4th or 5th step (it starts in [-0.1, 0.1]).
    assert success[-1] == (expected_key is not None) and not any(success[:3])


def test_options_and_envs_that_do_not_fit_are_refused(capsys):
    with pytest.raises(UnknownTaskError, match="unknown task gym:NoSuchEnv-v0"):
        get_task("gym:NoSuchEnv-v0")
    with pytest.raises(ValueError, match="Box action space"):
        get_task("gym:CartPole-v1")
    with pytest.raises(ValueError, match="unexpected keyword argument 'gravity'"):
        get_task("gym:Pendulum-v1", {"gravity": 1.0})
    with pytest.raises(ValueError, match="frame_skip must be a positive integer"):
        get_task("gym:Pendulum-v1", {"frame_skip": 0})
    with pytest.raises(UnknownTaskError, match=r"known tasks: .*gym:<env id>"):
        get_task("nope")
    with pytest.raises(SystemExit) as exit_info:
        train_cmd.main(["--config_path=configs/gym/expert_ppo.yaml", "--task=gym:NoSuchEnv-v0"])
    err = capsys.readouterr().err
    assert (
        exit_info.value.code == 2
        and err.startswith("error: unknown task gym:NoSuchEnv-v0")
        and err.count("\n") == 1
    )


def test_an_env_resumes_exactly_by_replay():
    task = get_task(POINTMAZE)
    assert assert_resumes_exactly(lambda: task.build_env({"max_episode_steps": 30}), 80) >= 1
    frames = get_task("gym:Pendulum-v1", {"frame_skip": 2, "max_episode_steps": 20})
    assert (
        assert_resumes_exactly(lambda: frames.build_env({"frame_skip": 2, "max_episode_steps": 20}), 40) >= 1
    )


def test_a_converted_minari_dataset_trains_an_adversarial_learner(tmp_path, monkeypatch):
    """A Minari dataset of the env itself converts onto the gym: task (the same layout rule) and
    trains DRAIL briefly."""
    pytest.importorskip("minari")
    from test_convert_minari import collect

    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.scripts import convert as convert_cmd

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    source = collect("PointMaze_UMaze-v3", "test/umaze-random-v0", n_episodes=3, steps=40)
    data = tmp_path / "umaze"
    convert_cmd.main([f"--task={POINTMAZE}", "--source=minari:test/umaze-random-v0", f"--root={data}"])
    demos = load_expert_transitions(data, task=get_task(POINTMAZE), trim_at_success=False)
    assert demos.obs.shape == (120, 6) and demos.n_episodes == 3
    # The round trip: every frame is the source's, in the gym: task's layout.
    episodes = list(source.iterate_episodes())
    obs = np.concatenate(
        [
            np.concatenate([e.observations["observation"], e.observations["desired_goal"]], 1)[:-1]
            for e in episodes
        ]
    )
    np.testing.assert_allclose(demos.obs.numpy(), obs, rtol=1e-6)
    np.testing.assert_allclose(
        demos.actions.numpy(), np.concatenate([e.actions for e in episodes]), rtol=1e-6
    )

    run = tmp_path / "run"
    train_cmd.main(
        [
            "--config=gym/drail",
            f"--dataset.root={data}",
            f"--output_dir={run}",
            "--total_env_steps=256",
            "--ppo.n_envs=2",
            "--ppo.n_minibatches=2",
            "--eval.n_episodes=2",
            "--eval.n_envs=2",
            "--env_options={max_episode_steps: 40}",
            "--progress=false",
        ]
    )
    summary = json.loads(
        (run / "checkpoints" / "last" / "pretrained_model" / "training_summary.json").read_text()
    )
    assert summary["task"] == POINTMAZE and summary["dataset"]["n_transitions"] == 120
    assert summary["last_eval"]["n_episodes"] == 2
    assert summary["command"].startswith("lerobot-drail-train --config=gym/drail ")


def test_ppo_on_a_gym_task_improves_its_return(tmp_path):
    """PPO on InvertedPendulum-v5's own reward for 8192 steps (a 200-step horizon): the mean-action
    policy's return rises well above the untrained one's (seeded: 37.2 -> 117.8 on 5 episodes)."""
    options = {
        "ppo.n_envs": 8,
        "ppo.n_steps": 128,
        "total_env_steps": 8192,
        "eval.n_episodes": 5,
        "eval.n_envs": 5,
        "env_options": "{max_episode_steps: 200}",
        "output_dir": tmp_path / "run",
        "progress": "false",
    }
    cfg = parse_train_config("configs/gym/expert_ppo.yaml", options)
    task = get_task(cfg.task, cfg.env_options)
    assert task.horizon == 200

    from lerobot_drail.training.online import configure_models, train
    from lerobot_drail.training.run import run_evaluation

    set_seed(cfg.seed)
    untrained, _ = configure_models(cfg, task)
    before = run_evaluation(untrained, task, cfg)["overall"]["avg_sum_reward"]
    after = train(parse_train_config("configs/gym/expert_ppo.yaml", options)).final_eval["overall"][
        "avg_sum_reward"
    ]
    assert after > before + 40 and after > 2 * before, (before, after)

    # In a sweep-layout folder named without the `:`, the report finds the task the run recorded.
    from lerobot_drail.sweep.report import collect_sweep

    (tmp_path / "sweep" / "pendulum" / "ppo").mkdir(parents=True)
    (tmp_path / "run").rename(tmp_path / "sweep" / "pendulum" / "ppo" / "seed1")
    [result] = collect_sweep(tmp_path / "sweep")
    assert (result.task, result.metric, result.final) == (cfg.task, "return", after)


class FullSpeed:
    """GoalLine's demonstrator: the largest action, every step."""

    def reset(self, env, obs) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.ones(1, np.float32)


def test_drail_on_a_gym_task_beats_its_untrained_policy(tmp_path):
    """DRAIL from 10 full-speed demonstrations of GoalLine (a gym: task built from an env id) for
    DRAIL_STEPS env steps: the trained policy reaches the goal more often than the untrained one
    (the seeded sampling policy's random walk) on the same evaluation episodes (seeded: 20 % -> 90 %
    of 20 episodes)."""
    from lerobot_drail.data.record import rollout
    from lerobot_drail.data.writer import write_episodes_dataset
    from lerobot_drail.training.online import configure_models, train
    from lerobot_drail.training.run import run_evaluation

    task = get_task(f"gym:{GOAL_LINE_ID}")
    env = task.build_env()
    demos = [rollout(task, env, FullSpeed(), seed) for seed in range(10)]
    env.close()
    data = tmp_path / "goal_line"
    write_episodes_dataset(task, data, "test/goal_line", demos, card="# GoalLine demonstrations\n")
    options = {
        "task": f"gym:{GOAL_LINE_ID}",
        "dataset.root": data,
        "total_env_steps": DRAIL_STEPS,
        "ppo.n_envs": 8,
        "ppo.n_steps": 64,
        "ppo.n_minibatches": 4,
        "policy.optimizer_lr": 0.001,
        "eval.n_episodes": 20,
        "eval.n_envs": 10,
        "output_dir": tmp_path / "run",
        "progress": "false",
    }
    cfg = parse_train_config("configs/gym/drail.yaml", options)
    set_seed(cfg.seed)
    untrained, _ = configure_models(cfg, task)
    before = run_evaluation(untrained, task, cfg)["overall"]["pc_success"]
    after = train(parse_train_config("configs/gym/drail.yaml", options)).final_eval["overall"]["pc_success"]
    assert after >= before + 30, (before, after)


def test_the_final_line_and_the_report_say_what_a_task_is_judged_by():
    from lerobot_drail.runs.eval_schema import result_line
    from lerobot_drail.sweep.report import _judged_by
    from lerobot_drail.training.config import task_slug  # the report's plot names

    overall = {"pc_success": 0.0, "avg_sum_reward": 812.5, "n_episodes": 20}
    by_return = result_line({"overall": overall, "eval_settings": {"success_metric": False}})
    assert by_return.startswith("avg return 812.500 over 20 episodes") and "success" not in by_return
    assert result_line({"overall": overall}, success_metric=False) == by_return
    assert result_line({"overall": overall, "eval_settings": {"success_metric": True}}).startswith(
        "success 0.0%"
    )
    assert _judged_by([{"task": "maze"}, {"task": "walker"}]) == "success rate in %, the return for walker"
    assert _judged_by([{"task": "maze"}]) == "success rate in %"
    assert task_slug("gym:Hopper-v5") == "gym_Hopper-v5"
