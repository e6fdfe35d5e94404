"""Rollout speed on Maze: the collector's per-step torch path (kept here as `ReferenceCollector`)
against `RolloutCollector`, in one run.

Each round collects one rollout with each collector (in rotating order, from the same torch RNG state,
each on its own envs with the same seed and a policy with the same weights) and checks that the
rollouts are identical. The env's share (`BatchedEnv.step`) is timed apart, so the policy
side is the rest of `collect()`. CPU time (process_time) is reported next to wall-clock time: on
a machine with other load, CPU time moves less. Medians over the rounds after a warm-up round.

    python scripts/bench/rollout.py --n_envs 32 --n_steps 128 --rounds 31 --ablation --out results/rollout/report

`--ablation` adds three variants of the new collector, each with one of its parts undone: the
normaliser in torch (`RunningMeanStd.update` / `normalize`), the policy through its modules
(`sample_normalized` / `forward_normalized`), and `torch.no_grad` in place of
`torch.inference_mode`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION

from lerobot_drail.blocks.features import observation_features
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy
from lerobot_drail.tasks.base import BatchedEnv
from lerobot_drail.tasks.maze import MAZE
from lerobot_drail.training import rollout as rollout_module
from lerobot_drail.training.rollout import EpisodeStats, Rollout, RolloutCollector

FIELDS = (
    "obs",
    "actions",
    "env_actions",
    "log_probs",
    "values",
    "env_rewards",
    "done",
    "bootstrap",
    "last_value",
)


ABLATIONS = {
    "new_torch_normalizer": "torch_normalizer",
    "new_module_policy": "module_policy",
    "new_no_grad": "no_grad",
}
ABLATION_LABELS = {
    "new_torch_normalizer": "new, normaliser in torch",
    "new_module_policy": "new, policy through its modules",
    "new_no_grad": "new, `no_grad` instead of `inference_mode`",
}


class ReferenceCollector:
    """The collector before its numpy fast path: torch ops for the normaliser update, the
    normalisation, `policy.sample_normalized`, clipping and every buffer write. The baseline here,
    and the reference that `RolloutCollector` must reproduce bit for bit (tests/test_rollout.py)."""

    def __init__(self, envs: BatchedEnv, policy: PPOPolicy, n_steps: int, seed: int):
        self.envs, self.policy = envs, policy
        obs_space = envs.single_observation_space
        obs_dtype = torch.uint8 if obs_space.dtype == np.uint8 else torch.float32
        action_dim = envs.single_action_space.shape[0]
        self.rollout = Rollout.allocate(n_steps, envs.num_envs, obs_space.shape, action_dim, obs_dtype)
        self.action_low = torch.as_tensor(envs.single_action_space.low, dtype=torch.float32)
        self.action_high = torch.as_tensor(envs.single_action_space.high, dtype=torch.float32)
        self.obs = torch.from_numpy(envs.reset(seed=seed))
        self.episodes = EpisodeStats(envs.num_envs)

    @torch.no_grad()
    def collect(self) -> Rollout:
        ro, policy, normalizer = self.rollout, self.policy, self.policy.obs_normalizer
        for step in range(ro.n_steps):
            normalizer.update(self.obs)
            obs_n = normalizer.normalize(self.obs)
            action, log_prob, value = policy.sample_normalized(obs_n)
            env_action = torch.maximum(torch.minimum(action, self.action_high), self.action_low)
            result = self.envs.step(env_action.numpy())
            finished = result.terminated | result.truncated
            ro.obs[step] = obs_n
            ro.actions[step] = action
            ro.env_actions[step] = env_action
            ro.log_probs[step] = log_prob
            ro.values[step] = value
            ro.env_rewards[step] = torch.from_numpy(result.reward)
            ro.done[step] = torch.from_numpy(finished)
            ro.bootstrap[step] = 0.0
            if result.truncated.any():
                idx = torch.from_numpy(np.flatnonzero(result.truncated))
                final_obs = normalizer.normalize(torch.from_numpy(result.final_obs[idx.numpy()]))
                ro.bootstrap[step, idx] = policy.forward_normalized(final_obs)[1]
            self.episodes.update(result.reward, result.success, finished)
            self.obs = torch.from_numpy(result.obs)
        ro.last_value = policy.forward_normalized(normalizer.normalize(self.obs))[1]
        return ro


class TorchNormalizer:
    """The `HostMeanStd` interface on the module's own torch `update` / `normalize` (ablation)."""

    def __init__(self, normalizer: torch.nn.Module):
        self.normalizer = normalizer

    def update(self, batch: np.ndarray) -> None:
        self.normalizer.update(torch.from_numpy(batch))

    def normalize(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        value = self.normalizer.normalize(torch.from_numpy(x)).numpy()
        if out is None:
            return value
        out[...] = value
        return out

    def write_back(self) -> None:
        pass


class ModuleSampler:
    """The `RolloutSampler` interface on the policy's module calls (ablation)."""

    def __init__(self, policy: PPOPolicy):
        self.policy = policy

    def sample(self, obs_n: torch.Tensor, action_out: torch.Tensor, log_prob_out: torch.Tensor):
        action, log_prob, value = self.policy.sample_normalized(obs_n)
        return action_out.copy_(action), log_prob_out.copy_(log_prob), value

    def value(self, obs_n: torch.Tensor) -> torch.Tensor:
        return self.policy.forward_normalized(obs_n)[1]


class AblatedCollector(RolloutCollector):
    """`RolloutCollector` with one part undone: "torch_normalizer", "module_policy" or "no_grad"."""

    def __init__(self, envs: Any, policy: PPOPolicy, n_steps: int, seed: int, undo: str):
        super().__init__(envs, policy, n_steps, seed)
        self.undo = undo
        if undo == "module_policy":
            policy.sampler = lambda: ModuleSampler(policy)

    def collect(self) -> Rollout:
        with contextlib.ExitStack() as stack:
            if self.undo == "torch_normalizer":
                stack.enter_context(_patched(rollout_module, "host_normalizer", TorchNormalizer))
            grad_mode = torch.no_grad() if self.undo == "no_grad" else torch.inference_mode()
            stack.enter_context(grad_mode)
            return RolloutCollector.collect.__wrapped__(self)


@contextlib.contextmanager
def _patched(module: Any, name: str, value: Any):
    original = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, original)


