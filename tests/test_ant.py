import mujoco
import numpy as np
import pytest
from factories import assert_lerobot_env_config, assert_resumes_exactly

from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.ant import (
    CONTACT_SLICE,
    CTRL_COST,
    GOAL_RADIUS,
    GOAL_SLICE,
    RESET_VELOCITY_NOISE,
    SUCCESS_BONUS,
    SUCCESS_DISTANCE,
    AntReachEnv,
)

TASK = get_task("ant_reach")


def _place(env: AntReachEnv, xy, qvel=None) -> None:
    """Move the torso to `xy` (optionally with velocities `qvel`) and recompute the state."""
    env.data.qpos[:2] = xy
    if qvel is not None:
        env.data.qvel[:] = qvel
    mujoco.mj_forward(env.model, env.data)


def test_registry():
    assert (TASK.obs_dim, TASK.action_dim, TASK.horizon, TASK.fps) == (107, 8, 50, 10)
    assert (TASK.env_type, TASK.gym_id, TASK.robot_type) == (
        "drail_ant_reach",
        "lerobot_drail/AntReach-v0",
        "ant",
    )
    assert TASK.success_metric and TASK.make_expert is not None and TASK.default_transitions == 10000
    assert TASK.record_options == {"noise": 0.0, "end_on_success": True, "contact_forces": False}
    assert TASK.train_options == {
        "noise": 0.03,
        "contact_forces": False,
        "ctrl_cost": CTRL_COST,
        "flip_termination": False,
        "flip_penalty": 0.0,
        "end_on_success": False,
        "goal_angles": [0.0, 180.0],
        "noise_range": None,
    }
    assert len(set(TASK.obs_names)) == TASK.obs_dim and TASK.obs_names[-2:] == ("goal_rel_x", "goal_rel_y")
    env = TASK.make_env(**TASK.train_options)
    assert env.observation_space.shape == (107,) and env.action_space.shape == (8,)
    assert env.dt == pytest.approx(0.1) and env.noise == 0.03
    assert (env.model.nq, env.model.nv, env.model.nbody) == (15, 14, 14)


