"""Publishing trained checkpoints: a local folder hub and the Hugging Face Hub.

A published repo holds the policy's `pretrained_model/` files at its root (so
`PPOPolicy.from_pretrained(<repo>)` and `lerobot-eval --policy.path=<repo>` work), the reward
model under `reward_model/`, `eval_info.json` and a `README.md` model card.

The local hub is a folder (default `~/.cache/lerobot_drail/hub`, or `$LEROBOT_DRAIL_HUB`) in
which the model repo `user/name` lives at `<hub>/user/name/` and the dataset repo `user/name`
at `<hub>/datasets/user/name/` (a LeRobotDataset folder with our card as README.md).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lerobot_drail import locks
from lerobot_drail.files import dangling_link_error, read_json

HUB_ENV_VAR = "LEROBOT_DRAIL_HUB"
DEFAULT_HUB_DIR = Path("~/.cache/lerobot_drail/hub")
HUBS = ("local", "hf")
DATASETS_DIR = "datasets"  # dataset repos of the local hub live under <hub>/datasets/
PRETRAINED_DIR = "pretrained_model"
REWARD_DIR = "reward_model"
EVAL_INFO = "eval_info.json"
SUMMARY_FILE = "training_summary.json"
TRAIN_CONFIG_FILE = "train_config.json"
_REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*/[A-Za-z0-9][A-Za-z0-9_.-]*$")
# Owners that name a hub's own namespaces: on the local hub `datasets/x` would be the folder of
# every dataset repo of owner x, on the Hugging Face Hub these prefixes select a repo type.
RESERVED_OWNERS = ("datasets", "models", "spaces")


class HubError(Exception):
    """The Hugging Face Hub refused an operation (authentication, permissions, ...)."""


class HubUnreachableError(HubError, ConnectionError):
    """The Hugging Face Hub cannot be reached (offline mode, no network, bad endpoint)."""


class PretrainedNotFoundError(FileNotFoundError):
    """A policy reference is neither a folder, a local-hub repo nor a reachable Hub repo."""


# --- checkpoint layout -----------------------------------------------------------------------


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
    def eval_info_path(self) -> Path:
        """Where the eval command leaves `eval_info.json` for the push command."""
        return (self.step_dir or self.pretrained_dir) / EVAL_INFO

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
    last = path / "checkpoints" / "last"
    if last.is_symlink() and not last.exists():
        raise dangling_link_error(last)
    candidates = [path, path / PRETRAINED_DIR, path / "checkpoints" / "last" / PRETRAINED_DIR]
    for cand in candidates:
        if (cand / "config.json").is_file():
            pretrained = cand.resolve()
            break
    else:
        raise FileNotFoundError(
            f"{path} is not a checkpoint: no config.json in it, in {PRETRAINED_DIR}/ or in "
            f"checkpoints/last/{PRETRAINED_DIR}/"
        )
    if pretrained.name == PRETRAINED_DIR:
        step_dir = pretrained.parent
        reward = step_dir / REWARD_DIR
        return Checkpoint(pretrained, step_dir, reward if reward.is_dir() else None)
    reward = pretrained / REWARD_DIR
    return Checkpoint(pretrained, None, reward if reward.is_dir() else None)


def _read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object file of a checkpoint (None if absent; `CorruptFileError` if invalid)."""
    if not path.is_file():
        return None
    data = read_json(path)
    return data if isinstance(data, dict) else None


def read_training_summary(pretrained_dir: str | Path) -> dict[str, Any]:
    """`training_summary.json` of a checkpoint ({} if absent)."""
    return _read_json(Path(pretrained_dir) / SUMMARY_FILE) or {}


def recorded_task(pretrained_dir: str | Path) -> str | None:
    """The task a checkpoint was trained on, from training_summary.json or train_config.json."""
    for name in (SUMMARY_FILE, TRAIN_CONFIG_FILE):
        data = _read_json(Path(pretrained_dir) / name) or {}
        task = data.get("task")
        if isinstance(task, dict):  # a nested task config
            task = task.get("name")
        if isinstance(task, str) and task:
            return task
    return None