class TimedEnv:
    """Wraps a `BatchedEnv`, adding the wall and CPU time of its `step` calls to `spent`."""

    def __init__(self, env: BatchedEnv):
        self.env = env
        self.spent = {"wall": 0.0, "cpu": 0.0}

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def step(self, actions: np.ndarray):
        wall, cpu = time.perf_counter(), time.process_time()
        result = self.env.step(actions)
        self.spent["wall"] += time.perf_counter() - wall
        self.spent["cpu"] += time.process_time() - cpu
        return result


def maze_policy(seed: int) -> PPOPolicy:
    """A PPO policy of configs/maze/drail.yaml's shape ([64, 64] tanh) for Maze's dims."""
    torch.manual_seed(seed)
    config = PPOConfig(device="cpu", hidden_dims=[64, 64])
    config.input_features = observation_features((len(MAZE.obs_names),))
    config.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(MAZE.action_names),))}
    return PPOPolicy(config)


POLICY_CPU = "policy_cpu_us_per_step"


def paired_ratio(numerator: list[dict[str, float]], denominator: list[dict[str, float]], key: str) -> float:
    """Median over the rounds of numerator[key] / denominator[key] (same round)."""
    return statistics.median(a[key] / b[key] for a, b in zip(numerator, denominator, strict=True))


