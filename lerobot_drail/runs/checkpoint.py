"""Run folders in LeRobot's layout: the one module that writes and reads them.

```
<run>/metrics.jsonl                                   one JSON record per logged iteration / epoch
<run>/checkpoints/<env_steps:09d>/pretrained_model/   policy (config.json, model.safetensors, processors,
                                                     train_config.json, training_summary.json,
                                                     provenance.json: lerobot_drail.runs.provenance)
<run>/checkpoints/<env_steps:09d>/reward_model/       reward model (config.json, model.safetensors)
<run>/checkpoints/<env_steps:09d>/training_state/     optimizers, RNG, env and loop state
<run>/checkpoints/<env_steps:09d>/eval_info.json      the final evaluation (lerobot_drail.runs.eval_schema)
<run>/checkpoints/last -> <env_steps:09d>
```
The folder names are LeRobot's (`lerobot.utils.constants`). A checkpoint is assembled in a
hidden temporary folder and renamed into place, and `last` is swapped with an atomic rename, so
an interrupted write never leaves a corrupt `last`.

Reading: `resolve_checkpoint` turns any form of a checkpoint folder (a run, `last`, a step, a
`pretrained_model` folder, a published repo) into a `Checkpoint`; `find_checkpoint` also accepts
hub repo ids; `load_policy` loads the policy and its processors from it, and `check_policy_task`
checks that it fits a task.
"""

from __future__ import annotations

import json
import logging
import os
import shlex
import shutil
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import draccus
import torch
from huggingface_hub.constants import CONFIG_NAME, SAFETENSORS_SINGLE_FILE
from lerobot.optim.optimizers import load_optimizer_state, save_optimizer_state
from lerobot.policies.factory import make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import (
    ACTION,
    CHECKPOINTS_DIR,
    LAST_CHECKPOINT_LINK,
    OBS_IMAGE,
    OBS_STATE,
    OPTIMIZER_STATE,
    POLICY_POSTPROCESSOR_DEFAULT_NAME,
    POLICY_PREPROCESSOR_DEFAULT_NAME,
    PRETRAINED_MODEL_DIR,
    RNG_STATE,
    TRAIN_CONFIG_NAME,
    TRAINING_STATE_DIR,
)
from lerobot.utils.random_utils import load_rng_state, save_rng_state
from safetensors.torch import load_file, save_file

from lerobot_drail.io import locks
from lerobot_drail.io.files import (
    CorruptFileError,
    check_folder,
    check_safetensors,
    dangling_link_error,
    one_line,
    read_json,
    reporting_full_disk,
    write_json_atomic,
    write_text_atomic,
)
from lerobot_drail.io.repos import resolve_pretrained
from lerobot_drail.runs.divergence import DivergenceError, nonfinite_tensors

if TYPE_CHECKING:
    from lerobot_drail.tasks.registry import TaskSpec

logger = logging.getLogger(__name__)

REWARD_MODEL_DIR = "reward_model"
# Optimizers whose state a checkpoint carried to another machine may lack (the reward model's
# Adam moments, the bulk of a large checkpoint): such a resume starts them fresh.
CARRIED_WITHOUT = ("reward_model",)
TRAINING_SUMMARY = "training_summary.json"
PROVENANCE = "provenance.json"
EVAL_INFO = "eval_info.json"
LOOP_TENSORS = "loop_tensors.safetensors"
LOOP_STATE = "loop_state.json"


# --- writing ----------------------------------------------------------------------------------


def checkpoint_name(env_steps: int) -> str:
    """The folder name of the checkpoint at `env_steps` (zero-padded, so names sort by step)."""
    return f"{env_steps:09d}"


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
    extra_json: dict[str, Any] | None = None,
) -> Path:
    """Write one checkpoint and point `last` at it; returns the checkpoint folder.

    `dataset_stats` go to the policy's saved processors (see `save_policy`); `extra_json`
    maps paths relative to the checkpoint folder to data written there as JSON (the final
    checkpoint's `eval_info.json`, `pretrained_model/provenance.json`), so they appear with
    it, never after it. A non-finite tensor is a `DivergenceError`, raised before anything is
    written."""
    name = checkpoint_name(env_steps)
    refuse_nonfinite(name, policy, reward_model, optimizers, tensors)
    root = run_dir / CHECKPOINTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".tmp-{name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    final = root / name
    with reporting_full_disk(f"checkpoint {final}", resume_hint(run_dir)):
        try:
            _write_checkpoint(
                tmp, policy, reward_model, train_config, summary, optimizers, tensors, state, dataset_stats
            )
            for file_name, data in (extra_json or {}).items():
                write_json_atomic(tmp / file_name, data)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    old = root / f".old-{name}-{os.getpid()}"
    if final.exists():  # set aside, not deleted, until the new one is in place
        os.rename(final, old)
    os.replace(tmp, final)
    if old.exists():
        shutil.rmtree(old)
    link_tmp = root / f".last-{os.getpid()}"
    if link_tmp.is_symlink() or link_tmp.exists():
        link_tmp.unlink()
    link_tmp.symlink_to(name)
    os.replace(link_tmp, root / LAST_CHECKPOINT_LINK)
    return final