def test_observation_layout():
    env = AntReachEnv(noise=0.03)
    obs, info = env.reset(seed=4)
    assert obs.dtype == np.float32 and obs.shape == (107,) and info["is_success"] is False
    rng = np.random.default_rng(0)
    touched = 0
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-1, 1, 8))
        d = env.data
        np.testing.assert_allclose(obs[0:13], d.qpos[2:], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(obs[13:27], d.qvel, rtol=1e-6, atol=1e-5)
        contact = obs[CONTACT_SLICE]
        assert contact.shape == (78,) and np.all(np.abs(contact) <= 1.0)
        np.testing.assert_allclose(contact, np.clip(d.cfrc_ext[1:], -1, 1).ravel(), atol=1e-6)
        np.testing.assert_allclose(obs[GOAL_SLICE], env.goal - d.qpos[:2], atol=1e-5)
        touched += np.any(contact != 0)
    assert touched > 0  # the feet touch the floor: the contact entries are live


def test_contact_forces_off_zeroes_only_the_contact_entries():
    """The paper's runs saw no contact forces (mujoco-py 2.1 leaves `cfrc_ext` at 0 without force
    sensors): with `contact_forces: false` those entries are 0 and nothing else changes."""
    assert TASK.train_options["contact_forces"] is False and TASK.record_options["contact_forces"] is False
    live, off = AntReachEnv(noise=0.03), AntReachEnv(noise=0.03, contact_forces=False)
    a, _ = live.reset(seed=4)
    b, _ = off.reset(seed=4)
    rng = np.random.default_rng(0)
    others = np.ones(107, dtype=bool)
    others[CONTACT_SLICE] = False
    touched = 0
    for _ in range(20):
        assert np.all(b[CONTACT_SLICE] == 0) and np.array_equal(a[others], b[others])
        np.testing.assert_array_equal(off.with_contact_forces(b), a)
        touched += np.any(a[CONTACT_SLICE] != 0)
        action = rng.uniform(-1, 1, 8)
        a, *_ = live.step(action)
        b, *_ = off.step(action)
    assert touched > 0  # there were contact forces to leave out


def test_goal_on_upper_half_circle():
    env = AntReachEnv()
    goals = np.array([(env.reset(seed=s), env.goal.copy())[1] for s in range(200)])
    np.testing.assert_allclose(np.linalg.norm(goals, axis=1), GOAL_RADIUS)
    angles = np.arctan2(goals[:, 1], goals[:, 0])
    assert np.all((angles >= 0) & (angles <= np.pi))
    assert angles.min() < 0.1 * np.pi and angles.max() > 0.9 * np.pi  # the whole half circle
    obs, _ = AntReachEnv().reset(seed=7)
    again, _ = env.reset(seed=7)
    assert np.array_equal(obs, again)


def test_noise_levels():
    # The authors' reset: qpos = init + U(-eps, eps) on every coordinate, the quaternion not
    # renormalised; qvel ~ U(-0.005, 0.005) at every noise level.
    env = AntReachEnv(noise=0.0)
    init = env.model.numeric("init_qpos").data
    vel = []
    for seed in range(20):
        env.reset(seed=seed)
        assert np.array_equal(env.data.qpos, init)
        vel.append(env.data.qvel.copy())
    vel = np.abs(np.array(vel))
    assert vel.max() <= RESET_VELOCITY_NOISE and vel.max() > 0.9 * RESET_VELOCITY_NOISE
    for eps in (0.01, 0.05):
        env = AntReachEnv(noise=eps)
        dev, norms = [], []
        for seed in range(40):
            env.reset(seed=seed)
            dev.append(env.data.qpos - init)
            norms.append(np.linalg.norm(env.data.qpos[3:7]))
            assert np.abs(env.data.qvel).max() <= RESET_VELOCITY_NOISE
        dev = np.abs(np.array(dev))
        assert dev.max() <= eps and dev.max() > 0.9 * eps  # every coordinate, quaternion included
        assert np.abs(np.array(norms) - 1.0).max() > 1e-3  # not renormalised
    for bad in (-0.01, float("nan")):
        with pytest.raises(ValueError, match="noise must be a finite number >= 0"):
            AntReachEnv(noise=bad)


def test_goal_angles_narrow_the_goal_draw():
    # The default is the paper's half circle, drawn exactly as without the option.
    paper, explicit = AntReachEnv(noise=0.03), AntReachEnv(noise=0.03, goal_angles=(0, 180))
    for seed in range(5):
        assert np.array_equal(paper.reset(seed=seed)[0], explicit.reset(seed=seed)[0])
        assert np.array_equal(paper.goal, explicit.goal)
    sector = AntReachEnv(noise=0.03, goal_angles=[135, 180])
    angles = []
    for seed in range(50):
        sector.reset(seed=seed)
        assert np.hypot(*sector.goal) == pytest.approx(5.0)
        angles.append(np.degrees(np.arctan2(sector.goal[1], sector.goal[0])))
    assert min(angles) >= 135 and max(angles) <= 180 and max(angles) - min(angles) > 35
    for bad in ([10], [100, 90], [-5, 90], [0, 190], "wide"):
        with pytest.raises(ValueError, match="goal_angles must"):
            AntReachEnv(goal_angles=bad)


def test_noise_range_draws_a_level_per_episode():
    env = AntReachEnv(noise=0.03, noise_range=[0.0, 0.03])
    init = env.model.numeric("init_qpos").data
    levels, largest = [], []
    for seed in range(40):
        env.reset(seed=seed)
        levels.append(env.noise)
        largest.append(np.abs(env.data.qpos - init).max())
    levels, largest = np.array(levels), np.array(largest)
    assert levels.min() >= 0.0 and levels.max() <= 0.03 and levels.std() > 0.005
    assert np.all(largest <= levels) and np.corrcoef(levels, largest)[0, 1] > 0.9
    fixed = AntReachEnv(noise=0.01, noise_range=[0.01, 0.01])
    fixed.reset(seed=0)
    assert fixed.noise == 0.01
    for bad in ([0.03, 0.0], [0.01], [-0.01, 0.02], None.__class__):
        with pytest.raises(ValueError, match="noise_range must"):
            AntReachEnv(noise_range=bad)


def test_success_is_sticky_and_the_episode_runs_its_horizon():
    # The authors' AntGoal: success (within 0.5 m at any step) never ends the episode.
    env = AntReachEnv()
    env.reset(seed=1)
    _place(env, env.goal + [0.1, 0.0])
    obs, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert not terminated and not truncated and info["is_success"]
    assert np.linalg.norm(obs[GOAL_SLICE]) < SUCCESS_DISTANCE
    assert reward > SUCCESS_BONUS - 2.0  # the bonus, plus a small progress term
    _place(env, env.goal + [SUCCESS_DISTANCE + 1.0, 0.0])  # leave the goal: still a success
    for t in range(1, 50):
        _, reward, terminated, truncated, info = env.step(np.zeros(8))
        assert info["is_success"] and not terminated and truncated == (t == 49)
        assert reward < SUCCESS_BONUS - 2.0  # the bonus is paid once
    assert env.get_state()["sim"]["found_goal"] is True
    env.reset(seed=1)
    assert not env.found_goal


def test_end_on_success_option_terminates():
    env = AntReachEnv(end_on_success=True)
    env.reset(seed=1)
    _place(env, env.goal + [0.1, 0.0])
    _, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert terminated and not truncated and info["is_success"]
    assert reward > SUCCESS_BONUS - 2.0
    env.reset(seed=1)
    _place(env, env.goal + [SUCCESS_DISTANCE + 0.3, 0.0])
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert not terminated and not info["is_success"]
    env.reset(seed=2)
    for t in range(50):  # standing still never reaches a goal 5 m away
        _, _, terminated, truncated, info = env.step(np.zeros(8))
        assert not terminated and not info["is_success"] and truncated == (t == 49)


def test_success_then_flip_does_not_end_the_episode():
    env = AntReachEnv(flip_termination=True)
    env.reset(seed=1)
    _place(env, env.goal + [0.1, 0.0])
    assert env.step(np.zeros(8))[4]["is_success"]
    env.data.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down after the goal was reached
    mujoco.mj_forward(env.model, env.data)
    _, _, terminated, _, info = env.step(np.zeros(8))
    assert not terminated and info["is_success"]


@pytest.mark.parametrize("ctrl_cost", [CTRL_COST, 0.005])
def test_reward_is_progress_toward_the_goal(ctrl_cost):
    env = AntReachEnv(ctrl_cost=ctrl_cost)
    rewards = {}
    action = np.full(8, 0.5)
    for sign in (1.0, -1.0):
        env.reset(seed=3)
        direction = env.goal / np.linalg.norm(env.goal)
        qvel = np.zeros(14)
        qvel[:2] = sign * 2.0 * direction  # slide the torso toward (+) or away from (-) the goal
        _place(env, [0.0, 0.0], qvel)
        before = env.distance()
        _, rewards[sign], *_ = env.step(action)
        after = env.distance()
        expected = (before - after) / 0.1 - ctrl_cost * action @ action
        assert rewards[sign] == pytest.approx(expected)
        assert sign * (before - after) > 0.05
    assert rewards[1.0] > 0 > rewards[-1.0]
    with pytest.raises(ValueError, match="ctrl_cost"):
        AntReachEnv(ctrl_cost=-1.0)


def test_get_set_state_continues_exactly():
    def same_goal(env_a: AntReachEnv, env_b: AntReachEnv) -> None:
        np.testing.assert_array_equal(env_b.goal, env_a.goal)

    assert assert_resumes_exactly(lambda: AntReachEnv(noise=0.03), 80, extra_check=same_goal) >= 1


def test_gym_id_and_env_config():
    assert_lerobot_env_config(TASK, noise=0.03)


def test_render_draws_the_goal():
    env = AntReachEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.goal = np.array([5.0, 0.0])
    right = env.render()
    env.goal = np.array([-5.0, 0.0])
    left = env.render()
    env.close()
    assert right.shape == (480, 480, 3) and right.dtype == np.uint8
    # The goal marker (red) sits on the side of the picture the goal is on.
    red = [(f[..., 0].astype(int) - f[..., 1] > 100) for f in (right, left)]
    assert red[0][:, 240:].sum() > 100 and red[0][:, :240].sum() == 0
    assert red[1][:, :240].sum() > 100 and red[1][:, 240:].sum() == 0


def test_dataset_card_fills():
    from lerobot_drail.data import cards

    template = cards.card_template(TASK)
    env = AntReachEnv(**TASK.record_options)
    values = cards.recorded_card_values(
        TASK, env, None, "me/ant_reach_expert", 0, 3, TASK.record_options, None, TASK.default_transitions
    )
    values.update({k: "1" for k in cards.DYNAMIC_CARD_KEYS})
    card = cards.fill_card(template, values, TASK)
    body = card.split("---", 2)[2].split("## Regenerate")[0]
    assert "{" not in body and "Noise level 0.0" in card and "(107)" in card
    assert ", ".join(TASK.obs_names) in card and "--task=ant_reach" in card


@pytest.mark.parametrize(("flip_termination", "flip_penalty"), [(False, 0.0), (True, 0.0), (True, 20.0)])
def test_flip_termination_ends_an_upside_down_episode(flip_termination, flip_penalty):
    rewards = []
    for penalty in (0.0, flip_penalty):
        env = AntReachEnv(flip_termination=flip_termination, flip_penalty=penalty)
        env.reset(seed=0)
        assert env.torso_up_z() == pytest.approx(1.0)
        qpos = env.data.qpos.copy()
        qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # half a turn about x: upside down
        env.ant.set_state(qpos, np.zeros(env.model.nv))
        assert env.torso_up_z() == pytest.approx(-1.0)
        _, reward, terminated, truncated, info = env.step(np.zeros(8))
        assert terminated == flip_termination and not truncated and not info["is_success"]
        rewards.append(reward)
    assert rewards[1] == pytest.approx(rewards[0] - flip_penalty)


def test_flip_penalty_is_validated():
    with pytest.raises(ValueError, match="needs flip_termination"):
        AntReachEnv(flip_penalty=5.0)
    with pytest.raises(ValueError, match="flip_penalty must be"):
        AntReachEnv(flip_termination=True, flip_penalty=-1.0)


def test_lean_batched_env_matches_the_gymnasium_envs_bit_for_bit():
    import json

    from lerobot_drail.tasks.ant import AntReachBatchedEnv
    from lerobot_drail.tasks.base import BatchedEnv

    assert isinstance(TASK.make_batched_env(2), AntReachBatchedEnv)
    options = [  # each env keeps its own options
        TASK.train_options,
        TASK.record_options,
        {"noise": 0.05, "ctrl_cost": 0.005, "flip_termination": True},
        {"noise": 0.01, "flip_termination": True, "flip_penalty": 5.0, "end_on_success": True},
    ]

    def runners(lean_first: bool = True):
        make = [AntReachBatchedEnv, BatchedEnv] if lean_first else [BatchedEnv, AntReachBatchedEnv]
        return [cls([AntReachEnv(**o) for o in options]) for cls in make]

    def nudge(step: int, runner) -> None:
        """Now and then put an ant next to its goal or upside down (the same in both runners)."""
        i = (step // 7) % len(options)
        env = runner.envs[i]
        if step % 7 == 3:
            _place(env, env.goal + [0.3, -0.2])
        elif step % 7 == 5:
            env.data.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]
            mujoco.mj_forward(env.model, env.data)

    lean, generic = runners()
    assert np.array_equal(lean.reset(seed=5), generic.reset(seed=5))
    rng = np.random.default_rng(0)
    counts = dict.fromkeys(("success", "terminated", "truncated", "flip"), 0)
    for step in range(400):
        nudge(step, lean)
        nudge(step, generic)
        actions = rng.uniform(-1, 1, (len(options), 8)).astype(np.float32)
        a, b = lean.step(actions), generic.step(actions)
        for field in ("obs", "reward", "terminated", "truncated", "success", "final_obs"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (step, field)
        counts["success"] += int(a.success.sum())
        counts["terminated"] += int(a.terminated.sum())
        counts["truncated"] += int(a.truncated.sum())
        counts["flip"] += int((a.terminated & ~a.success).sum())
        if step == 200:  # states cross over both ways and continue exactly
            state_a, state_b = (json.loads(json.dumps(r.get_state())) for r in (lean, generic))
            assert state_a == state_b
            generic, lean = runners(lean_first=False)
            assert np.array_equal(lean.set_state(state_b), generic.set_state(state_a))
    assert all(c > 5 for c in counts.values()), counts