# --- local hub --------------------------------------------------------------------------------


def local_hub_dir(hub_dir: str | Path | None = None) -> Path:
    """`hub_dir`, else `$LEROBOT_DRAIL_HUB`, else `~/.cache/lerobot_drail/hub`."""
    return Path(hub_dir or os.environ.get(HUB_ENV_VAR) or DEFAULT_HUB_DIR).expanduser()


def validate_repo_id(repo_id: str) -> str:
    """`repo_id` if it is a `user/name` that resolves to its own folder and nothing else."""
    if not _REPO_ID.match(repo_id) or ".." in repo_id:
        raise ValueError(
            f"invalid repo id {repo_id!r}: expected 'user/name' (letters, digits, '-', '_', '.')"
        )
    owner = repo_id.split("/")[0]
    if owner.lower() in RESERVED_OWNERS:
        raise ValueError(
            f"invalid repo id {repo_id!r}: {owner!r} is one of the hub's own namespaces "
            f"({', '.join(RESERVED_OWNERS)}; the local hub keeps dataset repos under <hub>/{DATASETS_DIR}/), "
            "not an owner; choose another"
        )
    return repo_id


def local_repo_dir(repo_id: str, hub_dir: str | Path | None = None) -> Path:
    return local_hub_dir(hub_dir) / validate_repo_id(repo_id)


def _looks_like_repo_id(ref: str) -> bool:
    return bool(_REPO_ID.match(ref)) and ".." not in ref


# --- Hugging Face Hub -------------------------------------------------------------------------


def _hf_offline() -> bool:
    from huggingface_hub import constants

    flag = os.environ.get("HF_HUB_OFFLINE", "").strip().upper()
    return constants.HF_HUB_OFFLINE or flag in {"1", "ON", "YES", "TRUE"}


def _connection_errors() -> tuple[type[BaseException], ...]:
    import importlib

    from huggingface_hub.errors import OfflineModeIsEnabled

    errors: list[type[BaseException]] = [OfflineModeIsEnabled, ConnectionError, TimeoutError]
    # huggingface_hub 1.x talks through httpx, 2.x (with LeRobot 0.7) through httpx2.
    for module in ("httpx2", "httpx"):
        with contextlib.suppress(ImportError):
            errors.append(importlib.import_module(module).TransportError)
    return tuple(errors)


def _one_line(exc: BaseException) -> str:
    return " ".join((str(exc) or type(exc).__name__).split())


@contextlib.contextmanager
def _hf_session(what: str) -> Iterator[Any]:
    """An `HfApi` for one publication; offline mode, connection failures and refusals by the
    Hub become one-line `HubUnreachableError` / `HubError`s."""
    from huggingface_hub import HfApi
    from huggingface_hub.errors import HfHubHTTPError

    hint = "publish to the local hub instead with --hub=local"
    if _hf_offline():
        raise HubUnreachableError(
            f"cannot reach the Hugging Face Hub (offline): HF_HUB_OFFLINE is set; {hint}"
        )
    try:
        yield HfApi()
    except _connection_errors() as e:
        raise HubUnreachableError(f"cannot reach the Hugging Face Hub: {_one_line(e)}; {hint}") from e
    except HfHubHTTPError as e:
        raise HubError(f"the Hugging Face Hub refused the upload of {what}: {_one_line(e)}") from e


def _hf_lock(repo_id: str, kind: str, hub_dir: str | Path | None) -> contextlib.AbstractContextManager:
    """One publisher per Hugging Face Hub repo on this machine (a lock in the local hub folder)."""
    return locks.exclusive(local_hub_dir(hub_dir) / ".hf" / kind / repo_id, f"Hugging Face Hub {kind} repo")


def _upload_to_hf(folder: Path, repo_id: str, private: bool, message: str) -> str:
    with _hf_session(repo_id) as api:
        url = api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.upload_folder(repo_id=repo_id, repo_type="model", folder_path=folder, commit_message=message)
    return str(url)


# --- model card -------------------------------------------------------------------------------