def refuse_nonfinite(
    name: str,
    policy: torch.nn.Module,
    reward_model: torch.nn.Module | None,
    optimizers: dict[str, torch.optim.Optimizer],
    tensors: dict[str, torch.Tensor],
) -> None:
    """Raise `DivergenceError` if checkpoint `name` would hold a NaN or an infinity: in the
    weights, an optimizer's state or the loop's tensors."""
    parts = {"policy": policy.state_dict(), "loop": tensors}
    if reward_model is not None:
        parts["reward_model"] = reward_model.state_dict()
    for key, optimizer in optimizers.items():
        parts[f"{key} optimizer"] = {
            f"{i}.{k}": v
            for i, state in optimizer.state.items()
            for k, v in state.items()
            if torch.is_tensor(v)
        }
    bad = [f"{part} {k}" for part, named in parts.items() for k in nonfinite_tensors(named)]
    if bad:
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise DivergenceError(
            f"refusing to save checkpoint {name}: non-finite values in {', '.join(bad[:3])}{more}"
        )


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
    pretrained = tmp / PRETRAINED_MODEL_DIR
    save_policy(policy, pretrained, dataset_stats)
    with open(pretrained / TRAIN_CONFIG_NAME, "w") as f, draccus.config_type("json"):
        draccus.dump(train_config, f, indent=2)
    (pretrained / TRAINING_SUMMARY).write_text(json.dumps(summary, indent=2))
    if reward_model is not None:
        reward_model.save_pretrained(tmp / REWARD_MODEL_DIR)
    training_state = tmp / TRAINING_STATE_DIR
    training_state.mkdir()
    save_optimizer_state(optimizers, training_state)
    save_rng_state(training_state)
    save_file({k: v.contiguous() for k, v in tensors.items()}, str(training_state / LOOP_TENSORS))
    (training_state / LOOP_STATE).write_text(json.dumps(state))


# --- a run's checkpoints, resuming ------------------------------------------------------------


def checkpoints_in(run_dir: Path) -> list[Path]:
    """The run's complete checkpoints (`checkpoints/<env_steps:09d>`), oldest first."""
    root = run_dir / CHECKPOINTS_DIR
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.name.isdigit() and p.is_dir() and not p.is_symlink())


def last_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint `checkpoints/last` points to; without a `last` link (a run killed
    between renaming its first checkpoint into place and linking it) the newest complete one.
    A `last` that points to a missing folder is a `CorruptFileError` that lists the others."""
    last = run_dir / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    if last.is_symlink() and not last.exists():
        raise dangling_link_error(last)
    if last.exists():
        return last.resolve()
    existing = checkpoints_in(run_dir)
    return existing[-1] if existing else None


def run_to_resume(run_dir: Path, resume: bool) -> Path | None:
    """The checkpoint a run continues from (None for a new run). Refuses to overwrite a run
    folder unless resuming, and to resume a folder that does not exist; a folder without a
    checkpoint yet (interrupted before its first one) starts afresh on `--resume=true`. Call
    it under the run folder's lock (`lerobot_drail.io.locks.exclusive`)."""
    if not resume:
        if run_dir.exists():
            raise FileExistsError(
                f"{run_dir} already exists; continue it with --resume=true or choose another --output_dir"
            )
        return None
    if not run_dir.is_dir():
        raise FileNotFoundError(f"--resume=true but {run_dir} has no checkpoint to resume from")
    clean_checkpoint_leftovers(run_dir)
    checkpoint = last_checkpoint(run_dir)
    if checkpoint is None:
        logger.warning(
            "%s has no checkpoint yet (interrupted before the first one): starting it afresh", run_dir
        )
    return checkpoint


