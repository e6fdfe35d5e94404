"""Offline imitation: BC and the MLP diffusion policy, trained from the expert dataset alone.

`train_offline` runs `epochs` passes over the whole dataset (as recorded, not trimmed at the
first success) in shuffled minibatches of `batch_size` taken straight from the loaded tensors
(the last minibatch of an epoch may be smaller), with the policy's optimizer preset (Adam), its
gradient-norm clip and a learning rate decaying linearly to 0 over all steps. States are
normalised by the policy's LeRobot preprocessor built with the dataset's statistics; those
statistics are saved with the checkpoint's processors, so `lerobot_drail.runs.checkpoint.load_policy`
and `lerobot-eval` reproduce them. The run folder has the online trainer's layout
(`metrics.jsonl`, `checkpoints/<step>/pretrained_model`, `training_state`, `last`), with
checkpoints named by optimizer step; `--resume=true` continues from the last checkpoint
(saved at epoch ends), exactly when the RNG state is restored.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_drail.blocks.features import observation_features, task_obs_shape
from lerobot_drail.blocks.optim import build_optimizer
from lerobot_drail.blocks.vision import to_unit_frames
from lerobot_drail.data.load import ExpertTransitions
from lerobot_drail.runs.divergence import check_update
from lerobot_drail.tasks import TaskSpec
from lerobot_drail.training.config import TrainConfig
from lerobot_drail.training.run import TrainingLoop, TrainResult, load_expert, run_training

logger = logging.getLogger(__name__)

OFFLINE_POLICY_TYPES = ("bc", "diffusion_mlp")


def dataset_stats(expert: ExpertTransitions) -> dict[str, dict[str, torch.Tensor]]:
    """LeRobot-style per-feature statistics (mean, std, min, max) of the loaded transitions.

    Pixel observations (uint8 frames) get none: images are IDENTITY-normalised (the models
    scale frames to [0, 1] themselves)."""
    stats = {}
    columns = (
        [(ACTION, expert.actions)]
        if expert.obs.dim() > 2
        else [(OBS_STATE, expert.obs), (ACTION, expert.actions)]
    )
    for key, values in columns:
        stats[key] = {
            "mean": values.mean(0),
            "std": values.std(0, unbiased=False),
            "min": values.min(0).values,
            "max": values.max(0).values,
        }
    return stats


def configure_offline_policy(
    cfg: TrainConfig, task: TaskSpec, stats: dict[str, dict[str, torch.Tensor]]
) -> tuple[PreTrainedPolicy, Any, Any]:
    """The policy for the task's dims and its processors (normalisers hold `stats`)."""
    if cfg.policy.type not in OFFLINE_POLICY_TYPES:
        raise ValueError(
            f"reward_model is null, so this is offline training, which learns one of "
            f"{', '.join(OFFLINE_POLICY_TYPES)}; got policy.type={cfg.policy.type!r}"
        )
    cfg.policy.input_features = observation_features(task_obs_shape(task))
    cfg.policy.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(task.action_dim,))}
    policy = get_policy_class(cfg.policy.type)(cfg.policy, dataset_stats=stats)
    preprocessor, postprocessor = make_pre_post_processors(cfg.policy, dataset_stats=stats)
    return policy, preprocessor, postprocessor


