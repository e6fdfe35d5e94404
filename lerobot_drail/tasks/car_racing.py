"""CarRacing: gymnasium `CarRacing-v3` (Box2D, continuous actions) seen through two stacked
64x64 grayscale frames.

Observation: uint8 (2, 64, 64), the previous and the current frame; each frame is the env's
96x96 RGB view converted to gray and resized to 64x64; at reset both slots hold the first
frame. Action (3): steer in [-1, 1], gas and brake in [0, 1]. Horizon 1000; the task is judged
by its return (the env reward: +1000/N per new road tile, -0.1 per step, -100 and the end of the
episode when the car leaves the playfield); `is_success` marks a finished lap.

Two renderers give the same observation:

* `renderer="reference"`: the env's own 96x96 `state_pixels` (pygame, 1000x800 then
  `smoothscale`), then `reference_frame` (OpenCV `COLOR_RGB2GRAY`, `INTER_AREA` to 64x64);
* `renderer="fast"` (default): the env skips its drawing in `step` and
  `car_racing_render.FastFrameRenderer` draws the 64x64 gray frame directly.

Seeds: `reset(seed=s)` builds the same track as `CarRacing-v3`'s `reset(seed=s)`; a reset
without a seed draws the track seed from the env's own generator.

Resume: a Box2D world cannot be restored from its bodies alone (contacts, the tiles under each
wheel and the tiles' colours live in callbacks), so `get_state` stores the episode's track seed
and the actions executed since its reset, and `set_state` rebuilds the track and replays them
without drawing (physics only), which reproduces the episode exactly: Box2D is
deterministic for a given sequence of calls, and the car's only collisions are sensor contacts
with road tiles, which do not depend on the world's earlier history.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.car_racing import CarRacing

from lerobot_drail.tasks.base import TaskEnv
from lerobot_drail.tasks.registry import TaskSpec, register_task

DESCRIPTION = "CarRacing: drive a lap of the track as fast as possible"
HORIZON = 1000
FRAME = 64
N_FRAMES = 2
RENDERERS = ("fast", "reference")
_SEED_BOUND = 2**31


def reference_frame(state_pixels: np.ndarray) -> np.ndarray:
    """The env's 96x96x3 RGB view -> the 64x64 uint8 gray frame (BT.601 luma, area resize)."""
    gray = cv2.cvtColor(np.ascontiguousarray(state_pixels), cv2.COLOR_RGB2GRAY)
    return cv2.resize(gray, (FRAME, FRAME), interpolation=cv2.INTER_AREA)


class _CarRacing(CarRacing):
    """gymnasium's CarRacing that can skip drawing its 96x96 state in `step`."""

    def __init__(self, draw_state: bool = True, **kwargs: Any):
        super().__init__(**kwargs)
        self.draw_state = draw_state

    def _render(self, mode: str):
        if mode == "state_pixels" and not self.draw_state:
            return None
        return super()._render(mode)