def _eval_numbers(eval_info: dict[str, Any]) -> tuple[float | None, float | None, int | None]:
    overall = eval_info.get("overall", {})
    pc = overall.get("pc_success")
    ret = overall.get("avg_sum_reward")
    n = overall.get("n_episodes")
    return (
        None if pc is None else float(pc),
        None if ret is None else float(ret),
        None if n is None else int(n),
    )


def render_model_card(
    repo_id: str,
    summary: dict[str, Any],
    eval_info: dict[str, Any] | None,
    load_ref: str | None = None,
    local_folder: str | Path | None = None,
) -> str:
    """The README.md of a published checkpoint (YAML front matter with a model-index + body).

    `load_ref` is what users pass to `--policy.path=` (default `repo_id`); `local_folder` is the
    repo's folder when it lives in a local hub (LeRobot's own commands need the folder path).
    Card validation is skipped: it needs huggingface.co even for a local hub.
    """
    from huggingface_hub import EvalResult, ModelCard, ModelCardData

    from lerobot_drail.tasks.registry import UnknownTaskError, get_task

    load_ref = load_ref or repo_id
    task_name = str(summary.get("task") or "unknown")
    method = str(summary.get("method") or "unknown")
    policy_type = str(summary.get("policy_type") or "unknown")
    dataset = summary.get("dataset") or {}
    dataset_repo = dataset.get("repo_id")
    try:
        spec = get_task(task_name)
    except UnknownTaskError:
        spec = None
    gym_id = spec.gym_id if spec else task_name
    env_type = spec.env_type if spec else "<env type>"
    has_success = spec.success_metric if spec else True

    settings = (eval_info or {}).get("eval_settings", {})
    pc, ret, n_eval = _eval_numbers(eval_info) if eval_info else (None, None, None)
    results = []
    if pc is not None and has_success:
        results.append(
            EvalResult(
                task_type="robotics",
                dataset_type="gymnasium",
                dataset_name=gym_id,
                metric_type="success_rate",
                metric_name="pc_success",
                metric_value=round(pc, 2),
            )
        )
    if ret is not None:
        results.append(
            EvalResult(
                task_type="robotics",
                dataset_type="gymnasium",
                dataset_name=gym_id,
                metric_type="return",
                metric_name="avg_sum_reward",
                metric_value=round(ret, 4),
            )
        )
    tags = list(dict.fromkeys(["lerobot", "drail", method, task_name, "imitation-learning"]))
    data = ModelCardData(
        license="apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=tags,
        datasets=[dataset_repo] if dataset_repo else None,
        model_name=repo_id,
        eval_results=results or None,
    )

    def fmt(value: Any) -> str:
        return "?" if value is None else str(value)

    lines = [
        f"# {repo_id}",
        "",
        f"A **{policy_type}** policy for the **{task_name}** task, trained with **{method}** "
        "(`lerobot_drail`, a LeRobot extension implementing DRAIL: adversarial imitation "
        "learning with a diffusion discriminator as the reward, PPO as the learner).",
        "",
        "| | |",
        "|---|---|",
        f"| Task | `{task_name}`: {spec.description if spec else '?'} |",
        f"| Environment | gymnasium `{gym_id}`, LeRobot `--env.type={env_type}` |",
        f"| Dataset | `{fmt(dataset_repo)}` ({fmt(dataset.get('n_episodes'))} episodes, "
        f"{fmt(dataset.get('n_transitions'))} transitions) |",
        f"| Method | {method} |",
        f"| Env steps | {fmt(summary.get('env_steps'))} |",
        f"| Seed | {fmt(summary.get('seed'))} |",
        f"| lerobot_drail | {fmt(summary.get('lerobot_drail_version'))} |",
        "",
        "## Evaluation",
        "",
    ]
    if eval_info is None:
        lines += ["No evaluation results were provided.", ""]
    else:
        stochastic = settings.get("stochastic")
        policy_mode = (
            "unknown" if stochastic is None else ("stochastic" if stochastic else "deterministic (mean)")
        )
        lines += [
            "| Success rate (%) | Avg return | Episodes | Seeds | Policy |",
            "|---|---|---|---|---|",
            f"| {'n/a' if pc is None or not has_success else f'{pc:.1f}'} | "
            f"{'?' if ret is None else f'{ret:.3f}'} | {fmt(n_eval)} | "
            + (
                f"{settings['seed']} .. {settings['seed'] + (n_eval or 1) - 1}"
                if isinstance(settings.get("seed"), int)
                else "?"
            )
            + f" | {policy_mode} |",
            "",
        ]
        if settings.get("options"):
            lines += [f"Task options: `{json.dumps(settings['options'], sort_keys=True)}`.", ""]
    lines += ["## Reproduce", ""]
    if summary.get("command"):
        lines += ["Training:", "", "```bash", str(summary["command"]), "```", ""]
    n_cmd = n_eval or 100
    seed_cmd = settings.get("seed", 1000)
    lines += [
        "Evaluation"
        + (
            f" (this copy lives in a local lerobot_drail hub: set `LEROBOT_DRAIL_HUB={Path(local_folder).parents[1]}`):"
            if local_folder
            else ":"
        ),
        "",
        "```bash",
        f"lerobot-drail-eval --policy.path={load_ref} --task={task_name} --n_episodes={n_cmd} --seed={seed_cmd}",
        f"MUJOCO_GL=egl lerobot-eval --policy.path={local_folder or load_ref} --env.type={env_type} "
        f"--eval.n_episodes={n_cmd} --policy.device=cpu",
        "```",
        "",
        "Loading in Python:",
        "",
        "```python",
        "from lerobot_drail.evaluation import load_policy",
        f'policy, preprocessor, postprocessor, _ = load_policy("{load_ref}")',
        "```",
        "",
    ]
    content = f"---\n{data.to_yaml()}\n---\n\n" + "\n".join(lines)
    return str(ModelCard(content))


