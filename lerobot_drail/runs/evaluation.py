"""Evaluating policies on the tasks: vectorised, seeded rollouts written in LeRobot's eval_info
schema (`lerobot_drail.runs.eval_schema`).

`evaluate_policy` runs `n_episodes` episodes over `n_envs` task envs stepped together, with one
batched `policy.select_action` call per step. Episode `i` always uses env seed `seed + i`, so
per-episode results do not depend on `n_envs` for a deterministic policy. (A stochastic policy
draws its noise from torch's global generator, seeded with `seed` inside an isolated RNG scope,
so results are reproducible for a given `(seed, n_envs)`.) A checkpoint to evaluate is loaded
with `lerobot_drail.runs.checkpoint.load_policy`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.utils.constants import OBS_IMAGE, OBS_STATE
from torch import nn

from lerobot_drail.blocks.nn import torch_threads
from lerobot_drail.runs.eval_schema import build_eval_info, episode_record
from lerobot_drail.tasks.registry import TaskSpec

# --- video -------------------------------------------------------------------------------------


class _VideoWriter:
    """Streams RGB frames into an H.264 mp4 (no frame buffering)."""

    def __init__(self, path: Path, fps: int):
        self.path = path
        self.fps = fps
        self._container = None
        self._stream = None

    def add(self, frame: np.ndarray) -> None:
        import av

        if self._container is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._container = av.open(str(self.path), mode="w")
            h, w = frame.shape[:2]
            self._stream = self._container.add_stream("libx264", rate=self.fps)
            # yuv420p needs even sizes
            self._stream.height, self._stream.width = h - h % 2, w - w % 2
            self._stream.pix_fmt = "yuv420p"
        h, w = self._stream.height, self._stream.width
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame[:h, :w, :3]), format="rgb24")
        for packet in self._stream.encode(vf):
            self._container.mux(packet)

    def close(self) -> None:
        if self._container is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
            self._container = None


# --- evaluation --------------------------------------------------------------------------------


@dataclass
class _Episode:
    index: int
    seed: int
    sum_reward: float = 0.0
    max_reward: float = -np.inf
    success: bool = False
    length: int = 0
    video: _VideoWriter | None = None


def _check_markov(policy: Any) -> None:
    config = getattr(policy, "config", None)
    n_obs = getattr(config, "n_obs_steps", 1) or 1
    n_act = getattr(config, "n_action_steps", 1) or 1
    if n_obs > 1 or n_act > 1:
        raise ValueError(
            "evaluate_policy steps episodes that start at different times in one batch, which needs a "
            f"policy without observation history or action queues (n_obs_steps={n_obs}, "
            f"n_action_steps={n_act}); evaluate this policy with lerobot-eval instead"
        )


def evaluate_policy(
    policy: Any,
    task: TaskSpec,
    n_episodes: int = 100,
    seed: int = 1000,
    n_envs: int = 10,
    options: dict[str, Any] | None = None,
    preprocessor: Any = None,
    postprocessor: Any = None,
    video_dir: Path | None = None,
    n_videos: int = 0,
    progress: bool = False,
    num_threads: int | None = 1,
) -> dict[str, Any]:
    """Runs `n_episodes` episodes of `task` and returns LeRobot's eval_info dict plus
    `per_episode` and `eval_settings`.

    `policy` needs `select_action({"observation.state": (B, obs_dim)}) -> (B, action_dim)`
    (pixel tasks: `{"observation.image": (B, C, H, W) float in [0, 1]}`, as in LeRobot) and
    `reset()`; `options` override `task.train_options`; `preprocessor`/`postprocessor` are
    LeRobot processor pipelines applied around the policy. Videos of the first `n_videos`
    episodes are written to `video_dir/eval_episode_<i>.mp4`. `num_threads` is torch's intra-op
    thread count during the rollout (restored afterwards; None keeps it); the per-step batches
    are small.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if n_videos < 0:
        raise ValueError(f"n_videos must be >= 0, got {n_videos}")
    if n_videos > 0 and video_dir is None:
        raise ValueError("n_videos > 0 needs a video_dir")
    _check_markov(policy)
    n_videos = min(n_videos, n_episodes)
    n_envs = min(n_envs, n_episodes)
    opts = task.env_options(options)
    if n_videos:
        os.environ.setdefault("MUJOCO_GL", "egl")  # read when the first offscreen renderer is made
    render_mode = "rgb_array" if n_videos else None
    envs = [task.make_env(render_mode=render_mode, **opts) for _ in range(n_envs)]
    fps = int(envs[0].metadata.get("render_fps", task.fps))
    device = _policy_device(policy)

    start = time.perf_counter()
    was_training = bool(getattr(policy, "training", False))
    if isinstance(policy, nn.Module):
        policy.eval()
    finished: list[_Episode] = []
    obs_space = envs[0].observation_space
    obs = np.zeros((n_envs, *obs_space.shape), dtype=obs_space.dtype)
    slots: list[_Episode | None] = [None] * n_envs
    next_episode = 0

    def start_episode(i: int) -> None:
        """Puts the next pending episode (if any) into env slot `i`."""
        nonlocal next_episode
        if next_episode >= n_episodes:
            slots[i] = None
            return
        ep = _Episode(next_episode, seed + next_episode)
        next_episode += 1
        obs[i], _ = envs[i].reset(seed=ep.seed)
        if ep.index < n_videos:
            ep.video = _VideoWriter(Path(video_dir) / f"eval_episode_{ep.index}.mp4", fps)
            ep.video.add(envs[i].render())
        slots[i] = ep

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_episodes, desc=f"eval {task.name}", unit="ep")
    try:
        with (
            torch_threads(num_threads),
            torch.random.fork_rng(devices=_cuda_devices(device)),
            torch.inference_mode(),
        ):
            torch.manual_seed(seed)
            policy.reset()
            for i in range(n_envs):
                start_episode(i)
            while True:
                active = [i for i, ep in enumerate(slots) if ep is not None]
                if not active:
                    break
                actions = policy_actions(policy, obs[active], task, device, preprocessor, postprocessor)
                for row, i in enumerate(active):
                    ep = slots[i]
                    assert ep is not None
                    next_obs, reward, terminated, truncated, info = envs[i].step(actions[row])
                    ep.sum_reward += float(reward)
                    ep.max_reward = max(ep.max_reward, float(reward))
                    ep.success = ep.success or bool(info.get("is_success", False))
                    ep.length += 1
                    obs[i] = next_obs
                    if ep.video is not None:
                        ep.video.add(envs[i].render())
                    if terminated or truncated:
                        if ep.video is not None:
                            ep.video.close()
                        finished.append(ep)
                        if bar is not None:
                            bar.update(1)
                        start_episode(i)
    finally:
        for ep in slots:
            if ep is not None and ep.video is not None:
                ep.video.close()
        for env in envs:
            env.close()
        if bar is not None:
            bar.close()
        if isinstance(policy, nn.Module):
            policy.train(was_training)

    elapsed = time.perf_counter() - start
    finished.sort(key=lambda e: e.index)
    video_paths = [str(Path(video_dir) / f"eval_episode_{i}.mp4") for i in range(n_videos)]
    return _eval_info(policy, task, finished, seed, n_envs, opts, elapsed, video_paths)