class OfflineLoop(TrainingLoop):
    """The offline trainer: one `epoch()` is a shuffled pass over the normalised dataset; the
    harness (`run.run_training`) does the rest."""

    unit = "epoch"
    step_key = "step"

    def __init__(self, cfg: TrainConfig, task: TaskSpec):
        self.cfg = cfg
        self.expert = expert = load_expert(cfg, task, trim_at_success=False)
        self.dataset_stats = dataset_stats(expert)
        self.policy, self.preprocessor, self.postprocessor = configure_offline_policy(
            cfg, task, self.dataset_stats
        )
        self.obs_key = cfg.policy.obs_key
        device = torch.device(cfg.policy.device)
        self.policy.to(device)
        obs, actions = normalize_dataset(expert, self.preprocessor, self.obs_key)
        self.obs, self.actions = obs.to(device), actions.to(device)
        self.preset = cfg.policy.get_optimizer_preset()
        self.optimizer = build_optimizer(self.policy.get_optim_params(), self.preset, flush_denormals=True)
        self.optimizers = {"policy": self.optimizer}
        self.steps_per_epoch = math.ceil(len(expert) / cfg.batch_size)
        self.n_units = cfg.epochs
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.save_every, self.eval_every = cfg.save_every_epochs, cfg.eval_every_epochs
        self.policy.train()

    def steps(self, done: int) -> int:
        return done * self.steps_per_epoch

    def counters(self, done: int) -> dict[str, int]:
        return {"epoch": done, "step": self.steps(done)}

    def summary_counters(self, done: int) -> dict[str, int]:
        return {"env_steps": 0, "steps": self.steps(done), "epochs": done}  # no env interaction

    def epoch(self) -> dict[str, Any]:
        """One shuffled pass over the dataset; returns the epoch's metrics record."""
        policy, optimizer, batch_size = self.policy, self.optimizer, self.cfg.batch_size
        t0 = time.perf_counter()
        order = torch.randperm(len(self.expert))
        loss_sum = grad_norm_sum = 0.0
        info_sums: dict[str, float] = {}
        for i in range(self.steps_per_epoch):
            step = self.done * self.steps_per_epoch + i
            optimizer.param_groups[0]["lr"] = self.preset.lr * (1.0 - step / self.total_steps)
            idx = order[i * batch_size : (i + 1) * batch_size]
            loss, info = policy.forward({self.obs_key: self.obs[idx], ACTION: self.actions[idx]})
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(
                policy.parameters(), self.preset.grad_clip_norm, foreach=True
            )
            optimizer.step()
            loss_sum += loss.item()
            grad_norm_sum += grad_norm.item()
            for key, value in (info or {}).items():
                info_sums[key] = info_sums.get(key, 0.0) + value
        stats = {
            "loss": loss_sum / self.steps_per_epoch,
            "grad_norm": grad_norm_sum / self.steps_per_epoch,
            **{key: value / self.steps_per_epoch for key, value in info_sums.items()},
        }
        check_update("the epoch's updates", stats, "policy", policy)
        self.done += 1
        return {
            **self.counters(self.done),
            "steps_per_s": round(self.steps_per_epoch / (time.perf_counter() - t0), 1),
            "lr": optimizer.param_groups[0]["lr"],
            **stats,
        }

    run_unit = epoch

    def postfix(self, record: dict[str, Any]) -> dict[str, str]:
        return {"loss": f"{record['loss']:.4f}"}

    def state_dict(self) -> dict[str, Any]:
        return {"step": self.steps(self.done)}


def normalize_dataset(
    expert: ExpertTransitions, preprocessor: Any, obs_key: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """The whole dataset normalised once, through the same processor that evaluation uses.

    Pixel frames bypass it: their VISUAL step is the identity, and LeRobot's normaliser must not
    see uint8 tensors; they stay uint8 and the model scales each minibatch to [0, 1]."""
    with torch.no_grad():
        if expert.obs.dim() > 2:
            actions = torch.cat(
                [
                    preprocessor({obs_key: to_unit_frames(o), ACTION: a})[ACTION]
                    for o, a in zip(expert.obs.split(1024), expert.actions.split(1024), strict=True)
                ]
            )
            return expert.obs, actions
        data = preprocessor({OBS_STATE: expert.obs, ACTION: expert.actions})
        return data[OBS_STATE], data[ACTION]


def train_offline(cfg: TrainConfig) -> TrainResult:
    """Train a bc / diffusion_mlp policy on the expert dataset; returns the final checkpoint."""
    if cfg.epochs is None:
        raise ValueError(f"offline training of {cfg.policy.type!r} needs --epochs (passes over the dataset)")
    return run_training(cfg, OfflineLoop)
