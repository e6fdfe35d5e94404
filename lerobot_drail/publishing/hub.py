"""Publishing checkpoints and datasets on the local hub or the Hugging Face Hub.

A published model repo holds the policy's `pretrained_model/` files at its root (so
`PPOPolicy.from_pretrained(<repo>)` and `lerobot-eval --policy.path=<repo>` work), the reward
model under `reward_model/`, `eval_info.json`, the checkpoint's `provenance.json` (with the
policy files) and a `README.md` model card (`lerobot_drail.publishing.model_card`). A published dataset repo is a LeRobotDataset folder with our card
as README.md. Where repos live on the local hub is `lerobot_drail.io.repos`; the checkpoint is read
through `lerobot_drail.runs.checkpoint`.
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
from pathlib import Path
from typing import Any

from lerobot_drail.io import locks
from lerobot_drail.io.files import one_line, reporting_full_disk
from lerobot_drail.io.repos import (
    local_dataset_dir,
    local_hub_dir,
    local_repo_dir,
    resolve_dataset_root,
    validate_repo_id,
)
from lerobot_drail.publishing.model_card import render_model_card
from lerobot_drail.runs.checkpoint import (
    EVAL_INFO,
    REWARD_MODEL_DIR,
    Checkpoint,
    read_provenance,
    read_training_summary,
    recorded_task,
    resolve_checkpoint,
)

HUBS = ("local", "hf")


class HubError(Exception):
    """The Hugging Face Hub refused an operation (authentication, permissions, ...)."""


class HubUnreachableError(HubError, ConnectionError):
    """The Hugging Face Hub cannot be reached (offline mode, no network, bad endpoint)."""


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
        raise HubUnreachableError(f"cannot reach the Hugging Face Hub: {one_line(e)}; {hint}") from e
    except HfHubHTTPError as e:
        raise HubError(f"the Hugging Face Hub refused the upload of {what}: {one_line(e)}") from e


def _hf_lock(repo_id: str, kind: str, hub_dir: str | Path | None) -> contextlib.AbstractContextManager:
    """One publisher per Hugging Face Hub repo on this machine (a lock in the local hub folder)."""
    return locks.exclusive(local_hub_dir(hub_dir) / ".hf" / kind / repo_id, f"Hugging Face Hub {kind} repo")


def _upload_to_hf(folder: Path, repo_id: str, private: bool, message: str) -> str:
    with _hf_session(repo_id) as api:
        url = api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.upload_folder(repo_id=repo_id, repo_type="model", folder_path=folder, commit_message=message)
    return str(url)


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
        _copy_tree_files(ckpt.reward_dir, staging / REWARD_MODEL_DIR)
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
    new one is complete. One publisher per repo (`lerobot_drail.io.locks`); what an interrupted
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
    kept = f"the repo at {target} is unchanged" if target.exists() else f"nothing was published at {target}"
    try:
        with reporting_full_disk(f"repo {target}", kept):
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


def copy_published_repo(source: Path, target: Path) -> None:
    """Publish the published model repo folder `source` (what `publish_checkpoint` wrote) again
    as the local-hub folder `target`, atomically and under the repo's lock."""
    if not (source / "config.json").is_file():
        raise FileNotFoundError(f"{source} is not a published model repo (no config.json)")
    _publish_folder(target, lambda staging: _copy_tree_files(source, staging), "model")


def publish_checkpoint(
    checkpoint: Checkpoint | str | Path,
    repo_id: str,
    eval_info: dict[str, Any] | None,
    hub: str = "local",
    hub_dir: str | Path | None = None,
    private: bool = False,
) -> str:
    """Publishes a checkpoint (a resolved `Checkpoint`, or a folder that `resolve_checkpoint`
    accepts) as `repo_id` on the local hub or the Hugging Face Hub.

    Returns the location: the repo folder (local) or the repo URL (hf).
    """
    if hub not in HUBS:
        raise ValueError(f"unknown hub {hub!r}; use one of: {', '.join(HUBS)}")
    validate_repo_id(repo_id)
    ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else resolve_checkpoint(checkpoint)
    summary = read_training_summary(ckpt.pretrained_dir)
    if not summary.get("task"):
        task = recorded_task(ckpt.pretrained_dir)
        summary = {**summary, "task": task} if task else summary
    _check_eval_matches(summary, eval_info)
    origin = read_provenance(ckpt.pretrained_dir)

    if hub == "local":
        target = local_repo_dir(repo_id, hub_dir)
        card = render_model_card(
            repo_id, summary, eval_info, load_ref=repo_id, local_folder=target, provenance=origin
        )
        _publish_folder(target, lambda staging: _stage_repo(ckpt, staging, eval_info, card), "model")
        return str(target)

    card = render_model_card(repo_id, summary, eval_info, provenance=origin)
    with tempfile.TemporaryDirectory(prefix="lerobot_drail_push_") as tmp:
        staging = Path(tmp) / "repo"
        with reporting_full_disk(f"the staging copy {staging} of {repo_id}", "nothing was uploaded"):
            _stage_repo(ckpt, staging, eval_info, card)
        steps = summary.get("env_steps")
        message = f"Upload {summary.get('method', 'policy')} checkpoint" + (
            f" at {steps} env steps" if steps else ""
        )
        with _hf_lock(repo_id, "model", hub_dir):
            return _upload_to_hf(staging, repo_id, private, message)


# --- datasets -----------------------------------------------------------------------------------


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
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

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