def clean_checkpoint_leftovers(run_dir: Path) -> None:
    """Remove the half-written checkpoints (`.tmp-*`) and `last` links (`.last-*`) that a
    killed run left behind, and put back a checkpoint set aside for its replacement
    (`.old-<name>-*`) where the replacement never arrived; call under the run folder's lock."""
    root = run_dir / CHECKPOINTS_DIR
    for old in root.glob(".old-*"):
        original = root / old.name.removeprefix(".old-").split("-")[0]
        if not original.exists():
            os.rename(old, original)
            logger.warning("restored checkpoint %s, set aside by an interrupted save", original)
    for leftover in [*root.glob(".tmp-*"), *root.glob(".last-*"), *root.glob(".old-*")]:
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover)
        else:
            leftover.unlink()
        logger.info("removed %s, left by an interrupted checkpoint write", leftover)


def run_locked[T](run_dir: Path, body: Callable[[], T]) -> T:
    """Run a trainer's `body` holding the lock of `run_dir` (one writer per run folder, see
    `lerobot_drail.io.locks`); an interrupt (Ctrl-C, or SIGTERM in a command) is re-raised, as
    the same exception type, with a one-line message that says how to continue (`resume_hint`)."""
    with locks.exclusive(run_dir, "run folder"):
        try:
            return body()
        except KeyboardInterrupt as e:
            raise type(e)(resume_hint(run_dir)) from None


def resume_hint(run_dir: Path) -> str:
    """What a user does after interrupting a training run: one line."""
    if not run_dir.exists():
        return f"nothing was written to {run_dir}; run the same command again"
    try:
        checkpoint = last_checkpoint(run_dir)
    except CorruptFileError:
        checkpoint = None
    if checkpoint is None:
        return f"{run_dir} has no checkpoint yet; run the same command with --resume=true to start it again"
    return (
        f"{run_dir} keeps its checkpoint {checkpoint.name}; run the same command with --resume=true "
        "to continue from there"
    )


def check_resume_checkpoint(checkpoint: Path, optimizers: list[str], reward_model: bool) -> None:
    """Every file a resume reads is present and readable (`CorruptFileError` otherwise),
    checked before anything is loaded. The reward model's optimizer state may be absent as a
    whole (a checkpoint carried without it, see `missing_optimizer_states`); present, it is
    checked like the rest."""
    required = [
        f"{PRETRAINED_MODEL_DIR}/{CONFIG_NAME}",
        f"{PRETRAINED_MODEL_DIR}/{SAFETENSORS_SINGLE_FILE}",
        f"{PRETRAINED_MODEL_DIR}/{TRAIN_CONFIG_NAME}",
        f"{TRAINING_STATE_DIR}/{RNG_STATE}",
        f"{TRAINING_STATE_DIR}/{LOOP_TENSORS}",
        f"{TRAINING_STATE_DIR}/{LOOP_STATE}",
    ]
    for name in optimizers:
        if name not in missing_optimizer_states(checkpoint, [name]):
            required.append(f"{TRAINING_STATE_DIR}/{name}/{OPTIMIZER_STATE}")
        elif name not in CARRIED_WITHOUT:
            required.append(f"{TRAINING_STATE_DIR}/{name}")
    if reward_model:
        required += [f"{REWARD_MODEL_DIR}/{CONFIG_NAME}", f"{REWARD_MODEL_DIR}/{SAFETENSORS_SINGLE_FILE}"]
    check_folder(checkpoint, tuple(required))


# Fields a resumed run may change: where and how it runs, how long, how often it saves and evaluates.
RESUMABLE_CHANGES = (
    "resume",
    "output_dir",
    "job_name",
    "total_env_steps",
    "epochs",
    "save_every_env_steps",
    "save_every_epochs",
    "eval",
    "eval_every_epochs",
    "progress",
    "compile",
    "discriminator_step",
    "tensorboard",
    "torch_threads",
    "env_threads",
    "ppo.fused_update",
    "dataset.root",
    "policy.device",
    "reward_model.device",
)


