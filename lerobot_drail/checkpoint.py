"""Run folders in LeRobot's layout, written atomically.

```
<run>/checkpoints/<env_steps:09d>/pretrained_model/   policy (config.json, model.safetensors, processors,
                                                     train_config.json, training_summary.json)
<run>/checkpoints/<env_steps:09d>/reward_model/       reward model (config.json, model.safetensors)
<run>/checkpoints/<env_steps:09d>/training_state/     optimizers, RNG, env and loop state
<run>/checkpoints/last -> <env_steps:09d>
```
A checkpoint is assembled in a hidden temporary folder and renamed into place, and `last` is
swapped with an atomic rename, so an interrupted write never leaves a corrupt `last`.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
from pathlib import Path
from typing import Any

import draccus
import torch
from lerobot.optim.optimizers import load_optimizer_state, save_optimizer_state
from lerobot.policies.factory import make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.random_utils import load_rng_state, save_rng_state
from safetensors.torch import load_file, save_file

PRETRAINED_MODEL = "pretrained_model"
REWARD_MODEL = "reward_model"
TRAINING_STATE = "training_state"
TRAIN_CONFIG = "train_config.json"
TRAINING_SUMMARY = "training_summary.json"


def checkpoint_name(env_steps: int) -> str:
    return f"{env_steps:09d}"


def write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def save_policy(
    policy: PreTrainedPolicy, directory: Path, dataset_stats: dict[str, Any] | None = None
) -> None:
    """Policy weights + config + LeRobot processors (so lerobot-eval can load it as is).

    `dataset_stats` are written into the processors' normalisers (policies that normalise
    with dataset statistics, e.g. bc); without them the normalisers are identity steps."""
    policy.save_pretrained(directory)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, dataset_stats=dataset_stats)
    preprocessor.save_pretrained(directory)
    postprocessor.save_pretrained(directory)


def save_checkpoint(
    run_dir: Path,
    env_steps: int,
    policy: PreTrainedPolicy,
    reward_model: torch.nn.Module | None,
    train_config: Any,
    summary: dict[str, Any],
    optimizers: dict[str, torch.optim.Optimizer],
    tensors: dict[str, torch.Tensor],
    state: dict[str, Any],
    dataset_stats: dict[str, Any] | None = None,
) -> Path:
    """Write one checkpoint and point `last` at it; returns the checkpoint folder.

    `dataset_stats` go to the policy's saved processors (see `save_policy`)."""
    root = run_dir / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = checkpoint_name(env_steps)
    tmp = root / f".tmp-{name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        _write_checkpoint(
            tmp, policy, reward_model, train_config, summary, optimizers, tensors, state, dataset_stats
        )
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    final = root / name
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    link_tmp = root / f".last-{os.getpid()}"
    if link_tmp.is_symlink() or link_tmp.exists():
        link_tmp.unlink()
    link_tmp.symlink_to(name)
    os.replace(link_tmp, root / "last")
    return final


def _write_checkpoint(
    tmp: Path,
    policy: PreTrainedPolicy,
    reward_model: torch.nn.Module | None,
    train_config: Any,
    summary: dict[str, Any],
    optimizers: dict[str, torch.optim.Optimizer],
    tensors: dict[str, torch.Tensor],
    state: dict[str, Any],
    dataset_stats: dict[str, Any] | None = None,
) -> None:
    pretrained = tmp / PRETRAINED_MODEL
    save_policy(policy, pretrained, dataset_stats)
    with open(pretrained / TRAIN_CONFIG, "w") as f, draccus.config_type("json"):
        draccus.dump(train_config, f, indent=2)
    (pretrained / TRAINING_SUMMARY).write_text(json.dumps(summary, indent=2))
    if reward_model is not None:
        reward_model.save_pretrained(tmp / REWARD_MODEL)
    training_state = tmp / TRAINING_STATE
    training_state.mkdir()
    save_optimizer_state(optimizers, training_state)
    save_rng_state(training_state)
    save_file(
        {k: v.contiguous() for k, v in tensors.items()}, str(training_state / "loop_tensors.safetensors")
    )
    (training_state / "loop_state.json").write_text(json.dumps(state))


