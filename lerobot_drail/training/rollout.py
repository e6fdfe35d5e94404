"""The one rollout buffer and the collector that fills it from a `BatchedEnv`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from lerobot_drail.blocks.nn import host_normalizer, torch_threads
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.tasks.base import BatchedEnv


@dataclass
class Rollout:
    """n_steps x n_envs transitions, preallocated once and refilled every iteration.

    `obs` are normalised with the running statistics of the moment they were collected (what
    the policy saw); pixel observations are stored as the env's uint8 frames (the identity
    normaliser), (n_steps, n_envs, C, H, W). `actions` are the stored actions, the ones PPO's
    likelihood ratio and the discriminator see: the sampled Gaussian actions, clipped to the
    action space when the collector's `clip_actions` is on; `log_probs` are always those of the
    unclipped samples. `env_actions` are the clipped actions the env executed.
    `done` marks the last transition of an episode; `bootstrap` holds V(final observation)
    where the episode was truncated by the time limit, so returns are bootstrapped there.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    env_actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    env_rewards: torch.Tensor
    done: torch.Tensor
    bootstrap: torch.Tensor
    last_value: torch.Tensor

    @classmethod
    def allocate(
        cls,
        n_steps: int,
        n_envs: int,
        obs_dim: int | Sequence[int],
        action_dim: int,
        obs_dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
    ) -> Rollout:
        def zeros(*shape: int) -> torch.Tensor:
            return torch.zeros(*shape, dtype=torch.float32, device=device)

        obs_shape = (obs_dim,) if isinstance(obs_dim, int) else tuple(obs_dim)
        return cls(
            obs=torch.zeros(n_steps, n_envs, *obs_shape, dtype=obs_dtype, device=device),
            actions=zeros(n_steps, n_envs, action_dim),
            env_actions=zeros(n_steps, n_envs, action_dim),
            log_probs=zeros(n_steps, n_envs),
            values=zeros(n_steps, n_envs),
            rewards=zeros(n_steps, n_envs),
            env_rewards=zeros(n_steps, n_envs),
            done=zeros(n_steps, n_envs),
            bootstrap=zeros(n_steps, n_envs),
            last_value=zeros(n_envs),
        )

    @property
    def n_steps(self) -> int:
        return self.obs.shape[0]

    @property
    def n_envs(self) -> int:
        return self.obs.shape[1]

    def flat(self, name: str) -> torch.Tensor:
        """A field with the (step, env) dims merged."""
        value = getattr(self, name)
        return value.reshape(-1, *value.shape[2:])