def check_same_config(checkpoint: Path, train_config: Any) -> None:
    """Refuse to resume `checkpoint` with a config that differs from the one it was trained with
    (another task, method, architecture or hyperparameter), except for `RESUMABLE_CHANGES`.
    A field that one side lacks altogether (a checkpoint older than the field) is not compared.
    Call it once the trainer has filled the config's derived fields (feature shapes)."""
    path = checkpoint / PRETRAINED_MODEL_DIR / TRAIN_CONFIG_NAME
    saved = _flatten(read_json(path))
    ours = _flatten(json.loads(json.dumps(draccus.encode(train_config))))
    unset = "<unset>"

    def compared(key: str) -> bool:
        if any(key == f or key.startswith(f + ".") for f in RESUMABLE_CHANGES):
            return False
        if key in saved and key in ours:
            return True
        # Only on one side: a difference where the other side has a value above it (e.g. a
        # reward model config against `reward_model: null`), not where it predates the field.
        other = ours if key in saved else saved
        parts = key.split(".")
        return any(".".join(parts[:i]) in other for i in range(1, len(parts)))

    differ = [
        k
        for k in sorted(saved.keys() | ours.keys())
        if compared(k) and saved.get(k, unset) != ours.get(k, unset)
    ]
    if differ:
        shown = "; ".join(f"{k}: {saved.get(k, unset)} there, {ours.get(k, unset)} here" for k in differ[:4])
        more = f" (and {len(differ) - 4} more)" if len(differ) > 4 else ""
        raise ValueError(
            f"checkpoint {checkpoint} was trained with another config ({path}): {shown}{more}; "
            "resume it with the config it was trained with, or start a new run in another --output_dir"
        )


def _flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        out.update(_flatten(value, name) if isinstance(value, dict) and value else {name: value})
    return out


def resolve_init_checkpoint(path: Path) -> tuple[Path, Path | None]:
    """The pretrained_model folder and, where present, the training_state folder of `path`,
    a checkpoint folder or a pretrained_model folder (see `TrainConfig.init_from`)."""
    path = path.resolve()
    if (path / PRETRAINED_MODEL_DIR).is_dir():
        path = path / PRETRAINED_MODEL_DIR
    if not (path / SAFETENSORS_SINGLE_FILE).is_file():
        raise FileNotFoundError(f"init_from={path} is neither a checkpoint nor a pretrained_model folder")
    training_state = path.parent / TRAINING_STATE_DIR if path.name == PRETRAINED_MODEL_DIR else None
    return path, training_state if training_state is not None and training_state.is_dir() else None


def load_weights_into(model: torch.nn.Module, folder: Path) -> None:
    """Load the weights saved in `folder` (`save_pretrained`) into this run's `model`; weights
    that fit neither the folder's config.json nor this run's model, or that are not finite, are a
    `CorruptFileError`."""
    try:
        state = type(model).from_pretrained(folder).state_dict()
        if bad := nonfinite_tensors(state):
            raise CorruptFileError(f"the weights in {folder} are not finite ({', '.join(bad[:3])})")
        model.load_state_dict(state)
    except RuntimeError as e:
        raise CorruptFileError(
            f"the weights in {folder} do not fit its config.json or this run's model: {one_line(e)[:300]}"
        ) from None


def load_loop_tensors(training_state: Path) -> dict[str, torch.Tensor]:
    """The training loop's tensors saved in a `training_state` folder."""
    path = training_state / LOOP_TENSORS
    check_safetensors(path)
    return load_file(str(path))


def missing_optimizer_states(checkpoint: Path, names: Iterable[str]) -> list[str]:
    """The optimizers among `names` that `checkpoint` holds no state folder for: one carried to
    another machine without them (`scripts/sweep_state.py --max_checkpoint_mb`). They resume
    fresh."""
    training_state = checkpoint / TRAINING_STATE_DIR
    return [name for name in names if not (training_state / name).is_dir()]


