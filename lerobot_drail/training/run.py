"""The training harness shared by the online and the offline loop.

`run_training` does everything around the learning itself, once for both trainers: it locks
the run folder, seeds, builds the loop, resumes it (weights, optimizers, RNG and the loop's own
state) or initialises it from another run, keeps `metrics.jsonl`, the progress bar and
TensorBoard, saves checkpoints with their provenance, evaluates periodically and at the end, and
reports the result.
A loop (`TrainingLoop`) advances training by one unit at a time: an online PPO iteration
(`OnlineLoop.iteration`) or an offline epoch (`OfflineLoop.epoch`). A unit whose numbers diverge
(a `lerobot_drail.runs.divergence.DivergenceError`) stops the run before it is logged or saved.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_drail.data.load import (
    DatasetError,
    ExpertTransitions,
    actions_outside_bounds,
    load_expert_transitions,
)
from lerobot_drail.runs import checkpoint as ckpt
from lerobot_drail.runs import provenance
from lerobot_drail.runs.divergence import DivergenceError
from lerobot_drail.runs.eval_schema import headline, headline_numbers
from lerobot_drail.runs.evaluation import evaluate_policy
from lerobot_drail.tasks import TaskSpec, get_task
from lerobot_drail.training.config import TrainConfig

logger = logging.getLogger(__name__)


@dataclass
class TrainResult:
    run_dir: Path
    checkpoint: Path
    env_steps: int
    final_eval: dict[str, Any] | None


class TrainingLoop:
    """What the harness needs from a trainer: its models, optimizers and counters, one unit of
    training (`run_unit`) and its own resumable state.

    `done` counts the completed units (`unit`: "iteration" or "epoch"); `steps(done)` converts
    it to the counter `step_key` of metrics records and checkpoint names."""

    unit: str
    step_key: str
    state_keys: tuple[str, ...] = ()
    policy: PreTrainedPolicy
    reward_model: torch.nn.Module | None = None
    optimizers: dict[str, torch.optim.Optimizer]
    expert: ExpertTransitions | None = None
    dataset_stats: dict[str, Any] | None = None
    preprocessor: Any = None
    postprocessor: Any = None
    n_units: int
    save_every: int  # units between checkpoints; 0: only the final one
    eval_every: int  # units between evaluations; 0: only the final one
    done: int = 0

    def run_unit(self) -> dict[str, Any]:
        """Train one unit; returns its metrics record (which starts with `counters()`). Raises
        `DivergenceError` where a loss, gradient, reward or weight is no longer finite."""
        raise NotImplementedError

    def steps(self, done: int) -> int:
        raise NotImplementedError

    def counters(self, done: int) -> dict[str, int]:
        """The leading fields of a metrics record after `done` units."""
        raise NotImplementedError

    def summary_counters(self, done: int) -> dict[str, int]:
        """The counters of `training_summary.json` after `done` units."""
        raise NotImplementedError

    def env_steps(self, done: int) -> int:
        """Environment steps taken in `done` units."""
        return 0

    def postfix(self, record: dict[str, Any]) -> dict[str, str]:
        """Progress-bar fields for a unit's record."""
        return {}

    def tensors(self) -> dict[str, torch.Tensor]:
        """The loop's tensors saved in `training_state/loop_tensors.safetensors`."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """The loop's JSON state saved in `training_state/loop_state.json`."""
        return {}

    def load_state_dict(self, tensors: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
        """Restore what `tensors` and `state_dict` saved."""

    def init_from(self, path: Path) -> None:
        """Start from another run's policy (`TrainConfig.init_from`)."""
        raise ValueError(f"init_from is for PPO runs; {type(self).__name__} does not support it")

    def close(self) -> None:
        """Release the loop's environments."""


def load_expert(cfg: TrainConfig, task: TaskSpec, trim_at_success: bool) -> ExpertTransitions:
    """The run's expert transitions (`cfg.dataset`); a missing folder names the settings and the
    command that records it."""
    root = Path(cfg.dataset.root)
    if not root.is_dir():
        raise DatasetError(
            f"no dataset at {root}; point --dataset.root at the expert dataset, or record one there "
            f"with lerobot-drail-convert --task={task.name} --root={root} --repo_id={cfg.dataset.repo_id}"
        )
    expert = load_expert_transitions(
        root,
        task=task,
        repo_id=cfg.dataset.repo_id,
        trim_at_success=trim_at_success,
        max_transitions=cfg.dataset.max_transitions,
        fraction=cfg.dataset.fraction,
        fraction_seed=cfg.seed,
    )
    env = task.build_env(cfg.env_options)
    try:
        outside = actions_outside_bounds(expert.actions.numpy(), env.action_space.low, env.action_space.high)
    finally:
        env.close()
    if outside:
        logger.warning("dataset %s: %s", root, outside)
    return expert


def run_evaluation(
    policy: PreTrainedPolicy,
    task: TaskSpec,
    cfg: TrainConfig,
    preprocessor: Any = None,
    postprocessor: Any = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate with the run's `eval` settings (evaluate_policy seeds its own RNG scope, so
    evaluating does not perturb training)."""
    return evaluate_policy(
        policy,
        task,
        n_episodes=cfg.eval.n_episodes,
        seed=cfg.eval.seed,
        n_envs=cfg.eval.n_envs,
        options=cfg.env_options,
        preprocessor=preprocessor,
        postprocessor=postprocessor,
        progress=progress,
    )


def resolve_device(cfg: TrainConfig) -> torch.device:
    """The run's torch device, `policy.device` ("cpu" by default, "cuda" or "cuda:<i>" for a
    GPU), also written into `reward_model.device` where that is unset. The environments always
    run on the CPU. Raises ValueError, naming the setting, for a device this machine lacks, for
    other device types (the running normaliser keeps float64 statistics, which mps lacks), and
    for a reward model placed elsewhere than the policy (they share the normaliser and the
    rollout)."""
    requested = getattr(cfg.policy, "requested_device", cfg.policy.device)
    if requested is None:  # null: LeRobot's automatic choice, made when the config was built
        requested = cfg.policy.device
    device = available_device("policy.device", requested)
    cfg.policy.device = requested
    reward = cfg.reward_model
    if reward is not None:
        asked = getattr(reward, "requested_device", reward.device)
        if asked is not None and available_device("reward_model.device", asked) != device:
            raise ValueError(
                f"reward_model.device={asked} but policy.device={requested}: the reward model shares the "
                "policy's observation normaliser and rollout, so it runs on the policy's device; leave "
                "reward_model.device unset to follow policy.device"
            )
        reward.device = requested
    return device


def available_device(setting: str, name: str) -> torch.device:
    """`name` as a torch device with its index (cuda:0 for cuda); ValueError where unavailable."""
    try:
        device = torch.device(name)
    except RuntimeError:
        device = None
    if device is None or device.type not in ("cpu", "cuda"):
        raise ValueError(
            f"{setting}={name}: the trainer runs on 'cpu' (the default) or 'cuda' ('cuda:<index>')"
        )
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"{setting}={name} but CUDA is not available on this machine (torch {torch.__version__}, "
                f"CUDA build {torch.version.cuda or 'none'}); the default, cpu, trains on the CPU"
            )
        index = 0 if device.index is None else device.index
        if index >= torch.cuda.device_count():
            raise ValueError(
                f"{setting}={name} but this machine has {torch.cuda.device_count()} CUDA device(s)"
            )
        device = torch.device("cuda", index)
    return device


def run_training(cfg: TrainConfig, make_loop: Callable[[TrainConfig, TaskSpec], TrainingLoop]) -> TrainResult:
    """Train the loop that `make_loop(cfg, task)` builds; returns the final checkpoint. The run
    folder is locked for the whole run (see `checkpoint.run_locked`); the device is checked
    before anything is written (`resolve_device`)."""
    resolve_device(cfg)
    cfg.resolve_paths()
    return ckpt.run_locked(Path(cfg.output_dir), lambda: _run(cfg, make_loop))


def _run(cfg: TrainConfig, make_loop: Callable[[TrainConfig, TaskSpec], TrainingLoop]) -> TrainResult:
    task = get_task(cfg.task, cfg.env_options)
    task.check_options(cfg.env_options)
    run_dir = Path(cfg.output_dir)
    resume_from = ckpt.run_to_resume(run_dir, cfg.resume)
    if resume_from is not None:
        with_reward_model = cfg.reward_model is not None
        ckpt.check_resume_checkpoint(
            resume_from,
            ["policy", "reward_model"] if with_reward_model else ["policy"],
            reward_model=with_reward_model,
        )
    torch.set_num_threads(cfg.torch_threads)
    set_seed(cfg.seed)  # torch, numpy and random: the saved RNG state is the same in identical runs
    loop = make_loop(cfg, task)
    try:
        return _train_loop(cfg, task, loop, run_dir, resume_from)
    finally:
        loop.close()


def _resume(
    loop: TrainingLoop, cfg: TrainConfig, run_dir: Path, checkpoint: Path
) -> tuple[float, Any, list[str]]:
    """Restore `loop` from `checkpoint`; returns the run's wall time so far, its last eval and
    the optimizers that start fresh (their state was not carried with the checkpoint)."""
    ckpt.check_same_config(checkpoint, cfg)
    ckpt.load_weights_into(loop.policy, checkpoint / ckpt.PRETRAINED_MODEL_DIR)
    if loop.reward_model is not None:
        ckpt.load_weights_into(loop.reward_model, checkpoint / ckpt.REWARD_MODEL_DIR)
    fresh = ckpt.missing_optimizer_states(checkpoint, loop.optimizers)
    if fresh:
        logger.warning(
            "%s holds no state for the %s optimizer: it starts fresh (recorded in provenance.json)",
            checkpoint,
            " and ".join(fresh),
        )
    tensors, state = ckpt.load_training_state(
        checkpoint, loop.optimizers, keys=(loop.unit, "wall_time_s", *loop.state_keys)
    )
    loop.load_state_dict(tensors, state)
    loop.done = state[loop.unit]
    logger.info("resuming %s from %s (%s %d)", run_dir, checkpoint.name, loop.unit, loop.done)
    return state["wall_time_s"], state.get("last_eval"), fresh


def run_provenance(
    cfg: TrainConfig, loop: TrainingLoop, resume_from: Path | None, fresh_optimizers: list[str] = ()
) -> dict[str, Any]:
    """The provenance saved with the run's checkpoints (`lerobot_drail.runs.provenance`): the segments
    of the checkpoint it resumes, then the one starting now (with `fresh_optimizers`, those
    whose state the resumed checkpoint did not hold)."""
    earlier = None if resume_from is None else ckpt.read_provenance(resume_from / ckpt.PRETRAINED_MODEL_DIR)
    expert = loop.expert
    now = provenance.segment(
        loop.counters(loop.done),
        str(cfg.policy.device),
        None if expert is None else Path(expert.root or cfg.dataset.root),
        None if expert is None else expert.repo_id,
    )
    if fresh_optimizers:
        now["fresh_optimizers"] = list(fresh_optimizers)
    return provenance.with_segment(earlier, now)


class _RunOutputs:
    """What a run writes: `metrics.jsonl`, TensorBoard, evaluations, checkpoints and their
    provenance."""

    def __init__(
        self,
        cfg: TrainConfig,
        task: TaskSpec,
        loop: TrainingLoop,
        run_dir: Path,
        wall_offset: float,
        run_provenance: dict[str, Any],
    ):
        self.cfg, self.task, self.loop, self.run_dir = cfg, task, loop, run_dir
        self.provenance = run_provenance
        self.metrics = ckpt.MetricsLog(
            run_dir / "metrics.jsonl", loop.steps(loop.done) if cfg.resume else None, key=loop.step_key
        )
        self.writer = _tensorboard_writer(run_dir) if cfg.tensorboard else None
        expert = loop.expert
        self.summary_base = ckpt.summary_base(
            cfg, task.name, expert.n_episodes if expert else None, len(expert) if expert else None
        )
        self.start = time.perf_counter() - wall_offset
        self.last_eval: dict[str, Any] | None = None

    def wall_time(self) -> float:
        """Seconds of training so far, across resumptions."""
        return time.perf_counter() - self.start

    def evaluate(self, progress: bool = False) -> dict[str, Any]:
        """Evaluate the policy now; `last_eval` keeps its summary."""
        loop = self.loop
        eval_info = run_evaluation(
            loop.policy, self.task, self.cfg, loop.preprocessor, loop.postprocessor, progress=progress
        )
        self.last_eval = {loop.step_key: loop.steps(loop.done), **headline_numbers(eval_info)}
        return eval_info

    def eval_fields(self) -> dict[str, Any]:
        """The last evaluation as `eval_*` fields of a metrics record."""
        return {f"eval_{k}": v for k, v in (self.last_eval or {}).items() if k != self.loop.step_key}

    def log(self, record: dict[str, Any]) -> None:
        self.metrics.write(record)
        if self.writer is not None:
            for key, value in record.items():
                if isinstance(value, int | float):
                    self.writer.add_scalar(key, value, record[self.loop.step_key])

    def save(self, eval_info: dict[str, Any] | None = None) -> Path:
        """Checkpoint the loop as it is now (with the final `eval_info.json`, when given)."""
        loop, wall = self.loop, self.wall_time()
        summary = {
            **self.summary_base,
            **loop.summary_counters(loop.done),
            "wall_time_s": round(wall, 1),
            "last_eval": self.last_eval,
        }
        state = {loop.unit: loop.done, "wall_time_s": wall, "last_eval": self.last_eval, **loop.state_dict()}
        return ckpt.save_checkpoint(
            self.run_dir,
            loop.steps(loop.done),
            loop.policy,
            loop.reward_model,
            self.cfg,
            summary,
            loop.optimizers,
            loop.tensors(),
            state,
            dataset_stats=loop.dataset_stats,
            extra_json={
                f"{ckpt.PRETRAINED_MODEL_DIR}/{ckpt.PROVENANCE}": self.provenance,
                **({} if eval_info is None else {ckpt.EVAL_INFO: eval_info}),
            },
        )

    def close(self) -> None:
        self.metrics.close()
        if self.writer is not None:
            self.writer.close()


def _train_loop(
    cfg: TrainConfig, task: TaskSpec, loop: TrainingLoop, run_dir: Path, resume_from: Path | None
) -> TrainResult:
    wall_offset, last_eval, fresh = 0.0, None, []
    if resume_from is not None:
        wall_offset, last_eval, fresh = _resume(loop, cfg, run_dir, resume_from)
    elif cfg.init_from is not None:
        loop.init_from(Path(cfg.init_from))
    run_dir.mkdir(parents=True, exist_ok=True)
    out = _RunOutputs(cfg, task, loop, run_dir, wall_offset, run_provenance(cfg, loop, resume_from, fresh))
    out.last_eval = last_eval
    bar = tqdm(
        total=loop.steps(loop.n_units),
        initial=loop.steps(loop.done),
        unit="step",
        unit_scale=True,
        disable=not cfg.progress,
        dynamic_ncols=True,
        desc=f"{task.name}/{cfg.method}",
    )
    checkpoint_path = resume_from
    try:
        while loop.done < loop.n_units:
            try:
                record = loop.run_unit()
            except DivergenceError as e:
                kept = (
                    f"keeps its checkpoint {checkpoint_path.name}" if checkpoint_path else "has no checkpoint"
                )
                raise DivergenceError(
                    f"training diverged in {loop.unit} {loop.done + 1} ({loop.step_key} "
                    f"{loop.steps(loop.done + 1)}): {e}; nothing of it was saved, {run_dir} {kept}"
                ) from None
            record = {**loop.counters(loop.done), "wall_time_s": round(out.wall_time(), 2), **record}
            before_end = loop.done < loop.n_units
            if loop.eval_every and loop.done % loop.eval_every == 0 and before_end:
                out.evaluate()
                record.update(out.eval_fields())
            out.log(record)
            bar.set_postfix(
                **loop.postfix(record), eval=headline(out.last_eval, task.success_metric), refresh=False
            )
            bar.update(loop.steps(1))
            if loop.save_every and loop.done % loop.save_every == 0 and before_end:
                checkpoint_path = out.save()
        bar.close()
        final_eval = out.evaluate(progress=cfg.progress)
        out.metrics.write({**loop.counters(loop.done), "final": True, **out.eval_fields()})
        checkpoint_path = out.save(final_eval)
    finally:
        bar.close()
        out.close()
    return TrainResult(run_dir, checkpoint_path, loop.env_steps(loop.done), final_eval)


def _tensorboard_writer(run_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as e:  # tensorboard is optional
        raise ImportError("--tensorboard=true needs the tensorboard package (pip install tensorboard)") from e
    return SummaryWriter(str(run_dir / "tensorboard"))