def time_collect(collector: Any, env: TimedEnv, n_steps: int, n_envs: int) -> dict[str, float]:
    env.spent = {"wall": 0.0, "cpu": 0.0}
    wall, cpu = time.perf_counter(), time.process_time()
    collector.collect()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    per_step = 1e6 / n_steps  # microseconds per batched step of n_envs envs
    return {
        "collect_wall_ms": wall * 1e3,
        "collect_cpu_ms": cpu * 1e3,
        "env_cpu_us_per_step": env.spent["cpu"] * per_step,
        "policy_wall_us_per_step": (wall - env.spent["wall"]) * per_step,
        "policy_cpu_us_per_step": (cpu - env.spent["cpu"]) * per_step,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n_envs", type=int, default=32)
    ap.add_argument("--n_steps", type=int, default=128)
    ap.add_argument("--rounds", type=int, default=15, help="measured rounds, after one warm-up round")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (training's default: 1)")
    ap.add_argument(
        "--ablation", action="store_true", help="also time the new collector with each part undone"
    )
    ap.add_argument("--out", type=Path, default=Path("results/rollout/report"))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    names = ["current", "new", *(ABLATIONS if args.ablation else [])]
    envs = {name: TimedEnv(MAZE.make_batched_env(args.n_envs)) for name in names}
    collectors: dict[str, Any] = {
        "current": ReferenceCollector(envs["current"], maze_policy(0), args.n_steps, seed=0),
        "new": RolloutCollector(envs["new"], maze_policy(0), args.n_steps, seed=0),
    }
    for name, undo in ABLATIONS.items():
        if name in names:
            collectors[name] = AblatedCollector(envs[name], maze_policy(0), args.n_steps, seed=0, undo=undo)
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in names}
    torch.manual_seed(0)
    for round_ in range(args.rounds + 1):
        shift = round_ % len(names)
        order = names[shift:] + names[:shift]
        rng = torch.get_rng_state()
        rollouts = {}
        for name in order:
            torch.set_rng_state(rng)
            row = time_collect(collectors[name], envs[name], args.n_steps, args.n_envs)
            rollouts[name] = {f: getattr(collectors[name].rollout, f).clone() for f in FIELDS}
            if round_ > 0:
                rows[name].append(row)
        for name in names[1:]:
            for field in FIELDS:
                if not torch.equal(rollouts["current"][field], rollouts[name][field]):
                    raise SystemExit(f"round {round_}: the {field} of {name} and current differ")
    med = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for name, rs in rows.items()}
    # Ratios of the same round's times (paired, so load that drifts between rounds cancels), medians.
    ratio = {k: paired_ratio(rows["current"], rows["new"], k) for k in rows["new"][0]}
    ablation_ratio = {name: paired_ratio(rows[name], rows["new"], POLICY_CPU) for name in names[2:]}
    slower = {
        name: sum(a[POLICY_CPU] > b[POLICY_CPU] for a, b in zip(rows[name], rows["new"], strict=True))
        for name in names[2:]
    }
    load = os.getloadavg()
    machine = {
        "platform": platform.platform(),
        "processor": platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "torch_threads": torch.get_num_threads(),
        "load_average_1_5_15_at_end": [round(x, 2) for x in load],
    }
    command = "python " + " ".join(sys.argv)
    c, n = med["current"], med["new"]
    lines = [
        "# Rollout speed on Maze: the collector's policy side, before and after",
        "",
        f"Command: `{command}`. Machine: {machine['platform']}, {machine['cores']} cores, torch "
        f"{machine['torch']}, numpy {machine['numpy']}, {machine['torch_threads']} torch thread(s), "
        f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min) at the end.",
        "",
        f"`collect()` of {args.n_envs} `MazeBatchedEnv` envs x {args.n_steps} steps with a [64, 64] PPO "
        f"policy; median of {args.rounds} rounds (one warm-up round dropped), the collectors taking "
        "turns within each round, in rotating order. Every round's rollouts were identical (all fields). "
        "*current* is the per-step torch path (`ReferenceCollector` in the script), *new* is "
        "`RolloutCollector`. The policy side is `collect()` minus the time inside `envs.step`.",
        "",
        "Times are medians over the rounds; ratios are medians of the same round's ratios.",
        "",
        "| per batched step | current | new | current / new |",
        "|---|---:|---:|---:|",
        f"| policy side, CPU us | {c['policy_cpu_us_per_step']:.0f} | {n['policy_cpu_us_per_step']:.0f} | "
        f"{ratio['policy_cpu_us_per_step']:.2f}x |",
        f"| policy side, wall us | {c['policy_wall_us_per_step']:.0f} | {n['policy_wall_us_per_step']:.0f} | "
        f"{ratio['policy_wall_us_per_step']:.2f}x |",
        f"| env (`envs.step`), CPU us | {c['env_cpu_us_per_step']:.0f} | {n['env_cpu_us_per_step']:.0f} | "
        f"{ratio['env_cpu_us_per_step']:.2f}x |",
        "",
        "| whole `collect()` | current | new | current / new |",
        "|---|---:|---:|---:|",
        f"| CPU ms | {c['collect_cpu_ms']:.0f} | {n['collect_cpu_ms']:.0f} | {ratio['collect_cpu_ms']:.2f}x |",
        f"| wall ms | {c['collect_wall_ms']:.0f} | {n['collect_wall_ms']:.0f} | {ratio['collect_wall_ms']:.2f}x |",
    ]
    if args.ablation:
        lines += [
            "",
            "What each part of the new collector buys (`--ablation`: the new collector with one part undone, "
            "timed in the same rounds):",
            "",
            "| variant | policy side, CPU us per step | vs new | rounds slower than new |",
            "|---|---:|---:|---:|",
            f"| new | {n[POLICY_CPU]:.0f} | 1.00x | |",
            *(
                f"| {ABLATION_LABELS[name]} | {med[name][POLICY_CPU]:.0f} | {ablation_ratio[name]:.2f}x | "
                f"{slower[name]} of {args.rounds} |"
                for name in names[2:]
            ),
        ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(
        json.dumps(
            {
                "command": command,
                "machine": machine,
                "n_envs": args.n_envs,
                "n_steps": args.n_steps,
                "identical_rollouts": True,
                "collectors": names,
                "median": med,
                "current_over_new": ratio,
                "ablation_policy_cpu_over_new": ablation_ratio,
                "ablation_rounds_slower_than_new": slower,
                "rounds": rows,
            },
            indent=2,
        )
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