def load_training_state(
    checkpoint: Path, optimizers: dict[str, torch.optim.Optimizer], keys: tuple[str, ...] = ()
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Restore optimizers and RNG in place; return the loop's tensors and JSON state (which
    must hold `keys`). An optimizer whose state is missing (`missing_optimizer_states`) is left
    as it is."""
    training_state = checkpoint / TRAINING_STATE_DIR
    missing = set(missing_optimizer_states(checkpoint, optimizers))
    optimizers = {name: opt for name, opt in optimizers.items() if name not in missing}
    state_path = training_state / LOOP_STATE
    state = read_json(state_path)
    missing = [k for k in keys if not isinstance(state, dict) or k not in state]
    if missing:
        raise CorruptFileError(
            f"{state_path} is not this trainer's loop state: it lacks {', '.join(missing)}"
        )
    try:
        load_optimizer_state(optimizers, training_state)
    except (ValueError, KeyError, RuntimeError) as e:
        raise CorruptFileError(
            f"the optimizer state in {training_state} does not fit this run's model: {one_line(e)}"
        ) from None
    load_rng_state(training_state)
    return load_loop_tensors(training_state), state


# --- metrics log ------------------------------------------------------------------------------


class MetricsLog:
    """A run's append-only `metrics.jsonl`. When a run resumes at `resume_at` (a value of the
    record field `key`; 0 for a run restarted before its first checkpoint), lines written
    after that checkpoint and the final evaluation (which the resumed run repeats) are dropped
    first, in an atomic rewrite. An unterminated last line (an append cut short) is dropped
    with a warning: it was written after the checkpoint. Any other line that is not a JSON
    record is a `CorruptFileError`, raised before the file changes."""

    def __init__(self, path: Path, resume_at: int | None = None, key: str = "env_steps"):
        self.path = path
        if resume_at is not None and path.exists():
            kept = [line for line, r in self.read(path, key) if r[key] <= resume_at and not r.get("final")]
            with reporting_full_disk(str(path), lambda: resume_hint(path.parent)):
                write_text_atomic(path, "".join(line + "\n" for line in kept))
        self.file = open(path, "a")  # noqa: SIM115

    @staticmethod
    def read(path: Path, key: str = "env_steps") -> list[tuple[str, dict[str, Any]]]:
        """The file's (line, record) pairs; see the class docstring for torn lines."""
        text = path.read_text()
        lines = text.split("\n")
        records = []
        for number, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as e:
                if number == len(lines):  # no newline after it: an interrupted append
                    logger.warning("%s: dropping its unterminated last line (an interrupted write)", path)
                    continue
                raise CorruptFileError(f"{path}: line {number} is not valid JSON ({e})") from None
            if not isinstance(record, dict) or not isinstance(record.get(key), int):
                raise CorruptFileError(f"{path}: line {number} is not a metrics record (no integer {key!r})")
            records.append((line, record))
        return records

    def write(self, record: dict[str, Any]) -> None:
        with reporting_full_disk(str(self.path), lambda: resume_hint(self.path.parent)):
            self.file.write(json.dumps(record) + "\n")
            self.file.flush()

    def close(self) -> None:
        self.file.close()


# metrics.jsonl fields that measure the machine, not the run (they differ between identical runs).
WALL_CLOCK_FIELDS = ("wall_time_s", "env_steps_per_s", "steps_per_s")


def reproducible_metrics(path: Path, key: str = "env_steps") -> list[dict[str, Any]]:
    """The records of a `metrics.jsonl` without their wall-clock fields (`WALL_CLOCK_FIELDS`
    and the `time_*` phase timings): what an identical or exactly resumed run reproduces."""
    return [
        {k: v for k, v in record.items() if k not in WALL_CLOCK_FIELDS and not k.startswith("time_")}
        for _, record in MetricsLog.read(path, key)
    ]


# --- training summary -------------------------------------------------------------------------


def summary_base(
    cfg: Any, task_name: str, n_episodes: int | None, n_transitions: int | None
) -> dict[str, Any]:
    """The fields of `training_summary.json` that do not change during a run (`dataset` is
    None for RL on the env reward, which uses no demonstrations)."""
    import lerobot_drail
    from lerobot_drail.io.package_files import with_config_names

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
        "command": "lerobot-drail-train " + " ".join(shlex.quote(a) for a in with_config_names(sys.argv[1:])),
        "lerobot_drail_version": lerobot_drail.__version__,
    }


def read_training_summary(pretrained_dir: str | Path) -> dict[str, Any]:
    """`training_summary.json` of a checkpoint ({} if absent)."""
    return _read_json_object(Path(pretrained_dir) / TRAINING_SUMMARY) or {}


def read_provenance(pretrained_dir: str | Path) -> dict[str, Any] | None:
    """`provenance.json` of a checkpoint (`lerobot_drail.runs.provenance`; None if absent: a
    checkpoint written before provenance was recorded)."""
    return _read_json_object(Path(pretrained_dir) / PROVENANCE)


