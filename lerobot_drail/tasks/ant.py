"""AntReach: gymnasium's MuJoCo ant (`ant.xml`, `Ant-v5` machinery) walks to a goal 5 m away.

Episode: the ant starts in the xml's `init_qpos` standing pose at the origin; the goal is
`5 (cos a, sin a)` with a ~ U(0, pi), on the upper half circle around the start. One step is
10 MuJoCo substeps of 10 ms (RK4), so 0.1 s; horizon 50 steps. Success when the torso's xy is
within 0.5 m of the goal at any step: as in the authors' code (goal_prox/envs/ant.py) the
success flag is sticky and the episode runs its 50 steps (option `end_on_success`, off by
default, ends it on the first success instead: the expert was trained and its demonstrations
are recorded that way). There is no health termination: the original task never ends early,
gymnasium's torso height range (0.2, 1.0) does not
detect a flipped ant (its torso rests at z ~ 0.27) but ends random-action jumps (z up to ~2),
and early termination would bias the learned rewards of the imitation methods.

Noise eps (option `noise`, 0, 0.01, 0.03 or 0.05): qpos = init_qpos + U(-eps, eps) on every
coordinate (the torso quaternion is not renormalised, as in the authors' code); velocities
U(-0.005, 0.005) per coordinate at every noise level (the authors' reset). The paper
records demonstrations without noise and trains and evaluates at 0.03 (main results).

Observation (107, float32), in this order:

* [0:13]   qpos without torso x, y: torso z, torso quaternion (w, x, y, z), 8 joint angles
           (hip_1, ankle_1, ..., hip_4, ankle_4),
* [13:27]  qvel: torso linear velocity (3), torso angular velocity (3), 8 joint velocities,
* [27:105] MuJoCo `cfrc_ext` of the 13 bodies (world body excluded, it is always 0), 6 each
           (torque x, y, z, force x, y, z), clipped to [-1, 1]; all 0 with option
           `contact_forces: false`, as in the paper's runs (below),
* [105:107] goal - torso xy.

The original task's 132 dimensions come from a goal body with its own free joint in the model;
its qpos, qvel and contact entries carry no information beyond the goal-relative pair. Its
contact entries are all 0 in the paper's runs: mujoco-py 2.1 on MuJoCo 2.1 fills `cfrc_ext` only
through `mj_rnePostConstraint`, which MuJoCo 2.x calls only for force sensors, and the original's
ant.xml has none. The task's training and recording options set `contact_forces: false` to
match; the expert, trained on live contact forces, still acts on them (`with_contact_forces`).
Action (8): motor commands in [-1, 1] (gear 150) in ant.xml's actuator order: hip_4, ankle_4,
hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.

Reward (dense, for training an RL expert): with d the torso-to-goal distance before and after
the step and dt = 0.1 s,
``r = (d_before - d_after) / dt - c |a|^2 + 10 [success]``:
speed toward the goal in m/s, a control cost (option `ctrl_cost`, c = 0.05 by default) and a
bonus on the step that first reaches the goal. Option `flip_termination` (off by default) also ends an episode
once the torso is upside down (the z component of its up axis below 0), and option
`flip_penalty` (0 by default; needs `flip_termination`) subtracts a fixed amount on that step,
for training an expert that walks rather than tumbles; neither is part of the paper's protocol.
Option `goal_angles` ([0, 180] degrees by default, the paper's half circle) draws the goal
angle from a narrower range instead, for training the expert on the sector it acts in through
the ant's symmetries (`ant_symmetry.element_for_goal`); the default draws exactly as before.
Option `noise_range` ([low, high], off by default) replaces `noise` by a level drawn from
U(low, high) at each reset, for training an expert that copes with every level up to high.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.ant_v5 import AntEnv

from lerobot_drail.experts import policy_expert
from lerobot_drail.tasks.ant_layout import (
    ACTION_NAMES,
    ANT_XML,
    CONTACT_SLICE,
    GOAL_SLICE,
    OBS_DIM,
    OBS_NAMES,
)
from lerobot_drail.tasks.ant_symmetry import element_for_goal
from lerobot_drail.tasks.base import BatchedEnv, BatchStep, TaskEnv, get_mujoco_state, set_mujoco_state
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "AntReach: walk the ant to the goal on the half circle"
HORIZON = 50
FRAME_SKIP = 10  # ant.xml's timestep is 10 ms: 0.1 s per step
GOAL_RADIUS = 5.0
SUCCESS_DISTANCE = 0.5
NOISE_LEVELS = (0.0, 0.01, 0.03, 0.05)
CTRL_COST = 0.05
GOAL_ANGLES_DEG = (0.0, 180.0)  # the paper's goals: the upper half circle
SUCCESS_BONUS = 10.0
RESET_VELOCITY_NOISE = 0.005  # the authors' reset: qvel ~ U(-0.005, 0.005)
# A top-down-ish view of the half circle (the goal is drawn as a sphere of the success radius).
CAMERA = {
    "trackbodyid": -1,
    "distance": 15.0,
    "elevation": -60.0,
    "azimuth": 90.0,
    "lookat": np.array([0.0, 2.0, 0.0]),
}


def check_noise(noise: float) -> float:
    """The noise level as a float; ValueError unless it is a finite number >= 0."""
    noise = float(noise)
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(
            f"noise must be a finite number >= 0 (e.g. {', '.join(map(str, NOISE_LEVELS))}), got {noise}"
        )
    return noise


def _pair(value: tuple[float, float], name: str, what: str) -> tuple[float, float]:
    """`value` as two floats; ValueError naming option `name` otherwise."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two {what} [low, high], got {value!r}") from None
    return low, high


