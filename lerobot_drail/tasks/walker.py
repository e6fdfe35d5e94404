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
from lerobot_drail.tasks.base import TaskEnv, get_mujoco_state, set_mujoco_state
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
    )
)
