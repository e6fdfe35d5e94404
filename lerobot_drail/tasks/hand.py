"""HandRotate: in-hand rotation of a block about its z axis with the Shadow Dexterous Hand.

The simulator is gymnasium-robotics' `HandManipulateBlockRotateZ-v1` (MuJoCo; the target
position is ignored, the target rotation is about z only) with the paper's protocol: the
initial and target z rotations come from narrow ranges, the episode has 50 steps and ends on
success.

Observation (68, float32), in order:

* 0:24   hand joint positions (`robot0:` joints WRJ1 ... THJ0, the model's joint order),
* 24:48  hand joint velocities (same joints),
* 48:54  block velocity (free joint: linear x, y, z, then angular x, y, z),
* 54:61  achieved goal: block position x, y, z and orientation quaternion w, x, y, z,
* 61:68  desired goal: 3 zeros (the target position is ignored, so its position part is
  zeroed) and the target quaternion w, x, y, z.

Entries 0:61 are gymnasium-robotics' 61-D `observation`, 61:68 its `desired_goal` with the
position zeroed. Action (20): absolute joint-position targets of the 20 actuators in [-1, 1]
(scaled to each actuator's control range, as in gymnasium-robotics). One step is 20 MuJoCo
substeps of 2 ms (25 fps).

Rotation error: the angle of the rotation between the block's and the target's orientations,
`2 arccos |q_block . q_target|` (gymnasium-robotics' rotation distance, made independent of
the quaternions' signs); the target is a pure z rotation. Success when the error is below
0.1 rad, which ends the episode. Reward (dense, for training an expert by RL):
`-error + 1` on the step that succeeds, `-error` otherwise.

Noise level r (option `noise`, r > 0) scales only the jitter of the block's initial position,
the resting position plus N(0, (0.005 r)^2) per axis (gymnasium-robotics' jitter at r = 1), as
in the authors' code (goal_prox/envs/hand/manipulate.py, where the noise ratio multiplies that
jitter and the rotation ranges do not depend on it). The rotations are drawn from fixed ranges,
the same at every r: initial block z rotation U(-pi/12, pi/12), target z rotation
U(pi/3, 2 pi/3) (the paper's ranges; the authors' code draws the target from
U(pi/4, 5 pi/12), an open difference: our expert and its demonstrations use the paper's range,
docs/protocol-audit.md), both about the block's resting orientation (the identity
quaternion). The hand then settles for 10 steps with the neutral action before the episode starts, as in
gymnasium-robotics (which redraws when the block falls off the palm); settling turns the block
by up to about 0.2 rad, so the first observed z rotation is near, not exactly at, the drawn one.
Demonstrations use r = 1, training r = 1.5.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.shadow_dexterous_hand.manipulate_block import MujocoHandBlockEnv

from lerobot_drail.experts import policy_expert
from lerobot_drail.tasks.base import TaskEnv, get_mujoco_state, set_mujoco_state
from lerobot_drail.tasks.registry import TaskSpec, register_task

SUCCESS_ROTATION = 0.1  # rad
SUCCESS_BONUS = 1.0
INITIAL_HALF_RANGE = np.pi / 12
TARGET_CENTRE = np.pi / 2
TARGET_HALF_RANGE = np.pi / 6
POSITION_STD = 0.005  # m, per axis
SETTLE_STEPS = 10
DESCRIPTION = "HandRotate: rotate the block in the hand to the target orientation"

HAND_JOINTS = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1", "FFJ0",
    "MFJ3", "MFJ2", "MFJ1", "MFJ0",
    "RFJ3", "RFJ2", "RFJ1", "RFJ0",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip
ACTUATORS = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1",
    "MFJ3", "MFJ2", "MFJ1",
    "RFJ3", "RFJ2", "RFJ1",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip
OBS_NAMES = (
    tuple(f"qpos_{j}" for j in HAND_JOINTS)
    + tuple(f"qvel_{j}" for j in HAND_JOINTS)
    + ("block_vx", "block_vy", "block_vz", "block_wx", "block_wy", "block_wz")
    + ("block_x", "block_y", "block_z", "block_qw", "block_qx", "block_qy", "block_qz")
    + ("goal_x", "goal_y", "goal_z", "goal_qw", "goal_qx", "goal_qy", "goal_qz")
)
ACTION_NAMES = tuple(f"A_{a}" for a in ACTUATORS)
OBS_DIM = len(OBS_NAMES)
ACHIEVED_QUAT = slice(57, 61)
GOAL_QUAT = slice(64, 68)


def check_noise(noise: float) -> float:
    """`noise` as a float, or ValueError unless it is a finite number > 0."""
    noise = float(noise)
    if not (np.isfinite(noise) and noise > 0):
        raise ValueError(
            f"noise must be a finite number > 0 (it scales the jitter of the block's initial "
            f"position), got {noise:g}"
        )
    return noise


def initial_range(noise: float) -> tuple[float, float]:
    """Low/high of the block's initial z rotation (rad); the same at every noise level."""
    return -INITIAL_HALF_RANGE, INITIAL_HALF_RANGE