def check_noise_range(noise_range: tuple[float, float]) -> tuple[float, float]:
    """The noise range as two floats; ValueError unless 0 <= low <= high, both finite."""
    low, high = _pair(noise_range, "noise_range", "noise levels")
    if not (np.isfinite(high) and 0.0 <= low <= high):
        raise ValueError(f"noise_range must satisfy 0 <= low <= high, both finite, got {noise_range!r}")
    return low, high


def check_goal_angles(goal_angles: tuple[float, float]) -> tuple[float, float]:
    """The goal-angle range (degrees) as two floats; ValueError unless 0 <= low < high <= 180."""
    low, high = _pair(goal_angles, "goal_angles", "numbers in degrees")
    if not (0.0 <= low < high <= 180.0):
        raise ValueError(f"goal_angles must satisfy 0 <= low < high <= 180 (degrees), got {goal_angles!r}")
    return low, high


class AntReachEnv(TaskEnv):
    """AntReach on gymnasium's `Ant-v5` simulation with the paper's protocol (see the module)."""

    def __init__(
        self,
        noise: float = 0.0,
        ctrl_cost: float = CTRL_COST,
        flip_termination: bool = False,
        flip_penalty: float = 0.0,
        end_on_success: bool = False,
        goal_angles: tuple[float, float] = GOAL_ANGLES_DEG,
        noise_range: tuple[float, float] | None = None,
        contact_forces: bool = True,
        render_mode: str | None = None,
    ):
        self.noise = check_noise(noise)
        self.contact_forces = bool(contact_forces)
        self.noise_range = None if noise_range is None else check_noise_range(noise_range)
        self.goal_angles = check_goal_angles(goal_angles)
        self.end_on_success = bool(end_on_success)
        self.found_goal = False  # sticky: the goal was reached at some step of this episode
        self.flip_termination = bool(flip_termination)
        self.flip_penalty = float(flip_penalty)
        if not (np.isfinite(self.flip_penalty) and self.flip_penalty >= 0):
            raise ValueError(f"flip_penalty must be a finite number >= 0, got {flip_penalty}")
        if self.flip_penalty and not self.flip_termination:
            raise ValueError(
                "flip_penalty is paid when a flip ends the episode: it needs flip_termination: true"
            )
        self.ctrl_cost = float(ctrl_cost)
        if not (np.isfinite(self.ctrl_cost) and self.ctrl_cost >= 0):
            raise ValueError(f"ctrl_cost must be a finite number >= 0, got {ctrl_cost}")
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        # Only the simulation, initial pose and renderer of AntEnv are used: its reward,
        # observation, reset noise and health check are replaced.
        self.ant = AntEnv(
            xml_file=ANT_XML,
            frame_skip=FRAME_SKIP,
            default_camera_config=CAMERA,
            reset_noise_scale=0.0,
            terminate_when_unhealthy=False,
            render_mode=render_mode,
        )
        self.model, self.data = self.ant.model, self.ant.data
        self.dt = self.ant.dt
        self.init_qpos = self.model.numeric("init_qpos").data.copy()
        self.goal = np.array([0.0, GOAL_RADIUS])
        self._goal_angles_rad = tuple(float(np.radians(a)) for a in self.goal_angles)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(len(ACTION_NAMES),), dtype=np.float32)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / self.dt)}
        self._obs = np.zeros(OBS_DIM)
        self._contact = self._obs[CONTACT_SLICE].reshape(-1, 6)

    def distance(self) -> float:
        """Torso-to-goal distance in the xy plane."""
        q = self.data.qpos
        return float(np.hypot(self.goal[0] - q[0], self.goal[1] - q[1]))

    def torso_up_z(self) -> float:
        """z component of the torso's up axis: 1 upright, below 0 upside down."""
        _, x, y, _ = self.data.qpos[3:7]
        return float(1.0 - 2.0 * (x * x + y * y))

    def _observe(self) -> np.ndarray:
        obs, data = self._obs, self.data
        obs[0:13] = data.qpos[2:]
        obs[13:27] = data.qvel
        if self.contact_forces:
            np.clip(data.cfrc_ext[1:], -1.0, 1.0, out=self._contact)
        obs[GOAL_SLICE] = self.goal - data.qpos[:2]
        return obs

    def with_contact_forces(self, obs: np.ndarray) -> np.ndarray:
        """A copy of this env's latest observation `obs` with its contact entries filled from the
        simulation, whatever `contact_forces` says (for a policy trained on them)."""
        full = np.array(obs, dtype=np.float32)
        full[CONTACT_SLICE] = np.clip(self.data.cfrc_ext[1:], -1.0, 1.0).ravel()
        return full

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        mujoco.mj_resetData(self.model, self.data)
        if self.noise_range is not None:
            self.noise = float(self.np_random.uniform(*self.noise_range))
        # The authors' order of draws: velocities, then positions, then the goal.
        qvel = self.np_random.uniform(-RESET_VELOCITY_NOISE, RESET_VELOCITY_NOISE, self.model.nv)
        qpos = self.init_qpos + self.np_random.uniform(-self.noise, self.noise, self.model.nq)
        angle = self.np_random.uniform(*self._goal_angles_rad)
        self.goal = GOAL_RADIUS * np.array([np.cos(angle), np.sin(angle)])
        self.found_goal = False
        self.ant.set_state(qpos, qvel)
        mujoco.mj_rnePostConstraint(self.model, self.data)  # contact forces of the start pose
        return self._observe()

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        before = self.distance()
        self.ant.do_simulation(action, FRAME_SKIP)
        after = self.distance()
        first_success = not self.found_goal and after < SUCCESS_DISTANCE
        self.found_goal = self.found_goal or first_success
        flipped = not self.found_goal and self.flip_termination and self.torso_up_z() < 0.0
        reward = (
            (before - after) / self.dt
            - self.ctrl_cost * float(action @ action)
            + SUCCESS_BONUS * first_success
            - self.flip_penalty * flipped
        )
        terminated = (self.end_on_success and self.found_goal) or flipped
        return self._observe(), reward, self.found_goal, terminated

    def render(self):
        # The goal is not part of the model: draw it as a marker (cleared after every frame).
        viewer = self.ant.mujoco_renderer._get_viewer(self.render_mode)
        viewer.add_marker(
            pos=np.array([*self.goal, 0.05]),
            size=np.full(3, SUCCESS_DISTANCE),
            rgba=np.array([1.0, 0.2, 0.2, 0.5]),
        )
        return self.ant.render()

    def close(self) -> None:
        self.ant.close()

    def _sim_state(self) -> dict[str, Any]:
        return {
            "mujoco": get_mujoco_state(self.model, self.data),
            "goal": self.goal.copy(),
            "found_goal": self.found_goal,
        }

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        set_mujoco_state(self.model, self.data, state["mujoco"])
        mujoco.mj_rnePostConstraint(self.model, self.data)
        self.goal = np.asarray(state["goal"], dtype=np.float64)
        self.found_goal = bool(state.get("found_goal", False))