def _policy_device(policy: Any) -> torch.device:
    if isinstance(policy, nn.Module):
        for p in policy.parameters():
            return p.device
        for b in policy.buffers():
            return b.device
    return torch.device("cpu")


def _cuda_devices(device: torch.device) -> list[int]:
    return [device.index or 0] if device.type == "cuda" else []


def policy_actions(
    policy: Any, obs: np.ndarray, task: TaskSpec, device: torch.device, preprocessor: Any, postprocessor: Any
) -> np.ndarray:
    """The policy's actions (float32 [B, action_dim]) for a batch of task observations, through
    its processors as LeRobot runs them."""
    tensor = torch.from_numpy(np.ascontiguousarray(obs)).to(device)
    if task.image_shape is not None:  # uint8 frames -> float [0, 1], what LeRobot batches carry
        batch: dict[str, Any] = {OBS_IMAGE: tensor.to(torch.float32) / 255.0}
    else:
        batch = {OBS_STATE: tensor}
    if preprocessor is not None:
        batch["task"] = [task.description] * len(obs)
        batch = preprocessor(batch)
    action = policy.select_action(batch)
    if postprocessor is not None:
        action = postprocessor(action)
    action = torch.as_tensor(action).detach().to("cpu", torch.float32).numpy()
    if action.shape != (len(obs), task.action_dim):
        raise ValueError(
            f"policy returned actions of shape {action.shape}, expected {(len(obs), task.action_dim)}"
        )
    return action


def _eval_info(
    policy: Any,
    task: TaskSpec,
    episodes: list[_Episode],
    seed: int,
    n_envs: int,
    options: dict[str, Any],
    elapsed: float,
    video_paths: list[str],
) -> dict[str, Any]:
    config = getattr(policy, "config", None)
    stochastic = getattr(config, "stochastic_eval", None)
    per_episode = [
        episode_record(e.index, e.sum_reward, e.max_reward, e.success, e.seed, e.length) for e in episodes
    ]
    settings = {
        "task": task.name,
        "gym_id": task.gym_id,
        "env_type": task.env_type,
        "n_episodes": len(episodes),
        "seed": seed,
        "n_envs": n_envs,
        "options": options,
        "stochastic": None if stochastic is None else bool(stochastic),
        "policy_type": getattr(config, "type", type(policy).__name__),
        "success_metric": task.success_metric,
    }
    return build_eval_info(per_episode, task.env_type, elapsed, video_paths, settings)


class UniformRandomPolicy:
    """Actions uniform on the task's action box (seeded): the random-policy baseline that
    benchmarks evaluate next to a trained policy, on the same episodes."""

    def __init__(self, task: TaskSpec, seed: int = 0):
        space = task.make_env().action_space
        self.low = torch.as_tensor(space.low, dtype=torch.float32)
        self.high = torch.as_tensor(space.high, dtype=torch.float32)
        self.generator = torch.Generator().manual_seed(seed)

    def reset(self) -> None:
        pass

    def select_action(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        n = next(v for v in batch.values() if isinstance(v, torch.Tensor)).shape[0]
        return self.low + (self.high - self.low) * torch.rand(n, self.low.shape[0], generator=self.generator)