def recorded_task(pretrained_dir: str | Path) -> str | None:
    """The task a checkpoint was trained on, from training_summary.json or train_config.json."""
    for name in (TRAINING_SUMMARY, TRAIN_CONFIG_NAME):
        data = _read_json_object(Path(pretrained_dir) / name) or {}
        task = data.get("task")
        if isinstance(task, dict):  # a nested task config
            task = task.get("name")
        if isinstance(task, str) and task:
            return task
    return None


def _read_json_object(path: Path) -> dict[str, Any] | None:
    """A JSON object file of a checkpoint (None if absent; `CorruptFileError` if invalid)."""
    if not path.is_file():
        return None
    data = read_json(path)
    return data if isinstance(data, dict) else None


# --- reading a checkpoint ---------------------------------------------------------------------


@dataclass(frozen=True)
class Checkpoint:
    """The parts of one checkpoint.

    `step_dir` is `<run>/checkpoints/<step>` (None for a bare `pretrained_model` folder or a
    published repo); `pretrained_dir` holds config.json + model.safetensors.
    """

    pretrained_dir: Path
    step_dir: Path | None
    reward_dir: Path | None

    @property
    def folder(self) -> Path:
        """`step_dir` for a run checkpoint, else the folder holding config.json."""
        return self.step_dir or self.pretrained_dir

    @property
    def eval_info_path(self) -> Path:
        """Where the eval command leaves `eval_info.json` for the push command."""
        return self.folder / EVAL_INFO

    @property
    def is_run_checkpoint(self) -> bool:
        return self.step_dir is not None