class AntReachBatchedEnv(BatchedEnv):
    """`BatchedEnv` over `AntReachEnv`s that steps their MuJoCo data directly.

    Per env and step it does what `AntReachEnv.step` does through `AntEnv.do_simulation`: set
    the control, run the `FRAME_SKIP` `mj_step`s and `mj_rnePostConstraint` (the observation's
    contact forces), then computes the distances, the sticky success, flips, rewards and the
    observations for the whole batch in numpy, with the env's operations in the env's order (the
    control cost's dot product stays per env: BLAS may sum it in another order than numpy).
    Resets, states and rendering stay the envs' own; each env's options (`ctrl_cost`,
    `flip_termination`, `flip_penalty`, `end_on_success`, `contact_forces`) are its own. Results are bit for bit
    those of `BatchedEnv` (tested over whole episodes).
    """

    def __init__(self, envs: list[TaskEnv], threads: int = 1):
        super().__init__(envs, threads)
        self.ant_envs: list[AntReachEnv] = [env.unwrapped for env in envs]
        if not all(isinstance(env, AntReachEnv) for env in self.ant_envs):
            raise TypeError("AntReachBatchedEnv runs AntReachEnvs only")
        self._dt = self.ant_envs[0].dt
        if any(env.dt != self._dt for env in self.ant_envs):
            raise ValueError("AntReachBatchedEnv needs envs with the same step length")
        self._ctrl_cost = np.array([env.ctrl_cost for env in self.ant_envs])
        self._flip_termination = np.array([env.flip_termination for env in self.ant_envs])
        self._flip_penalty = np.array([env.flip_penalty for env in self.ant_envs])
        self._end_on_success = np.array([env.end_on_success for env in self.ant_envs])
        self._contact_forces = np.array([env.contact_forces for env in self.ant_envs])
        self._models = [env.model for env in self.ant_envs]
        self._datas = [env.data for env in self.ant_envs]
        # MjData's arrays never move: keep views of them instead of re-fetching every step.
        self._ctrls = [data.ctrl for data in self._datas]
        self._qposs = [data.qpos for data in self._datas]
        self._qvels = [data.qvel for data in self._datas]
        self._cfrcs = [data.cfrc_ext for data in self._datas]
        model, n = self._models[0], self.num_envs
        self._qpos = np.zeros((n, model.nq))
        self._qvel = np.zeros((n, model.nv))
        self._cfrc = np.zeros((n, model.nbody, 6))
        self._xy_before = np.zeros((n, 2))
        self._goal = np.zeros((n, 2))
        self._found = np.zeros(n, dtype=bool)
        self._action_sq = np.zeros(n)

    def step(self, actions: np.ndarray) -> BatchStep:
        space = self.single_action_space
        actions = np.clip(np.asarray(actions, dtype=np.float64), space.low, space.high)
        qpos, qvel, cfrc, goal = self._qpos, self._qvel, self._cfrc, self._goal

        def advance(i: int) -> None:
            env, model, data = self.ant_envs[i], self._models[i], self._datas[i]
            goal[i] = env.goal
            self._found[i] = env.found_goal
            self._xy_before[i] = self._qposs[i][:2]
            action = actions[i]
            self._action_sq[i] = action @ action
            self._ctrls[i][:] = action
            mujoco.mj_step(model, data, nstep=FRAME_SKIP)
            mujoco.mj_rnePostConstraint(model, data)
            qpos[i] = self._qposs[i]
            qvel[i] = self._qvels[i]
            cfrc[i] = self._cfrcs[i]

        self._each_env(advance)
        before = np.hypot(goal[:, 0] - self._xy_before[:, 0], goal[:, 1] - self._xy_before[:, 1])
        after = np.hypot(goal[:, 0] - qpos[:, 0], goal[:, 1] - qpos[:, 1])
        first_success = ~self._found & (after < SUCCESS_DISTANCE)
        found = self._found | first_success
        x, y = qpos[:, 4], qpos[:, 5]  # the torso quaternion's x, y: `torso_up_z`
        flipped = ~found & self._flip_termination & (1.0 - 2.0 * (x * x + y * y) < 0.0)
        reward = (
            (before - after) / self._dt
            - self._ctrl_cost * self._action_sq
            + SUCCESS_BONUS * first_success
            - self._flip_penalty * flipped
        )
        terminated = (self._end_on_success & found) | flipped
        obs64 = np.empty((self.num_envs, OBS_DIM))
        obs64[:, 0:13] = qpos[:, 2:]
        obs64[:, 13:27] = qvel
        obs64[:, CONTACT_SLICE] = np.clip(cfrc[:, 1:], -1.0, 1.0).reshape(self.num_envs, -1)
        obs64[~self._contact_forces, CONTACT_SLICE] = 0.0
        obs64[:, GOAL_SLICE] = goal - qpos[:, :2]
        obs = obs64.astype(self._obs.dtype)
        final_obs = obs.copy()
        for env, found_goal in zip(self.ant_envs, found.tolist(), strict=True):
            env.found_goal = found_goal
        truncated = self._end_episodes(obs, terminated)
        return BatchStep(obs.copy(), reward.astype(np.float32), terminated, truncated, found, final_obs)