# --- publishing --------------------------------------------------------------------------------


def _copy_tree_files(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for item in sorted(src.iterdir()):
        if item.name.startswith("."):
            continue
        if item.is_dir():
            shutil.copytree(item, dst / item.name, dirs_exist_ok=True)
        else:
            shutil.copy2(item, dst / item.name)


def _stage_repo(ckpt: Checkpoint, staging: Path, eval_info: dict[str, Any] | None, card: str) -> None:
    _copy_tree_files(ckpt.pretrained_dir, staging)
    if ckpt.reward_dir is not None:
        _copy_tree_files(ckpt.reward_dir, staging / REWARD_DIR)
    if eval_info is not None:
        (staging / EVAL_INFO).write_text(json.dumps(eval_info, indent=2))
    (staging / "README.md").write_text(card)


def _check_eval_matches(summary: dict[str, Any], eval_info: dict[str, Any] | None) -> None:
    settings = (eval_info or {}).get("eval_settings", {})
    ev_task, ck_task = settings.get("task"), summary.get("task")
    if ev_task and ck_task and ev_task != ck_task:
        raise ValueError(f"eval_info is for task {ev_task!r} but the checkpoint was trained on {ck_task!r}")
    ev_steps, ck_steps = settings.get("env_steps"), summary.get("env_steps")
    if ev_steps is not None and ck_steps is not None and ev_steps != ck_steps:
        raise ValueError(
            f"eval_info was computed for the checkpoint at {ev_steps} env steps, "
            f"this checkpoint is at {ck_steps}; re-run lerobot-drail-eval on it"
        )


def _publish_folder(target: Path, fill: Callable[[Path], None], kind: str) -> None:
    """Replace `target`, a `kind` ("model" or "dataset") repo folder, atomically by a folder
    that `fill` writes: nothing changes on failure, and the old repo stays in place until the
    new one is complete. One publisher per repo (`lerobot_drail.locks`); what an interrupted
    publication left next to it is cleaned up (or put back) first."""
    with locks.exclusive(target, f"{kind} repo"):
        locks.clean_leftovers(target)
        _check_replaceable(target, kind)
        _fill_and_replace(target, fill)


def _check_replaceable(target: Path, kind: str) -> None:
    """Refuse to replace anything but an empty folder or a published repo of the same kind."""
    if not target.exists() and not target.is_symlink():
        return
    marker = "config.json" if kind == "model" else "meta/info.json"
    if (
        target.is_symlink()
        or not target.is_dir()
        or (any(target.iterdir()) and not (target / marker).is_file())
    ):
        raise FileExistsError(
            f"{target} exists and is not a published {kind} repo (no {marker}); refusing to replace it"
        )


def _fill_and_replace(target: Path, fill: Callable[[Path], None]) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes it private
    try:
        fill(staging)
        _replace_dir(staging, target)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def _replace_dir(new: Path, target: Path) -> None:
    """Moves the complete folder `new` to `target`, replacing an existing one."""
    if not target.exists():
        os.rename(new, target)
        return
    old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
    os.rename(target, old)
    try:
        os.rename(new, target)
    except OSError:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def publish_checkpoint(
    checkpoint_dir: str | Path,
    repo_id: str,
    eval_info: dict[str, Any] | None,
    hub: str = "local",
    hub_dir: str | Path | None = None,
    private: bool = False,
) -> str:
    """Publishes a checkpoint as `repo_id` on the local hub or the Hugging Face Hub.

    Returns the location: the repo folder (local) or the repo URL (hf).
    """
    if hub not in HUBS:
        raise ValueError(f"unknown hub {hub!r}; use one of: {', '.join(HUBS)}")
    validate_repo_id(repo_id)
    ckpt = resolve_checkpoint(checkpoint_dir)
    summary = read_training_summary(ckpt.pretrained_dir)
    if not summary.get("task"):
        task = recorded_task(ckpt.pretrained_dir)
        summary = {**summary, "task": task} if task else summary
    _check_eval_matches(summary, eval_info)

    if hub == "local":
        target = local_repo_dir(repo_id, hub_dir)
        card = render_model_card(repo_id, summary, eval_info, load_ref=repo_id, local_folder=target)
        _publish_folder(target, lambda staging: _stage_repo(ckpt, staging, eval_info, card), "model")
        return str(target)

    card = render_model_card(repo_id, summary, eval_info)
    with tempfile.TemporaryDirectory(prefix="lerobot_drail_push_") as tmp:
        staging = Path(tmp) / "repo"
        _stage_repo(ckpt, staging, eval_info, card)
        steps = summary.get("env_steps")
        message = f"Upload {summary.get('method', 'policy')} checkpoint" + (
            f" at {steps} env steps" if steps else ""
        )
        with _hf_lock(repo_id, "model", hub_dir):
            return _upload_to_hf(staging, repo_id, private, message)


def resolve_pretrained(path_or_id: str | Path, hub_dir: str | Path | None = None) -> Path:
    """An existing folder -> itself; a repo in the local hub -> its folder; else a Hugging Face
    Hub download (snapshot_download). Raises PretrainedNotFoundError when none works."""
    path = Path(path_or_id).expanduser()
    if path.is_dir():
        return path
    if path.is_symlink():  # a `last` link to a missing checkpoint
        raise dangling_link_error(path)
    ref = str(path_or_id)
    hub = local_hub_dir(hub_dir)
    if path.exists():
        raise NotADirectoryError(f"{ref} is a file, not a checkpoint folder")
    if not _looks_like_repo_id(ref):
        raise PretrainedNotFoundError(f"{ref} does not exist (and is not a 'user/name' repo id)")
    local = hub / ref
    if local.is_dir():
        return local
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import RepositoryNotFoundError

    try:
        return Path(snapshot_download(repo_id=ref, repo_type="model"))
    except RepositoryNotFoundError as e:
        raise PretrainedNotFoundError(
            f"{ref} is neither a folder nor a repo in the local hub {hub}, and the Hugging Face Hub "
            "has no such (accessible) repo"
        ) from e
    except Exception as e:  # offline, unreachable, not in the cache ...
        raise PretrainedNotFoundError(
            f"{ref} is neither a folder nor a repo in the local hub {hub}; "
            f"the Hugging Face Hub could not be reached: {_one_line(e)}"
        ) from e


# --- datasets -----------------------------------------------------------------------------------


def local_dataset_dir(repo_id: str, hub_dir: str | Path | None = None) -> Path:
    """Folder of the dataset repo `repo_id` in the local hub."""
    return local_hub_dir(hub_dir) / DATASETS_DIR / validate_repo_id(repo_id)


def resolve_dataset_root(ref: str | Path) -> Path:
    """A dataset folder, or a repo id looked up in `$HF_LEROBOT_HOME` (where lerobot-drail-convert
    writes by default)."""
    path = Path(ref).expanduser()
    if path.is_dir():
        return path
    if path.exists():
        raise NotADirectoryError(f"dataset {ref} is a file, not a dataset folder")
    if _looks_like_repo_id(str(ref)):
        from lerobot.utils.constants import HF_LEROBOT_HOME

        from lerobot_drail.configs import default_dataset_root

        candidate = default_dataset_root(str(ref))
        if candidate.is_dir():
            return candidate
        raise FileNotFoundError(f"dataset {ref} is neither a folder nor a dataset in {HF_LEROBOT_HOME}")
    raise FileNotFoundError(f"dataset {ref} does not exist")


def _dataset_card(root: Path, repo_id: str) -> str:
    """The dataset's own card (README.md, filled from datasets_cards/ when it was written), with
    its repo id replaced by `repo_id`."""
    path = root / "README.md"
    if not path.is_file():
        raise FileNotFoundError(
            f"dataset {root} has no README.md dataset card (lerobot-drail-convert writes one); "
            "re-create it with lerobot-drail-convert"
        )
    card = path.read_text()
    heading = re.search(r"^# (\S+)\s*$", card, flags=re.MULTILINE)
    if heading and heading.group(1) != repo_id:
        card = card.replace(heading.group(1), repo_id)
    return card


def publish_dataset(
    dataset: str | Path,
    repo_id: str,
    hub: str = "local",
    hub_dir: str | Path | None = None,
    private: bool = False,
) -> str:
    """Publishes a LeRobotDataset folder (e.g. written by lerobot-drail-convert) as `repo_id`.

    The data is checked first (it must load with `load_expert_transitions`). Local hub: the
    folder is copied to `<hub>/datasets/<repo_id>/` and renamed into place once complete. Hugging
    Face Hub: LeRobot's `LeRobotDataset.push_to_hub` uploads the data (and its own card), then our
    card replaces LeRobot's README.md and the `v3.0` tag is set on that commit. Returns the folder
    (local) or the repo URL (hf).
    """
    from lerobot_drail.data.load import load_expert_transitions

    if hub not in HUBS:
        raise ValueError(f"unknown hub {hub!r}; use one of: {', '.join(HUBS)}")
    validate_repo_id(repo_id)
    root = resolve_dataset_root(dataset)
    load_expert_transitions(root, trim_at_success=False)  # raises DatasetError on a bad dataset
    card = _dataset_card(root, repo_id)

    if hub == "local":
        target = local_dataset_dir(repo_id, hub_dir)

        def fill(staging: Path) -> None:
            _copy_tree_files(root, staging)
            (staging / "README.md").write_text(card)

        _publish_folder(target, fill, "dataset")
        return str(target)
    with _hf_lock(repo_id, "dataset", hub_dir):
        return _push_dataset_to_hf(root, repo_id, card, private)


def _push_dataset_to_hf(root: Path, repo_id: str, card: str, private: bool) -> str:
    from huggingface_hub.errors import RevisionNotFoundError
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.data.record import CODEBASE_VERSION

    with _hf_session(f"dataset {repo_id}") as api:
        # Fails before any upload when the Hub cannot be reached.
        url = api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
        dataset = LeRobotDataset(repo_id, root=root)
        dataset.push_to_hub(
            tags=["drail", "imitation-learning"], license="apache-2.0", tag_version=False, private=private
        )
        # push_to_hub wrote LeRobot's generic card over ours: put ours back, then tag that commit.
        api.upload_file(
            path_or_fileobj=card.encode(),
            path_in_repo="README.md",
            repo_id=repo_id,
            repo_type="dataset",
            commit_message="Dataset card",
        )
        with contextlib.suppress(RevisionNotFoundError):
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        api.create_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
    return str(url)