def resolve_checkpoint(path: str | Path) -> Checkpoint:
    """Accepts `<run>`, `<run>/checkpoints/last`, `.../<step>`, `.../<step>/pretrained_model` or
    any folder with a config.json (e.g. a published repo)."""
    path = Path(path).expanduser()
    if path.is_symlink() and not path.exists():
        raise dangling_link_error(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    if not path.is_dir():
        raise NotADirectoryError(f"checkpoint {path} is not a folder")
    path = path.resolve()  # follows the `last` symlink
    last = path / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    if last.is_symlink() and not last.exists():
        raise dangling_link_error(last)
    for cand in (path, path / PRETRAINED_MODEL_DIR, last / PRETRAINED_MODEL_DIR):
        if (cand / CONFIG_NAME).is_file():
            pretrained = cand.resolve()
            break
    else:
        raise FileNotFoundError(
            f"{path} is not a checkpoint: no {CONFIG_NAME} in it, in {PRETRAINED_MODEL_DIR}/ or in "
            f"{CHECKPOINTS_DIR}/{LAST_CHECKPOINT_LINK}/{PRETRAINED_MODEL_DIR}/"
        )
    if pretrained.name == PRETRAINED_MODEL_DIR:
        step_dir = pretrained.parent
        reward = step_dir / REWARD_MODEL_DIR
        return Checkpoint(pretrained, step_dir, reward if reward.is_dir() else None)
    reward = pretrained / REWARD_MODEL_DIR
    return Checkpoint(pretrained, None, reward if reward.is_dir() else None)


def find_checkpoint(path_or_id: str | Path, hub_dir: str | Path | None = None) -> Checkpoint:
    """The checkpoint a policy reference names: a checkpoint folder in any form that
    `resolve_checkpoint` accepts, a local-hub repo id or a Hugging Face Hub repo id
    (`lerobot_drail.io.repos.resolve_pretrained`)."""
    return resolve_checkpoint(resolve_pretrained(path_or_id, hub_dir=hub_dir))


def load_policy(
    checkpoint: Checkpoint | str | Path, device: str = "cpu", hub_dir: str | Path | None = None
) -> tuple[Any, Any, Any, Path]:
    """Loads a policy and its processors.

    `checkpoint`: a resolved `Checkpoint`, or a reference that `find_checkpoint` resolves (a
    run folder, `<run>/checkpoints/last`, `.../<step>`, `.../pretrained_model`, a local-hub repo
    id or a Hugging Face Hub repo id). Returns `(policy, preprocessor, postprocessor,
    checkpoint_dir)` where `checkpoint_dir` is `Checkpoint.folder`. The policy is in eval mode
    on `device`.
    """
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class
    from lerobot.utils.device_utils import is_torch_device_available

    if not is_torch_device_available(device):
        raise ValueError(f"device {device!r} is not available on this machine")
    ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else find_checkpoint(checkpoint, hub_dir)
    folder = ckpt.pretrained_dir
    if not (folder / SAFETENSORS_SINGLE_FILE).is_file():
        raise FileNotFoundError(f"{folder} has a {CONFIG_NAME} but no {SAFETENSORS_SINGLE_FILE}")
    check_folder(folder)  # truncated weights, invalid JSON: one clear error before loading
    try:
        config = PreTrainedConfig.from_pretrained(folder)
    except Exception as e:  # draccus/JSON errors, unknown policy type
        raise ValueError(f"cannot read the policy config {folder / CONFIG_NAME}: {one_line(e)}") from e
    config.device = device
    policy_cls = get_policy_class(config.type)
    try:
        policy = policy_cls.from_pretrained(folder, config=config, strict=True)
    except RuntimeError as e:  # missing / unexpected / mis-shaped weights
        raise ValueError(f"the weights in {folder} do not match its {CONFIG_NAME}: {one_line(e)}") from e
    policy.to(device)
    policy.eval()

    preprocessor_file = folder / f"{POLICY_PREPROCESSOR_DEFAULT_NAME}.json"
    if preprocessor_file.is_file() and (folder / f"{POLICY_POSTPROCESSOR_DEFAULT_NAME}.json").is_file():
        overrides = {}
        if _has_step(preprocessor_file, "device_processor"):
            overrides = {"device_processor": {"device": device}}
        preprocessor, postprocessor = make_pre_post_processors(
            config, pretrained_path=str(folder), preprocessor_overrides=overrides
        )
    else:
        logger.warning("%s has no saved processors; using fresh ones (no dataset statistics)", folder)
        preprocessor, postprocessor = make_pre_post_processors(config)
    return policy, preprocessor, postprocessor, ckpt.folder


def _has_step(pipeline_json: Path, registry_name: str) -> bool:
    try:
        steps = json.loads(pipeline_json.read_text()).get("steps", [])
    except (OSError, ValueError):
        return False
    return any(isinstance(s, dict) and s.get("registry_name") == registry_name for s in steps)


def policy_dims(policy_or_config: Any) -> tuple[int | None, int | None]:
    """(observation.state dim, action dim) of a policy or its config (None if unknown)."""
    config = getattr(policy_or_config, "config", policy_or_config)
    inputs = getattr(config, "input_features", {}) or {}
    outputs = getattr(config, "output_features", {}) or {}
    obs = inputs.get(OBS_STATE)
    act = outputs.get(ACTION)
    return (None if obs is None else int(obs.shape[0]), None if act is None else int(act.shape[0]))


def check_policy_task(
    policy: Any, task: TaskSpec, checkpoint: str | Path, trained_task: str | None = None
) -> None:
    """Raises ValueError if the policy's input/output dims do not fit `task`."""
    obs_dim, act_dim = policy_dims(policy)
    origin = f"task {trained_task}" if trained_task else "another task"
    config = getattr(policy, "config", policy)
    image = (getattr(config, "input_features", {}) or {}).get(OBS_IMAGE)
    image_shape = None if image is None else tuple(image.shape)
    expected_image = None if task.image_shape is None else tuple(task.image_shape)
    if image_shape != expected_image and (image_shape is not None or obs_dim is not None):
        mine = f"image observations {image_shape}" if image_shape else f"obs dim {obs_dim}"
        theirs = f"image observations {expected_image}" if expected_image else f"obs dim {task.obs_dim}"
        raise ValueError(
            f"checkpoint {checkpoint} was trained for {origin} ({mine}); task {task.name} expects {theirs}"
        )
    if obs_dim is not None and obs_dim != task.obs_dim:
        raise ValueError(
            f"checkpoint {checkpoint} was trained for {origin} (obs dim {obs_dim}); "
            f"task {task.name} expects obs dim {task.obs_dim}"
        )
    if act_dim is not None and act_dim != task.action_dim:
        raise ValueError(
            f"checkpoint {checkpoint} was trained for {origin} (action dim {act_dim}); "
            f"task {task.name} expects action dim {task.action_dim}"
        )