def target_range(noise: float) -> tuple[float, float]:
    """Low/high of the target z rotation (rad); the same at every noise level."""
    return TARGET_CENTRE - TARGET_HALF_RANGE, TARGET_CENTRE + TARGET_HALF_RANGE


def position_std(noise: float) -> float:
    """Std (m, per axis) of the block's initial position jitter at noise level `noise`."""
    return POSITION_STD * noise


def z_quat(angle: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by `angle` about z."""
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def rotation_error(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between two orientations given as unit quaternions (..., 4)."""
    dot = np.abs(np.sum(np.asarray(quat_a) * np.asarray(quat_b), axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


def z_angle(quat: np.ndarray) -> np.ndarray:
    """Rotation about z (yaw, rad) of orientations given as quaternions (..., 4) (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(quat), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class _RotateSim(MujocoHandBlockEnv):
    """gymnasium-robotics' block env with the initial and target rotations drawn from the
    task's ranges and the initial position jitter scaled by the noise level."""

    def __init__(self, noise: float, render_mode: str | None = None):
        self.noise = noise
        super().__init__(
            target_position="ignore", target_rotation="z", reward_type="dense", render_mode=render_mode
        )
        self._object_qpos = self._utils.get_joint_qpos(self.model, self.data, "object:joint")
        self._center_site = self._model_names.site_name2id["object:center"]
        self._zero_action = np.zeros(20)
        self.initial_angle = self.target_angle = 0.0  # the drawn z rotations of the last reset

    def _reset_sim(self) -> bool:
        mj = self._mujoco
        mj.mj_resetData(self.model, self.data)  # also clears the solver warm start: same seed, same episode
        self.data.time = self.initial_time
        self.data.qpos[:] = self.initial_qpos
        self.data.qvel[:] = self.initial_qvel
        rest = self._object_qpos
        self.initial_angle = angle = float(self.np_random.uniform(*initial_range(self.noise)))
        pos = rest[:3] + self.np_random.normal(size=3, scale=position_std(self.noise))
        quat = _quat_mul(rest[3:], z_quat(angle))
        self._utils.set_joint_qpos(self.model, self.data, "object:joint", np.concatenate([pos, quat]))
        for _ in range(SETTLE_STEPS):
            self._set_action(self._zero_action)
            try:
                mj.mj_step(self.model, self.data, nstep=self.n_substeps)
            except Exception:  # an unstable draw: gymnasium-robotics redraws
                return False
        mj.mj_forward(self.model, self.data)
        return bool(self.data.site_xpos[self._center_site][2] > 0.04)  # still on the palm

    def _sample_goal(self) -> np.ndarray:
        position = self._utils.get_joint_qpos(self.model, self.data, "object:joint")[:3]
        self.target_angle = angle = float(self.np_random.uniform(*target_range(self.noise)))
        return np.concatenate([position, z_quat(angle)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w0, x0, y0, z0 = a
    w1, x1, y1, z1 = b
    return np.array(
        [
            w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
            w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
            w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
        ]
    )


class HandRotateEnv(TaskEnv):
    """HandRotate with a flat 68-D observation, dense reward, success ending the episode and
    noise level r. Steps MuJoCo directly (no dict observation, reward or info per step)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, noise: float = 1.0, render_mode: str | None = None):
        noise = check_noise(noise)
        super().__init__(50, DESCRIPTION, render_mode)
        self.noise = noise
        self.hand = _RotateSim(noise, render_mode=render_mode)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(len(ACTION_NAMES),), dtype=np.float32)
        model = self.hand.model
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / self.hand.dt)}
        joint = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"robot0:{j}") for j in HAND_JOINTS]
        block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object:joint")
        qpos_at, dof_at = model.jnt_qposadr[block], model.jnt_dofadr[block]
        self._hand_qpos = model.jnt_qposadr[joint].copy()
        self._block_qpos = np.arange(qpos_at, qpos_at + 7)  # position, quaternion
        self._qvel_index = np.r_[model.jnt_dofadr[joint], dof_at : dof_at + 6]  # hand, block velocity
        low, high = model.actuator_ctrlrange.T
        self._ctrl_low, self._ctrl_high = low.copy(), high.copy()
        self._ctrl_centre, self._ctrl_half = (high + low) / 2, (high - low) / 2
        self._obs = np.zeros(OBS_DIM)
        self._seed_pending: int | None = None

    @property
    def goal(self) -> np.ndarray:
        """The 7-D goal (block position when drawn, ignored; target quaternion)."""
        return self.hand.goal

    def _observe(self) -> np.ndarray:
        data, obs = self.hand.data, self._obs
        obs[0:24] = data.qpos[self._hand_qpos]
        obs[24:54] = data.qvel[self._qvel_index]
        obs[54:61] = data.qpos[self._block_qpos]
        obs[61:64] = 0.0
        obs[64:68] = self.hand.goal[3:]
        return obs

    def rotation_error(self) -> float:
        """Current angle between the block's and the target's orientations (rad)."""
        dot = abs(float(self._obs[ACHIEVED_QUAT] @ self._obs[GOAL_QUAT]))  # `rotation_error`, scalar
        return 2.0 * math.acos(min(dot, 1.0))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # The inner hand env (which draws the initial and target rotations) is seeded from the same seed.
        self._seed_pending = seed
        return super().reset(seed=seed, options=options)

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        seed, self._seed_pending = self._seed_pending, None
        hand = self.hand
        # gymnasium-robotics' reset without computing its dict observation.
        gym.Env.reset(hand, seed=seed)
        while not hand._reset_sim():
            pass
        hand.goal = hand._sample_goal()
        return self._observe()

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        hand = self.hand
        # gymnasium-robotics' absolute joint-position control (MujocoHandEnv._set_action).
        np.clip(
            self._ctrl_centre + action * self._ctrl_half, self._ctrl_low, self._ctrl_high, out=hand.data.ctrl
        )
        mujoco.mj_step(hand.model, hand.data, nstep=hand.n_substeps)
        obs = self._observe()
        error = self.rotation_error()
        success = error < SUCCESS_ROTATION
        return obs, -error + SUCCESS_BONUS * success, success, success

    def render(self):
        return self.hand.render()

    def close(self) -> None:
        self.hand.close()

    def _sim_state(self) -> dict[str, Any]:
        hand = self.hand
        return {
            "integration_state": get_mujoco_state(hand.model, hand.data),
            "goal": hand.goal.copy(),
            "hand_np_random": hand.np_random.bit_generator.state,
            "drawn_angles": [hand.initial_angle, hand.target_angle],
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        hand = self.hand
        set_mujoco_state(hand.model, hand.data, state["integration_state"])
        hand.goal = np.asarray(state["goal"], dtype=np.float64)
        hand.np_random.bit_generator.state = state["hand_np_random"]
        hand.initial_angle, hand.target_angle = state["drawn_angles"]
        self._observe()


HAND_ROTATE = register_task(
    TaskSpec(
        name="hand_rotate",
        env_type="drail_hand_rotate",
        gym_id="lerobot_drail/HandRotate-v0",
        description=DESCRIPTION,
        obs_names=OBS_NAMES,
        action_names=ACTION_NAMES,
        horizon=50,
        fps=25,
        robot_type="shadow_hand",
        make_env=HandRotateEnv,
        make_expert=policy_expert("hand_rotate"),
        success_metric=True,
        record_options={"noise": 1.0},
        train_options={"noise": 1.5},
        default_transitions=10000,
        dataset_card="hand_rotate.md",
    )
)