class CarRacingEnv(TaskEnv):
    """CarRacing-v3 with the paper's observation: two stacked 64x64 grayscale frames."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, renderer: str = "fast", render_mode: str | None = None):
        if renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}; got {renderer!r}")
        super().__init__(HORIZON, DESCRIPTION, render_mode)
        self.renderer = renderer
        self.car_env = _CarRacing(draw_state=renderer == "reference", render_mode=render_mode)
        self._fast = None
        if renderer == "fast":
            from lerobot_drail.tasks.car_racing_render import FastFrameRenderer

            self._fast = FastFrameRenderer()
        self.observation_space = gym.spaces.Box(0, 255, shape=(N_FRAMES, FRAME, FRAME), dtype=np.uint8)
        self.action_space = gym.spaces.Box(
            np.array([-1.0, 0.0, 0.0], dtype=np.float32), np.array([1.0, 1.0, 1.0], dtype=np.float32)
        )
        self._frames = np.zeros((N_FRAMES, FRAME, FRAME), dtype=np.uint8)
        self._track_seed: int | None = None
        self._actions: list[list[float]] = []

    # --- the Box2D env ---------------------------------------------------------------------
    @property
    def track(self) -> list[tuple[float, float, float, float]]:
        """The track's centre line: (alpha, beta, x, y) per road tile, in driving order."""
        return self.car_env.track

    @property
    def car(self):
        return self.car_env.car

    def frame(self, state_pixels: np.ndarray | None = None) -> np.ndarray:
        """The current 64x64 gray frame with this env's renderer."""
        if self._fast is not None:
            return self._fast.render(self.car_env)
        return reference_frame(self.car_env.state if state_pixels is None else state_pixels)

    def _reset_track(self, track_seed: int) -> np.ndarray:
        self._track_seed = track_seed
        self._actions = []
        state, _ = self.car_env.reset(seed=track_seed)
        if self._fast is not None:
            self._fast.reset(self.car_env)
        return state

    def _reset_sim(self, options: dict[str, Any] | None) -> np.ndarray:
        seed = self._seed_pending
        self._seed_pending = None
        track_seed = int(self.np_random.integers(_SEED_BOUND)) if seed is None else int(seed)
        state = self._reset_track(track_seed)
        self._frames[:] = self.frame(state)
        return self._frames.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._seed_pending = seed
        return super().reset(seed=seed, options=options)

    def _step_sim(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        self._actions.append([float(a) for a in action])
        state, reward, terminated, _, info = self.car_env.step(action)
        self._frames[0] = self._frames[1]
        self._frames[1] = self.frame(state)
        success = bool(info.get("lap_finished", False))
        return self._frames.copy(), float(reward), success, bool(terminated)

    def render(self):
        return self.car_env.render()

    def close(self) -> None:
        self.car_env.close()

    # --- exact resume by replay --------------------------------------------------------------
    def _sim_state(self) -> dict[str, Any]:
        if self._track_seed is None:
            raise RuntimeError("reset the env before saving its state")
        return {"track_seed": self._track_seed, "actions": [list(a) for a in self._actions]}

    def _set_sim_state(self, state: dict[str, Any]) -> None:
        actions = [np.asarray(a, dtype=np.float64) for a in state["actions"]]
        env = self.car_env
        self._reset_track(int(state["track_seed"]))
        frames = [self.frame(env.state)] if len(actions) < N_FRAMES else []
        draw_state = env.draw_state
        try:
            for k, action in enumerate(actions):
                # Only the last two frames are drawn.
                env.draw_state = draw_state and k >= len(actions) - N_FRAMES
                state, *_ = env.step(action)
                self._actions.append([float(a) for a in action])
                if k >= len(actions) - N_FRAMES:
                    frames.append(self.frame(state))
        finally:
            env.draw_state = draw_state
        frames = frames[-N_FRAMES:]
        self._frames[0] = frames[0]
        self._frames[1] = frames[-1]


class CarRacingExpert:
    """Pure pursuit on the track's centre line with a curvature-based speed profile.

    Steering aims at the centre-line point `lookahead + lookahead_per_speed * speed` ahead of
    the car's nearest track point: steer = clip(steer_gain * heading error, -1, 1). The target
    speed is the largest that can still slow down, at `decel`, to sqrt(lateral_accel / curvature)
    at every track point within `preview` of the car, capped at `max_speed`; gas and brake are
    proportional to the speed error, and gas is scaled by max(0, 1 - steer_gas_cut |steer|).
    It reads the track and the car's Box2D body, not the pixels; `seed` is accepted for the
    Expert protocol (the expert is deterministic).
    """

    def __init__(
        self,
        lookahead: float = 6.0,
        lookahead_per_speed: float = 0.12,
        steer_gain: float = 0.8,
        max_speed: float = 100.0,
        lateral_accel: float = 200.0,
        decel: float = 120.0,
        preview: float = 60.0,
        max_gas: float = 1.0,
        steer_gas_cut: float = 1.5,
        seed: int | None = None,
    ):
        self.lookahead = lookahead
        self.lookahead_per_speed = lookahead_per_speed
        self.steer_gain = steer_gain
        self.max_speed = max_speed
        self.lateral_accel = lateral_accel
        self.decel = decel
        self.preview = preview
        self.max_gas = max_gas
        self.steer_gas_cut = steer_gas_cut
        self._env: Any = None
        self._points = np.zeros((0, 2))
        self._arc = np.zeros(0)
        self._corner_speed = np.zeros(0)
        self._index = 0

    def reset(self, env: TaskEnv, obs: np.ndarray) -> None:
        inner = env.unwrapped
        assert isinstance(inner, CarRacingEnv), "CarRacingExpert drives a CarRacingEnv"
        self._env = inner
        track = np.asarray(inner.track, dtype=np.float64)
        self._points = track[:, 2:4]
        seg = np.linalg.norm(np.roll(self._points, -1, axis=0) - self._points, axis=1)
        self._arc = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each point (+ lap end)
        # Curvature from the heading change over +-2 tiles.
        beta = np.unwrap(track[:, 1])
        n = len(beta)
        lap_turn = beta[-1] - beta[0] + (beta[1] - beta[0])  # about +-2 pi
        ext = np.concatenate([beta[-2:] - lap_turn, beta, beta[:2] + lap_turn])
        curvature = np.abs(ext[4:] - ext[:-4]) / (4 * seg.mean())
        self._corner_speed = np.sqrt(self.lateral_accel / np.maximum(curvature, 1e-6))
        assert len(self._corner_speed) == n
        self._index = 0

    def _nearest(self, pos: np.ndarray) -> int:
        n = len(self._points)
        window = (self._index + np.arange(-5, 30)) % n
        d = np.linalg.norm(self._points[window] - pos, axis=1)
        self._index = int(window[np.argmin(d)])
        return self._index

    def _ahead(self, i: int, distance: float) -> int:
        """Index of the track point about `distance` along the track after point i."""
        lap = self._arc[-1]
        j = np.searchsorted(self._arc[:-1], (self._arc[i] + distance) % lap)
        return int(j % len(self._points))

    def act(self, obs: np.ndarray) -> np.ndarray:
        hull = self._env.car.hull
        pos, angle = np.array(hull.position, dtype=np.float64), float(hull.angle)
        speed = float(np.hypot(*hull.linearVelocity))
        i = self._nearest(pos)
        target = self._points[self._ahead(i, self.lookahead + self.lookahead_per_speed * speed)]
        forward = np.array([-math.sin(angle), math.cos(angle)])
        right = np.array([math.cos(angle), math.sin(angle)])
        delta = target - pos
        error = math.atan2(float(delta @ right), float(delta @ forward))  # > 0: target on the right
        steer = float(np.clip(self.steer_gain * error, -1.0, 1.0))

        n = len(self._points)
        ahead = (i + np.arange(int(self.preview / (self._arc[-1] / n)) + 1)) % n
        dist = (self._arc[ahead] - self._arc[i]) % self._arc[-1]
        allowed = np.sqrt(self._corner_speed[ahead] ** 2 + 2 * self.decel * dist)
        target_speed = min(self.max_speed, float(allowed.min()))
        gap = target_speed - speed
        # Less gas while steering: this rear-wheel-drive car oversteers under power.
        gas = float(np.clip(0.1 * gap, 0.0, self.max_gas) * max(0.0, 1.0 - self.steer_gas_cut * abs(steer)))
        brake = float(np.clip(-0.05 * gap, 0.0, 0.8))
        return np.array([steer, gas, brake], dtype=np.float32)


CAR_RACING = register_task(
    TaskSpec(
        name="car_racing",
        env_type="drail_car_racing",
        gym_id="lerobot_drail/CarRacing-v0",
        description=DESCRIPTION,
        obs_names=("frame_prev", "frame_current"),
        action_names=("steer", "gas", "brake"),
        horizon=HORIZON,
        fps=50,
        robot_type="box2d_car",
        make_env=CarRacingEnv,
        make_expert=CarRacingExpert,
        success_metric=False,
        record_options={"renderer": "fast"},
        train_options={"renderer": "fast"},
        default_episodes=1,
        default_transitions=671,  # the paper's dataset size
        dataset_card="car_racing.md",
        image_shape=(N_FRAMES, FRAME, FRAME),
    )
)