ANT_REACH = register_task(
    TaskSpec(
        name="ant_reach",
        env_type="drail_ant_reach",
        gym_id="lerobot_drail/AntReach-v0",
        description=DESCRIPTION,
        obs_names=OBS_NAMES,
        action_names=ACTION_NAMES,
        horizon=HORIZON,
        fps=10,
        robot_type="ant",
        make_env=AntReachEnv,
        # The expert acts through the ant's symmetries: each episode's goal direction is turned
        # into the 45-degree sector where the trained policy is best (tasks/ant_symmetry.py).
        make_expert=policy_expert(
            "ant_reach",
            observe=lambda env, obs: env.unwrapped.with_contact_forces(obs),
            symmetry=element_for_goal,
            symmetry_note="acting through the ant's eight symmetries, which turn each episode's goal "
            "direction into the 135-180 degree sector where the policy is best",
        ),
        success_metric=True,
        # The paper records demonstrations without noise and trains at 0.03. The recorded
        # demonstrations end on their first success (the authors' run the full 50 steps and
        # their learners cut them there; an open difference for BC, docs/protocol-audit.md).
        # The paper's runs saw no contact forces (all 0, see the module): neither do the learners
        # nor the recorded demonstrations.
        record_options={"noise": 0.0, "end_on_success": True, "contact_forces": False},
        train_options={
            "noise": 0.03,
            "contact_forces": False,
            "ctrl_cost": CTRL_COST,
            "flip_termination": False,
            "flip_penalty": 0.0,
            "end_on_success": False,
            "goal_angles": list(GOAL_ANGLES_DEG),
            "noise_range": None,
        },
        default_transitions=10000,
        dataset_card="ant_reach.md",
        batched_env=AntReachBatchedEnv,
    )
)
