"""A trained policy of this package as a demonstrator: `lerobot-drail-convert
--source=policy:<checkpoint or hub id>` records its episodes as a dataset.

`load_demonstrator` takes any reference `load_policy` takes (a run folder, a checkpoint, a
local-hub or Hugging Face Hub repo id), the task (default the checkpoint's) and task options
(on top of those the checkpoint was trained with, as `lerobot-drail-eval` does), and checks the
policy's dims against the task. The policy acts as it is evaluated: its own `select_action`
through its processors (a PPO policy with `stochastic_eval` samples, else takes its mean), its
noise drawn from torch's generator seeded with the recording seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_drail.runs.checkpoint import (
    check_policy_task,
    find_checkpoint,
    load_policy,
    read_training_summary,
    recorded_task,
)
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.tasks.registry import TaskSpec, get_task, is_family_task

PREFIX = "policy:"


@dataclass
class PolicyDemonstrator:
    """The `Expert` protocol (`reset`, `act`) over a loaded policy and its processors."""

    reference: str
    folder: Path  # the checkpoint folder the reference resolved to
    task: TaskSpec
    policy: Any
    preprocessor: Any
    postprocessor: Any
    trained_task: str | None
    training: dict[str, Any] = field(default_factory=dict)  # the checkpoint's training summary

    @property
    def policy_type(self) -> str:
        return str(getattr(self.policy.config, "type", type(self.policy).__name__))

    @property
    def stochastic(self) -> bool | None:
        value = getattr(self.policy.config, "stochastic_eval", None)
        return None if value is None else bool(value)

    @property
    def summary(self) -> str:
        """One line for dataset cards: which policy recorded the episodes, and how it acts."""
        trained = self.training.get("env_steps")
        steps = f" for {trained:,} env steps" if isinstance(trained, int) else ""
        method = self.training.get("method")
        how = f" ({method})" if method and method != self.policy_type else ""
        acting = {True: "sampling its actions", False: "with its mean action"}.get(self.stochastic, "")
        return (
            f"the {self.policy_type} policy `{self.reference}`{how}, trained on task "
            f"{self.trained_task or 'unrecorded'}{steps}" + (f", {acting}" if acting else "")
        )

    def reset(self, env: Any, obs: np.ndarray) -> None:
        self.policy.reset()

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> np.ndarray:
        device = next(iter(self.policy.parameters())).device
        batch = np.asarray(obs)[None]
        return policy_actions(self.policy, batch, self.task, device, self.preprocessor, self.postprocessor)[0]


def load_demonstrator(
    reference: str,
    task_name: str | None = None,
    options: dict[str, Any] | None = None,
    seed: int = 0,
    device: str = "cpu",
    hub_dir: str | None = None,
) -> tuple[PolicyDemonstrator, dict[str, Any]]:
    """The policy `reference` names as a demonstrator of `task_name` (default the checkpoint's
    task; both must agree when given) and the task options to record with: the checkpoint's
    training options, overridden by `options`. Raises ValueError (or FileNotFoundError) with
    one line naming the problem."""
    reference = reference.removeprefix(PREFIX)
    if not reference:
        raise ValueError(f"--source={PREFIX} needs a checkpoint folder or a hub repo id after '{PREFIX}'")
    ckpt = find_checkpoint(reference, hub_dir=hub_dir)
    trained_task = recorded_task(ckpt.pretrained_dir)
    if task_name and not is_family_task(task_name):
        get_task(task_name)  # an unknown task: its own error first
    if task_name and trained_task and task_name != trained_task:
        raise ValueError(
            f"--task={task_name} contradicts policy {reference}, which was trained on task {trained_task}"
        )
    name = task_name or trained_task
    if not name:
        raise ValueError(f"policy {reference} records no task; pass --task=<name>")
    training = read_training_summary(ckpt.pretrained_dir)
    merged = {**(training.get("env_options") or {}), **(options or {})}
    task = get_task(name, merged)
    task.check_options(merged)
    policy, pre, post, _ = load_policy(ckpt, device=device)
    check_policy_task(policy, task, reference, trained_task)
    torch.manual_seed(seed)
    demonstrator = PolicyDemonstrator(reference, ckpt.folder, task, policy, pre, post, trained_task, training)
    return demonstrator, merged