@dataclass
class EpisodeStats:
    """Running per-env accumulators and the episodes completed since the last `pop`."""

    n_envs: int
    returns: np.ndarray = field(init=False)
    lengths: np.ndarray = field(init=False)
    successes: np.ndarray = field(init=False)
    completed: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.returns = np.zeros(self.n_envs)
        self.lengths = np.zeros(self.n_envs, dtype=np.int64)
        self.successes = np.zeros(self.n_envs, dtype=bool)

    def update(self, reward: np.ndarray, success: np.ndarray, finished: np.ndarray) -> None:
        self.returns += reward
        self.lengths += 1
        self.successes |= success
        for i in np.flatnonzero(finished):
            self.completed.append(
                {
                    "return": float(self.returns[i]),
                    "length": int(self.lengths[i]),
                    "success": bool(self.successes[i]),
                }
            )
            self.returns[i], self.lengths[i], self.successes[i] = 0.0, 0, False

    def pop(self) -> list[dict[str, float]]:
        done, self.completed = self.completed, []
        return done

    def state_dict(self) -> dict[str, Any]:
        return {
            "returns": self.returns.tolist(),
            "lengths": self.lengths.tolist(),
            "successes": self.successes.tolist(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.returns = np.asarray(state["returns"], dtype=np.float64)
        self.lengths = np.asarray(state["lengths"], dtype=np.int64)
        self.successes = np.asarray(state["successes"], dtype=bool)


# Fields the collector writes on the host every step: on the CPU the rollout buffer's own memory,
# on another device host arrays copied into the buffer once per rollout.
HOST_FIELDS = ("env_actions", "env_rewards", "done", "bootstrap")


class RolloutCollector:
    """Steps the policy in the batched env for `n_steps`, one batched forward per step.

    The policy's running observation normaliser is updated with every observation it acts on.
    The step's small-array work (normaliser update, normalisation, action clipping, buffer
    writes) runs in numpy on views of the rollout buffer, and the policy through a
    `RolloutSampler`: the same operations as `normalizer.update` / `normalize` and
    `policy.sample_normalized`, with a fraction of torch's per-op overhead, so the rollouts
    and the normaliser's moments are bit for bit theirs. The moments are written back to the
    normaliser's buffers once, at the end of `collect`.

    The rollout buffer lives on the policy's device. The envs step on the CPU; with the policy
    on another device (a GPU), each step moves the batch of normalised observations to the
    device and the batch of sampled actions back, and the host-side fields (`HOST_FIELDS`) go
    to the device once per rollout (steps with a time-limit truncation also move those envs'
    final observations and values).
    """

    def __init__(
        self,
        envs: BatchedEnv,
        policy: PPOPolicy,
        n_steps: int,
        seed: int,
        clip_actions: bool = False,
        bootstrap_truncations: bool = True,
    ):
        self.envs = envs
        self.clip_actions = clip_actions
        self.bootstrap_truncations = bootstrap_truncations
        self.policy = policy
        self.device = device = policy.log_std.device
        obs_space = envs.single_observation_space
        action_dim = envs.single_action_space.shape[0]
        # Pixel observations (uint8) are kept as uint8; vector observations are float32.
        if obs_space.dtype not in (np.uint8, np.float32):
            raise TypeError(f"observations must be float32 vectors or uint8 frames, got {obs_space.dtype}")
        obs_dtype = torch.uint8 if obs_space.dtype == np.uint8 else torch.float32
        self.rollout = ro = Rollout.allocate(
            n_steps, envs.num_envs, obs_space.shape, action_dim, obs_dtype, device=device
        )
        self.action_low = np.asarray(envs.single_action_space.low, dtype=np.float32)
        self.action_high = np.asarray(envs.single_action_space.high, dtype=np.float32)
        self._device_bounds = (
            torch.from_numpy(self.action_low).to(device),
            torch.from_numpy(self.action_high).to(device),
        )
        self.obs: np.ndarray = envs.reset(seed=seed)
        self.episodes = EpisodeStats(envs.num_envs)
        # Per-step views of the buffer for the policy, and numpy arrays for the rest.
        self._rows = {name: getattr(ro, name).unbind(0) for name in ("obs", "actions", "log_probs", "values")}
        self._on_cpu = device.type == "cpu"
        self._host = self._host_arrays()

    def _host_arrays(self) -> dict[str, np.ndarray]:
        """What `collect` writes in numpy: on the CPU the buffer's own memory (`HOST_FIELDS`, the
        normalised observations and the actions; no copies at all), else host arrays of
        `HOST_FIELDS`."""
        ro = self.rollout
        if self._on_cpu:
            return {name: getattr(ro, name).numpy() for name in (*HOST_FIELDS, "obs", "actions")}
        return {name: np.zeros(getattr(ro, name).shape, dtype=np.float32) for name in HOST_FIELDS}

    def collect(self) -> Rollout:
        # The rollout's torch work is a few small ops per step. With more intra-op threads their
        # workers spin after every op and take the core that the env's threads step on, so the
        # rollout runs them on one thread whatever the trainer's thread count.
        with torch_threads(1), torch.inference_mode():
            return self._collect()

    def _collect(self) -> Rollout:
        ro, envs, device, on_cpu = self.rollout, self.envs, self.device, self._on_cpu
        normalizer = host_normalizer(self.policy.obs_normalizer)
        sampler = self.policy.sampler()
        host, rows = self._host, self._rows
        host["bootstrap"].fill(0.0)
        obs = self.obs
        for step in range(ro.n_steps):
            normalizer.update(obs)
            if on_cpu:
                normalizer.normalize(obs, out=host["obs"][step])
                obs_n = rows["obs"][step]
            else:  # the step's one transfer to the device
                obs_n = rows["obs"][step].copy_(torch.from_numpy(normalizer.normalize(obs)))
            value = sampler.sample(obs_n, rows["actions"][step], rows["log_probs"][step])[2]
            rows["values"][step].copy_(value)
            # ... and its one transfer back
            action = host["actions"][step] if on_cpu else rows["actions"][step].cpu().numpy()
            env_action = np.minimum(action, self.action_high, out=host["env_actions"][step])
            np.maximum(env_action, self.action_low, out=env_action)
            if self.clip_actions:  # the stored action is the executed one
                if on_cpu:
                    action[...] = env_action
                else:
                    torch.clamp(rows["actions"][step], *self._device_bounds, out=rows["actions"][step])
            result = envs.step(env_action)
            finished = result.terminated | result.truncated
            host["env_rewards"][step] = result.reward
            host["done"][step] = finished
            if self.bootstrap_truncations and result.truncated.any():
                idx = np.flatnonzero(result.truncated)
                final_obs = torch.from_numpy(normalizer.normalize(result.final_obs[idx])).to(device)
                host["bootstrap"][step, idx] = sampler.value(final_obs).cpu().numpy()
            self.episodes.update(result.reward, result.success, finished)
            obs = self.obs = result.obs
        ro.last_value.copy_(sampler.value(torch.from_numpy(normalizer.normalize(obs)).to(device)))
        normalizer.write_back()
        if not on_cpu:
            for name in HOST_FIELDS:
                getattr(ro, name).copy_(torch.from_numpy(host[name]))
        return ro

    def state_dict(self) -> dict[str, Any]:
        return {"envs": self.envs.get_state(), "episodes": self.episodes.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.obs = self.envs.set_state(state["envs"])
        self.episodes.load_state_dict(state["episodes"])
