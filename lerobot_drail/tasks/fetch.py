"""FetchPush and FetchPick: gymnasium-robotics Fetch arm tasks (v4, MuJoCo) with the paper's protocol.

Observation (16, no velocities): gripper position 3, object position 3, object position relative
to the gripper 3, finger joint positions 2, object Euler rotation (first 2), goal 3. Action:
gripper displacement x, y, z in [-1, 1] (times 5 cm), plus for FetchPick the finger command
(+1 opens, -1 closes); FetchPush's gripper is blocked. Horizons 60 (Push) and 50 (Pick); success
when the object is within 5 cm of the goal, which ends the episode.

Noise level r scales the sampling boxes (relative to the initial gripper position):
object xy = gripper xy + (0, 0.10) + U([-0.05 r, 0.05 r] x [0, 0.04 r]),
goal xy = gripper xy + (0, -0.10) + U([-0.05 r, 0.05 r] x [-0.04 r, 0]); the goal lies on the
table for Push and 0.15 above it for Pick. Demonstrations use r = 1, training r = 1.5.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.fetch.pick_and_place import MujocoFetchPickAndPlaceEnv
from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv
from gymnasium_robotics.utils.rotations import mat2euler

from lerobot_drail.tasks.base import BatchedEnv, BatchStep, TaskEnv, get_mujoco_state, set_mujoco_state
from lerobot_drail.tasks.registry import TaskSpec, register_task

NOISE_LEVELS = (1.0, 1.25, 1.5, 1.75, 2.0)
SUCCESS_DISTANCE = 0.05
OBJECT_OFFSET = np.array([0.0, 0.10])
GOAL_OFFSET = np.array([0.0, -0.10])
X_RANGE = 0.05
Y_RANGE = 0.04
PICK_GOAL_HEIGHT = 0.15

OBS_NAMES = (
    "gripper_x",
    "gripper_y",
    "gripper_z",
    "object_x",
    "object_y",
    "object_z",
    "object_rel_x",
    "object_rel_y",
    "object_rel_z",
    "finger_left",
    "finger_right",
    "object_rot_x",
    "object_rot_y",
    "goal_x",
    "goal_y",
    "goal_z",
)
# Indices of the 16 kept entries in gymnasium-robotics' 25-D "observation" (grip_pos 0:3,
# object_pos 3:6, object_rel_pos 6:9, gripper_state 9:11, object_rot 11:14, then velocities).
_OBS_INDEX = np.r_[0:13]


def object_box(noise: float) -> tuple[np.ndarray, np.ndarray]:
    """Low/high corners of the object's xy offset from the initial gripper xy at noise `noise`."""
    return OBJECT_OFFSET + [-X_RANGE * noise, 0.0], OBJECT_OFFSET + [X_RANGE * noise, Y_RANGE * noise]


def goal_box(noise: float) -> tuple[np.ndarray, np.ndarray]:
    """Low/high corners of the goal's xy offset from the initial gripper xy at noise `noise`."""
    return GOAL_OFFSET + [-X_RANGE * noise, -Y_RANGE * noise], GOAL_OFFSET + [X_RANGE * noise, 0.0]


class _ScaledSampling:
    """Mixin for a gymnasium-robotics Fetch env: object and goal drawn from the scaled boxes."""

    noise: float = 1.0
    goal_height: float = 0.0

    def _reset_sim(self) -> bool:
        self._mujoco.mj_resetData(self.model, self.data)
        self.data.time = self.initial_time
        self.data.qpos[:] = np.copy(self.initial_qpos)
        self.data.qvel[:] = np.copy(self.initial_qvel)
        low, high = object_box(self.noise)
        object_qpos = self._utils.get_joint_qpos(self.model, self.data, "object0:joint")
        object_qpos[:2] = self.initial_gripper_xpos[:2] + self.np_random.uniform(low, high)
        self._utils.set_joint_qpos(self.model, self.data, "object0:joint", object_qpos)
        self._mujoco.mj_forward(self.model, self.data)
        return True

    def _sample_goal(self) -> np.ndarray:
        low, high = goal_box(self.noise)
        goal = self.initial_gripper_xpos[:3].copy()
        goal[:2] += self.np_random.uniform(low, high)
        goal[2] = self.height_offset + self.goal_height
        return goal