def last_checkpoint(run_dir: Path) -> Path | None:
    last = run_dir / "checkpoints" / "last"
    return last.resolve() if last.exists() else None


def run_to_resume(run_dir: Path, resume: bool) -> Path | None:
    """The checkpoint a run continues from (None for a new run); refuses to overwrite a run
    folder unless resuming, and to resume a run that has no checkpoint."""
    if not resume:
        if run_dir.exists():
            raise FileExistsError(
                f"{run_dir} already exists; continue it with --resume=true or choose another --output_dir"
            )
        return None
    checkpoint = last_checkpoint(run_dir)
    if checkpoint is None:
        raise FileNotFoundError(f"--resume=true but {run_dir} has no checkpoint to resume from")
    return checkpoint


def resolve_init_checkpoint(path: Path) -> tuple[Path, Path | None]:
    """The pretrained_model folder and, where present, the training_state folder of `path`,
    a checkpoint folder or a pretrained_model folder (see `TrainConfig.init_from`)."""
    path = path.resolve()
    if (path / PRETRAINED_MODEL).is_dir():
        path = path / PRETRAINED_MODEL
    if not (path / "model.safetensors").is_file():
        raise FileNotFoundError(f"init_from={path} is neither a checkpoint nor a pretrained_model folder")
    training_state = path.parent / TRAINING_STATE if path.name == PRETRAINED_MODEL else None
    return path, training_state if training_state is not None and training_state.is_dir() else None


def load_loop_tensors(training_state: Path) -> dict[str, torch.Tensor]:
    """The training loop's tensors saved in a `training_state` folder."""
    return load_file(str(training_state / "loop_tensors.safetensors"))


def load_training_state(
    checkpoint: Path, optimizers: dict[str, torch.optim.Optimizer]
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Restore optimizers and RNG in place; return the loop's tensors and JSON state."""
    training_state = checkpoint / TRAINING_STATE
    load_optimizer_state(optimizers, training_state)
    load_rng_state(training_state)
    tensors = load_loop_tensors(training_state)
    state = json.loads((training_state / "loop_state.json").read_text())
    return tensors, state


class MetricsLog:
    """A run's append-only `metrics.jsonl`. When a run resumes at `resume_at` (a value of the
    record field `key`), lines written after that checkpoint and the final evaluation (which
    the resumed run repeats) are dropped first."""

    def __init__(self, path: Path, resume_at: int | None = None, key: str = "env_steps"):
        self.path = path
        if resume_at is not None and path.exists():
            records = [(line, json.loads(line)) for line in path.read_text().splitlines()]
            kept = [line for line, r in records if r[key] <= resume_at and not r.get("final")]
            path.write_text("".join(line + "\n" for line in kept))
        self.file = open(path, "a")  # noqa: SIM115

    def write(self, record: dict[str, Any]) -> None:
        self.file.write(json.dumps(record) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def summary_base(
    cfg: Any, task_name: str, n_episodes: int | None, n_transitions: int | None
) -> dict[str, Any]:
    """The fields of `training_summary.json` that do not change during a run (`dataset` is
    None for RL on the env reward, which uses no demonstrations)."""
    import lerobot_drail

    return {
        "task": task_name,
        "method": cfg.method,
        "policy_type": cfg.policy.type,
        "seed": cfg.seed,
        "env_options": dict(cfg.env_options),
        "dataset": None
        if n_episodes is None
        else {
            "repo_id": cfg.dataset.repo_id,
            "root": str(cfg.dataset.root),
            "n_episodes": n_episodes,
            "n_transitions": n_transitions,
        },
        "command": "lerobot-drail-train " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "lerobot_drail_version": lerobot_drail.__version__,
    }
