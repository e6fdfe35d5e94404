"""Walker: gymnasium's `Walker2d-v5` (MuJoCo), judged by its return.

Observation (17): torso height and angle, the six joint angles, then the nine velocities
(torso x, z, angle and the six joints); the torso x position is excluded, as in gymnasium.
Action (6): joint torques in [-1, 1]. Horizon 1000 steps of 8 ms; the episode terminates when
the walker falls (gymnasium's health check). Reward: gymnasium's forward velocity + 1 per healthy
step - 1e-3 |a|^2. There is no success flag; `is_success` is always False.
The expert is a PPO policy trained on this reward (`lerobot_drail/experts/walker/`).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

from lerobot_drail.experts import policy_expert
from lerobot_drail.tasks.base import BatchedEnv, BatchStep, TaskEnv, get_mujoco_state, set_mujoco_state
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "Walker (Walker2d): walk forward as fast as possible without falling"
HORIZON = 1000
# The paper keeps expert trajectories with a return above this (and the full 1000 steps).
DEMO_MIN_RETURN = 5000.0

_JOINTS = ("thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left")
OBS_NAMES = (
    "torso_z",
    "torso_angle",
    *(f"{j}_angle" for j in _JOINTS),
    "torso_vx",
    "torso_vz",
    "torso_angular_velocity",
    *(f"{j}_angular_velocity" for j in _JOINTS),
)
ACTION_NAMES = tuple(f"{j}_torque" for j in _JOINTS)


class WalkerEnv(TaskEnv):
    """gymnasium's Walker2d-v5 with the package's horizon, seeding and exact state resume."""

    def __init__(self, render_mode: str | None = None):
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        self.walker = Walker2dEnv(render_mode=render_mode)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBS_NAMES),), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(len(ACTION_NAMES),), dtype=np.float32)

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        walker, scale = self.walker, self.walker._reset_noise_scale
        mujoco.mj_resetData(walker.model, walker.data)
        qpos = walker.init_qpos + self.np_random.uniform(-scale, scale, walker.model.nq)
        qvel = walker.init_qvel + self.np_random.uniform(-scale, scale, walker.model.nv)
        walker.set_state(qpos, qvel)
        return walker._get_obs()

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        obs, reward, terminated, _, _ = self.walker.step(action)
        return obs, reward, False, terminated

    def _sim_state(self) -> dict[str, Any]:
        return {"mujoco": get_mujoco_state(self.walker.model, self.walker.data)}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        set_mujoco_state(self.walker.model, self.walker.data, state["mujoco"])

    def render(self):
        return self.walker.render()

    def close(self) -> None:
        self.walker.close()


class WalkerBatchedEnv(BatchedEnv):
    """`BatchedEnv` over `WalkerEnv`s that steps their MuJoCo data directly.

    Per env and step, gymnasium's `Walker2d-v5` sets the control, runs `frame_skip` `mj_step`s,
    then `mj_rnePostConstraint` (body accelerations and contact forces), which nothing reads:
    neither the observation nor the next step nor the saved state. This runner sets the control
    and runs the `mj_step`s alone, then computes the observations, rewards (gymnasium's terms,
    same operations in the same order) and fall terminations for the whole batch in numpy; resets,
    states and rendering stay the envs' own. Results are bit for bit those of `BatchedEnv`
    (tested over whole episodes); after a step, the envs' `cacc` / `cfrc_*` are stale.
    """

    def __init__(self, envs: list[TaskEnv], threads: int = 1):
        super().__init__(envs, threads)
        walkers = [env.unwrapped for env in envs]
        if not all(isinstance(env, WalkerEnv) for env in walkers):
            raise TypeError("WalkerBatchedEnv runs WalkerEnvs only")
        sims = [env.walker for env in walkers]
        if len({self._settings(sim) for sim in sims}) != 1:
            raise ValueError("WalkerBatchedEnv needs envs with the same Walker2d settings")
        self._walker = sims[0]  # its reward and health settings are every env's
        self._frame_skip, self._dt = self._walker.frame_skip, self._walker.dt
        self._models = [sim.model for sim in sims]
        self._datas = [sim.data for sim in sims]
        # MjData's arrays never move: keep views of them instead of re-fetching every step.
        self._ctrls = [data.ctrl for data in self._datas]
        self._qposs = [data.qpos for data in self._datas]
        self._qvels = [data.qvel for data in self._datas]
        nq, nv = self._models[0].nq, self._models[0].nv
        self._qpos = np.zeros((self.num_envs, nq))
        self._qvel = np.zeros((self.num_envs, nv))
        self._x_before = np.zeros(self.num_envs)

    @staticmethod
    def _settings(sim: Walker2dEnv) -> tuple:
        if not sim._exclude_current_positions_from_observation:
            raise ValueError("WalkerBatchedEnv observes without the torso x, as WalkerEnv does")
        return (
            sim.frame_skip,
            sim.dt,
            sim._forward_reward_weight,
            sim._ctrl_cost_weight,
            sim._healthy_reward,
            sim._terminate_when_unhealthy,
            tuple(sim._healthy_z_range),
            tuple(sim._healthy_angle_range),
        )

    def step(self, actions: np.ndarray) -> BatchStep:
        space = self.single_action_space
        actions = np.clip(np.asarray(actions, dtype=np.float64), space.low, space.high)
        qpos, qvel, x_before, frame_skip = self._qpos, self._qvel, self._x_before, self._frame_skip

        def advance(i: int) -> None:
            x_before[i] = self._qposs[i][0]
            self._ctrls[i][:] = actions[i]
            mujoco.mj_step(self._models[i], self._datas[i], nstep=frame_skip)
            qpos[i] = self._qposs[i]
            qvel[i] = self._qvels[i]

        self._each_env(advance)
        # gymnasium's reward: (forward_weight v + healthy * healthy_reward) - ctrl_weight |a|^2.
        w = self._walker
        x_velocity = (qpos[:, 0] - x_before) / self._dt
        z, angle = qpos[:, 1], qpos[:, 2]
        (min_z, max_z), (min_angle, max_angle) = w._healthy_z_range, w._healthy_angle_range
        healthy = (min_z < z) & (z < max_z) & (min_angle < angle) & (angle < max_angle)
        ctrl_cost = w._ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        reward = (w._forward_reward_weight * x_velocity + healthy * w._healthy_reward) - ctrl_cost
        terminated = ~healthy & w._terminate_when_unhealthy
        obs = np.concatenate([qpos[:, 1:], np.clip(qvel, -10, 10)], axis=1).astype(self._obs.dtype)
        final_obs = obs.copy()
        truncated = self._end_episodes(obs, terminated)
        success = np.zeros(self.num_envs, dtype=bool)
        return BatchStep(obs.copy(), reward.astype(np.float32), terminated, truncated, success, final_obs)


WALKER = register_task(
    TaskSpec(
        name="walker",
        env_type="drail_walker",
        gym_id="lerobot_drail/Walker-v0",
        description=DESCRIPTION,
        obs_names=OBS_NAMES,
        action_names=ACTION_NAMES,
        horizon=HORIZON,
        fps=125,
        robot_type="walker2d",
        make_env=WalkerEnv,
        make_expert=policy_expert("walker", success_metric=False),
        success_metric=False,
        default_episodes=5,
        demo_min_return=DEMO_MIN_RETURN,
        dataset_card="walker.md",
        batched_env=WalkerBatchedEnv,
    )
)