class _PushSim(_ScaledSampling, MujocoFetchPushEnv):
    goal_height = 0.0


class _PickSim(_ScaledSampling, MujocoFetchPickAndPlaceEnv):
    goal_height = PICK_GOAL_HEIGHT


class FetchTaskEnv(TaskEnv):
    """A Fetch task with a 16-D observation, an episode that ends on success and noise level r."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}
    _sim_class: type
    _horizon: int
    _description: str
    _action_dim: int

    def __init__(self, noise: float = 1.0, end_on_success: bool = True, render_mode: str | None = None):
        if not noise > 0:
            raise ValueError(f"noise must be positive, got {noise}")
        super().__init__(self._horizon, self._description, render_mode)
        self.noise = float(noise)
        # False: episodes run to the horizon whatever happens (the original's demonstration
        # recording); training and evaluation end them on success.
        self.end_on_success = bool(end_on_success)
        self.fetch = self._sim_class(render_mode=render_mode)
        self.fetch.noise = self.noise
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(16,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self._action_dim,), dtype=np.float32)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / self.fetch.dt)}
        self._last_obs = np.zeros(16)

    @property
    def goal(self) -> np.ndarray:
        return self.fetch.goal

    @staticmethod
    def flat_obs(obs_dict: dict[str, np.ndarray]) -> np.ndarray:
        """The 16-D observation from gymnasium-robotics' dict observation."""
        return np.concatenate([obs_dict["observation"][_OBS_INDEX], obs_dict["desired_goal"]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # The inner Fetch env (which draws object and goal) is seeded from the same seed.
        self._seed_pending = seed
        return super().reset(seed=seed, options=options)

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        seed, self._seed_pending = self._seed_pending, None
        obs_dict, _ = self.fetch.reset(seed=seed)
        self._last_obs = self.flat_obs(obs_dict)
        return self._last_obs

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        full = np.zeros(4)
        full[: len(action)] = action  # Push: the blocked gripper ignores the 4th entry
        obs_dict, _, _, _, _ = self.fetch.step(full)
        self._last_obs = self.flat_obs(obs_dict)
        dist = np.linalg.norm(obs_dict["achieved_goal"] - self.fetch.goal)
        success = bool(dist < SUCCESS_DISTANCE)
        return self._last_obs, float(success), success, success and self.end_on_success

    def render(self):
        return self.fetch.render()

    def close(self) -> None:
        self.fetch.close()

    def _sim_state(self) -> dict[str, Any]:
        fetch = self.fetch
        return {
            "integration_state": get_mujoco_state(fetch.model, fetch.data),
            # The next step re-centres the mocap on the welded gripper body's pose, which MuJoCo
            # computed before the last integration: keep it as it was rather than recompute it.
            "xpos": fetch.data.xpos.copy(),
            "xquat": fetch.data.xquat.copy(),
            "goal": fetch.goal.copy(),
            "fetch_np_random": fetch.np_random.bit_generator.state,
            "last_obs": self._last_obs.copy(),
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        fetch = self.fetch
        set_mujoco_state(fetch.model, fetch.data, state["integration_state"])
        fetch.data.xpos[:] = np.asarray(state["xpos"]).reshape(fetch.data.xpos.shape)
        fetch.data.xquat[:] = np.asarray(state["xquat"]).reshape(fetch.data.xquat.shape)
        fetch.goal = np.asarray(state["goal"], dtype=np.float64)
        fetch.np_random.bit_generator.state = state["fetch_np_random"]
        self._last_obs = np.asarray(state["last_obs"], dtype=np.float64)


class FetchPushEnv(FetchTaskEnv):
    _sim_class = _PushSim
    _horizon = 60
    _description = "FetchPush: push the block to the goal on the table"
    _action_dim = 3


class FetchPickEnv(FetchTaskEnv):
    _sim_class = _PickSim
    _horizon = 50
    _description = "FetchPick: pick up the block and move it to the goal in the air"
    _action_dim = 4


class FetchBatchedEnv(BatchedEnv):
    """`BatchedEnv` over `FetchPushEnv`s or `FetchPickEnv`s that steps their MuJoCo data directly.

    Per env and step it does what gymnasium-robotics' Fetch `step` does to the simulation: the
    finger controls (position actuators: joint position + command), the mocap re-centred on the
    welded gripper body and moved by 5 cm x the displacement (its quaternion plus gymnasium-
    robotics' fixed (1, 0, 1, 0)), the `n_substeps` `mj_step`s and, for Push, the blocked fingers
    set back to 0 and `mj_forward`. The observation reads the same sites and joints; the velocity
    Jacobians and per-joint name look-ups of gymnasium-robotics' observation (which the 16-D
    observation drops) are skipped. Euler angles (gymnasium-robotics' `mat2euler`) and goal
    distances are computed for the whole batch (the distance's dot product per env, as
    `np.linalg.norm` does). Resets, states and rendering stay the envs' own. Results are bit for
    bit those of `BatchedEnv` (tested over whole episodes).
    """

    def __init__(self, envs: list[TaskEnv], threads: int = 1):
        super().__init__(envs, threads)
        self.fetch_envs: list[FetchTaskEnv] = [env.unwrapped for env in envs]
        first = self.fetch_envs[0]
        if not isinstance(first, FetchTaskEnv) or any(type(e) is not type(first) for e in self.fetch_envs):
            raise TypeError("FetchBatchedEnv runs FetchTaskEnvs of one kind only")
        sim = first.fetch
        model = sim.model
        self._end_on_success = np.array([e.end_on_success for e in self.fetch_envs])
        self._block_gripper = sim.block_gripper
        self._n_substeps = sim.n_substeps
        self._grip_site, self._object_site = model.site("robot0:grip").id, model.site("object0").id
        robot_joints = [n for n in sim._model_names.joint_names if n.startswith("robot")]
        # gymnasium-robotics' gripper state: the last two robot joints' positions.
        self._finger_adr = [int(model.joint(n).qposadr[0]) for n in robot_joints[-2:]]
        blocked = ("robot0:l_gripper_finger_joint", "robot0:r_gripper_finger_joint")
        self._blocked_adr = [int(model.joint(n).qposadr[0]) for n in blocked]
        # ctrl_set_action: a position actuator's target is its joint's position plus the command.
        self._ctrl_adr = [
            int(model.jnt_qposadr[model.actuator_trnid[i, 0]]) if model.actuator_biastype[i] != 0 else -1
            for i in range(model.nu)
        ]
        # reset_mocap2body_xpos: (mocap, welded body) of each weld.
        self._welds = []
        for eq_type, obj1, obj2 in zip(model.eq_type, model.eq_obj1id, model.eq_obj2id, strict=True):
            if eq_type == mujoco.mjtEq.mjEQ_WELD:
                mocap = model.body_mocapid[obj1]
                self._welds.append(
                    (int(mocap), int(obj2)) if mocap != -1 else (int(model.body_mocapid[obj2]), int(obj1))
                )
        self._models = [env.fetch.model for env in self.fetch_envs]
        self._datas = [env.fetch.data for env in self.fetch_envs]
        n = self.num_envs
        self._grip = np.zeros((n, 3))
        self._object = np.zeros((n, 3))
        self._object_xmat = np.zeros((n, 9))
        self._fingers = np.zeros((n, 2))
        self._goal = np.zeros((n, 3))
        self._sq_dist = np.zeros(n)

    def step(self, actions: np.ndarray) -> BatchStep:
        space = self.single_action_space
        actions = np.clip(np.asarray(actions, dtype=np.float64), space.low, space.high)
        pos_deltas = actions[:, :3] * 0.05  # gymnasium-robotics' 5 cm per unit of displacement
        grippers = np.zeros(self.num_envs) if self._block_gripper or actions.shape[1] < 4 else actions[:, 3]
        rot = np.array([1.0, 0.0, 1.0, 0.0])
        grip, obj, xmat, fingers, goal = (
            self._grip,
            self._object,
            self._object_xmat,
            self._fingers,
            self._goal,
        )

        def advance(i: int) -> None:
            env, model, data = self.fetch_envs[i], self._models[i], self._datas[i]
            qpos = data.qpos
            for j, adr in enumerate(self._ctrl_adr):
                data.ctrl[j] = grippers[i] if adr < 0 else qpos[adr] + grippers[i]
            for mocap, body in self._welds:
                data.mocap_pos[mocap] = data.xpos[body] + pos_deltas[i]
                data.mocap_quat[mocap] = data.xquat[body] + rot
            mujoco.mj_step(model, data, nstep=self._n_substeps)
            if self._block_gripper:
                qpos[self._blocked_adr] = 0.0
                mujoco.mj_forward(model, data)
            site_xpos = data.site_xpos
            grip[i] = site_xpos[self._grip_site]
            obj[i] = site_xpos[self._object_site]
            xmat[i] = data.site_xmat[self._object_site]
            fingers[i] = qpos[self._finger_adr]
            goal[i] = env.fetch.goal

        self._each_env(advance)
        diff = obj - goal
        for i in range(self.num_envs):
            self._sq_dist[i] = diff[i].dot(diff[i])
        success = np.sqrt(self._sq_dist) < SUCCESS_DISTANCE
        rot_xy = mat2euler(xmat.reshape(-1, 3, 3))[:, :2]
        obs64 = np.concatenate([grip, obj, obj - grip, fingers, rot_xy, goal], axis=1)
        obs = obs64.astype(self._obs.dtype)
        final_obs = obs.copy()
        for env, row in zip(self.fetch_envs, obs64, strict=True):
            env._last_obs = row.copy()
        terminated = success & self._end_on_success
        truncated = self._end_episodes(obs, terminated.copy())
        return BatchStep(obs.copy(), success.astype(np.float32), terminated, truncated, success, final_obs)


class _FetchExpert:
    """Proportional controller on phases: action = gain * (target - gripper), clipped to [-1, 1].

    Optional Gaussian noise (std `action_noise`, default 0) is added to the displacement part
    before clipping; the executed action is the one recorded.
    """

    def __init__(self, gain: float = 6.0, action_noise: float = 0.0, seed: int | None = None):
        self.gain = gain
        self.action_noise = action_noise
        self.rng = np.random.default_rng(seed)
        self.phase = 0

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        self.phase = 0

    def _move(self, grip: np.ndarray, target: np.ndarray) -> np.ndarray:
        return self._displace(target - grip)

    def _displace(self, offset: np.ndarray) -> np.ndarray:
        move = self.gain * offset
        if self.action_noise > 0:
            move = move + self.rng.normal(0.0, self.action_noise, size=3)
        return np.clip(move, -1.0, 1.0)


class FetchPushExpert(_FetchExpert):
    """Lift 8 cm, move 10 cm behind the block on the goal-to-block line, descend, push.

    While pushing, the target is the goal shifted back along the push direction, so the block
    stops on the goal; the expert goes back to the approach phases when the gripper loses the
    push line (the block slid sideways).
    """

    lift = 0.08
    back = 0.10
    contact = 0.035  # gripper-to-block-centre distance when touching

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = obs.astype(np.float64)
        grip, obj, goal = obs[0:3], obs[3:6], obs[13:16]
        d = goal[:2] - obj[:2]
        u = d / max(np.linalg.norm(d), 1e-6)
        behind = obj[:2] - self.back * u
        high = obj[2] + self.lift
        if self.phase == 0:  # lift
            target = np.array([grip[0], grip[1], high])
            if grip[2] > high - 0.02:
                self.phase = 1
        if self.phase == 1:  # move behind the block at height
            target = np.array([behind[0], behind[1], high])
            if np.linalg.norm(grip[:2] - behind) < 0.02:
                self.phase = 2
        if self.phase == 2:  # descend behind the block
            target = np.array([behind[0], behind[1], obj[2]])
            if abs(grip[2] - obj[2]) < 0.02:
                self.phase = 3
        if self.phase == 3:  # push toward the goal
            rel = grip[:2] - obj[:2]
            lateral = abs(rel[0] * u[1] - rel[1] * u[0])
            if lateral > 0.02 or rel @ u > 0:
                self.phase = 0
                return self.act(obs)
            stop = goal[:2] - self.contact * u
            target = np.array([stop[0], stop[1], obj[2]])
        return self._move(grip, target).astype(np.float32)


class FetchPickExpert(_FetchExpert):
    """The original's pick-and-place script, phase by phase (each left once its distance is
    under the threshold, never re-entered): (0) 3 cm above the block, opening (+0.05), until
    within 5 mm; (1) onto the block, closing (-0.005), until within 5 mm; (2) the block to the
    goal (gain x (goal - block)), closing, until within 1 cm; (3) still, closing, to the end of
    the episode. The finger command is added to the fingers' position (position actuators),
    so -0.005 closes them 5 mm per step at most and then presses on the block."""

    above = 0.03
    open_command = 0.05
    close_command = -0.005

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = obs.astype(np.float64)
        obj, to_block, goal = obs[3:6], obs[6:9], obs[13:16]
        if self.phase == 0:  # above the block, opening
            offset = to_block + [0.0, 0.0, self.above]
            if np.linalg.norm(offset) >= 0.005:
                return np.append(self._displace(offset), self.open_command).astype(np.float32)
            self.phase = 1
        if self.phase == 1:  # onto the block, closing
            if np.linalg.norm(to_block) >= 0.005:
                return np.append(self._displace(to_block), self.close_command).astype(np.float32)
            self.phase = 2
        if self.phase == 2:  # the block to the goal
            if np.linalg.norm(goal - obj) >= 0.01:
                return np.append(self._displace(goal - obj), self.close_command).astype(np.float32)
            self.phase = 3
        return np.array([0.0, 0.0, 0.0, self.close_command], dtype=np.float32)  # hold


def _spec(
    name: str,
    env_cls: type[FetchTaskEnv],
    expert: type,
    card: str,
    episodes: int = 100,
    transitions: int | None = None,
    record_to_horizon: bool = False,
) -> TaskSpec:
    actions = ("dx", "dy", "dz") + (("gripper",) if env_cls._action_dim == 4 else ())
    return TaskSpec(
        name=name,
        env_type=f"drail_{name}",
        gym_id=f"lerobot_drail/{env_cls.__name__.removesuffix('Env')}-v0",
        description=env_cls._description,
        obs_names=OBS_NAMES,
        action_names=actions,
        horizon=env_cls._horizon,
        fps=25,
        robot_type="fetch",
        make_env=env_cls,
        make_expert=expert,
        success_metric=True,
        record_options={"noise": 1.0} | ({"end_on_success": False} if record_to_horizon else {}),
        train_options={"noise": 1.5},
        default_episodes=episodes,
        default_transitions=transitions,
        dataset_card=card,
        batched_env=FetchBatchedEnv,
    )


FETCH_PUSH = register_task(_spec("fetch_push", FetchPushEnv, FetchPushExpert, "fetch_push.md", episodes=664))
# The original's pick demonstrations run to the step limit (the object held at the goal after
# the first success) and keep the episodes successful at their last step; its dataset is the
# first 10000 transitions of those.
FETCH_PICK = register_task(
    _spec(
        "fetch_pick",
        FetchPickEnv,
        FetchPickExpert,
        "fetch_pick.md",
        transitions=10000,
        record_to_horizon=True,
    )
)
