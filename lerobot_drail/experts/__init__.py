"""Experts trained by reinforcement learning (Walker, AntReach, HandRotate), shipped with the package.

Each `lerobot_drail/experts/<task>/` folder holds a PPO policy exported from a training run
(`config.json`, `model.safetensors`, the observation statistics inside) and `expert_info.json`
(the run, its env steps and the measured evaluation), so demonstrations can be recorded again
without retraining: `lerobot-drail-convert --task=<task>` uses it like a scripted expert.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

EXPERTS_DIR = Path(__file__).resolve().parent
EXPERT_INFO = "expert_info.json"


class MissingExpertError(FileNotFoundError):
    pass


def expert_dir(task_name: str) -> Path:
    return EXPERTS_DIR / task_name


class PolicyExpert:
    """A trained PPO policy used as a demonstrator: acts with the Gaussian mean by default
    (`stochastic=True` samples, seeded by `seed`).

    With `symmetry`, a function of an episode's first observation that returns a map of the
    task's symmetry group (with `observation(obs)` and `action_back(action)`, e.g.
    `lerobot_drail.tasks.ant_symmetry.element_for_goal`), the policy acts on the mapped copy
    of every observation of that episode and its action is mapped back; `symmetry_note` says so
    in dataset cards; `success_metric` (the task's) says whether its summary quotes the success
    rate. With `observe`, a function of the env and its observation that returns the observation
    the policy was trained on (e.g. AntReach's contact forces, which the task's observation
    leaves out), the policy acts on that instead."""

    def __init__(
        self,
        task_name: str,
        seed: int = 0,
        stochastic: bool = False,
        path: str | Path | None = None,
        symmetry: Callable[[np.ndarray], Any] | None = None,
        symmetry_note: str = "",
        success_metric: bool = True,
        observe: Callable[[Any, np.ndarray], np.ndarray] | None = None,
    ):
        from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy

        folder = Path(path) if path is not None else expert_dir(task_name)
        if not (folder / "model.safetensors").is_file():
            raise MissingExpertError(
                f"no trained {task_name} expert in {folder}; train one with "
                f"`lerobot-drail-train --config_path=configs/{task_name}/expert_ppo.yaml` and export it "
                f"with `python scripts/export_expert.py --task={task_name} --run=<run folder>`"
            )
        self.policy = PPOPolicy.from_pretrained(folder).eval()
        self.folder = folder
        info_file = folder / EXPERT_INFO
        self.info: dict[str, Any] = json.loads(info_file.read_text()) if info_file.is_file() else {}
        self.stochastic = stochastic
        self.generator = torch.Generator().manual_seed(seed)
        self.symmetry = symmetry
        self.symmetry_note = symmetry_note
        self.success_metric = success_metric
        self.observe = observe
        self._env: Any = None
        self._episode_map: Any = None

    @property
    def summary(self) -> str:
        """One line for dataset cards: how the expert was trained and what it measured."""
        if not self.info:
            return f"a PPO policy loaded from {self.folder.name}/"
        ev = self.info["evaluation"]["expert"]
        scored = f"return {ev['return_mean']:.1f} ± {ev['return_std']:.1f}"
        if self.success_metric:
            scored += f" and success {ev['pc_success']:.1f} %"
        acting = f" ({self.symmetry_note})" if self.symmetry is not None and self.symmetry_note else ""
        return (
            f"a PPO policy trained for {self.info['env_steps']:,} env steps on the task reward{acting}; "
            f"over {ev['n_episodes']} seeded evaluation episodes it scored {scored}"
        )

    def reset(self, env: Any, obs: np.ndarray) -> None:
        self._env = env
        obs = self._observed(obs)
        self._episode_map = self.symmetry(obs) if self.symmetry is not None else None

    def _observed(self, obs: np.ndarray) -> np.ndarray:
        if self.observe is None:
            return obs
        if self._env is None:
            raise RuntimeError("this expert reads its observation from the env: call reset() first")
        return self.observe(self._env, obs)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = self._observed(obs)
        if self.symmetry is not None:
            if self._episode_map is None:
                raise RuntimeError(
                    "this expert acts through a symmetry chosen per episode: call reset() first"
                )
            obs = self._episode_map.observation(np.asarray(obs))
        obs_n = self.policy.obs_normalizer.normalize(torch.as_tensor(obs, dtype=torch.float32)[None])
        mean, _ = self.policy.forward_normalized(obs_n)
        if self.stochastic:
            std = self.policy.log_std.exp()
            mean = mean + std * torch.randn(mean.shape, generator=self.generator)
        action = mean[0].numpy()
        return self._episode_map.action_back(action) if self.symmetry is not None else action


def policy_expert(
    task_name: str,
    symmetry: Callable[[np.ndarray], Any] | None = None,
    symmetry_note: str = "",
    success_metric: bool = True,
    observe: Callable[[Any, np.ndarray], np.ndarray] | None = None,
) -> Callable[..., PolicyExpert]:
    """The `TaskSpec.make_expert` of a task whose expert is a committed trained policy
    (`symmetry`, `symmetry_note`, `success_metric`, `observe`: as in `PolicyExpert`)."""

    def make(seed: int = 0, stochastic: bool = False, path: str | Path | None = None) -> PolicyExpert:
        return PolicyExpert(
            task_name,
            seed=seed,
            stochastic=stochastic,
            path=path,
            symmetry=symmetry,
            symmetry_note=symmetry_note,
            success_metric=success_metric,
            observe=observe,
        )

    return make


def export_expert(task_name: str, checkpoint: Path, info: dict[str, Any], dest: Path | None = None) -> Path:
    """Copy a training checkpoint's policy into the experts folder with its `expert_info.json`."""
    pretrained = Path(checkpoint) / "pretrained_model"
    if not (pretrained / "model.safetensors").is_file():
        raise FileNotFoundError(
            f"{checkpoint} is not a training checkpoint (no pretrained_model/model.safetensors)"
        )
    dest = Path(dest) if dest is not None else expert_dir(task_name)
    tmp = dest.with_name(f".tmp-{dest.name}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name in ("config.json", "model.safetensors"):
        shutil.copy2(pretrained / name, tmp / name)
    (tmp / EXPERT_INFO).write_text(json.dumps(info, indent=2) + "\n")
    if dest.exists():
        shutil.rmtree(dest)
    tmp.rename(dest)
    return dest
