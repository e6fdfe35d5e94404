"""The model zoo: trained models shipped with the package.

`lerobot_drail/publishing/zoo/` is a local hub folder, in the layout `lerobot-drail-push` writes: the repo
`lerobot_drail/<task>_drail` (policy files at its root, `reward_model/`, `eval_info.json`, the
model card) lives at `lerobot_drail/publishing/zoo/lerobot_drail/<task>_drail/`. A model is added with
`lerobot-drail-push --checkpoint=<run>/checkpoints/last --repo_id=lerobot_drail/<task>_drail
--hub_dir=lerobot_drail/publishing/zoo`.

A policy reference that names a zoo repo resolves to it in place when the user's local hub has
no repo of that name (`lerobot_drail.io.repos.resolve_pretrained`, which knows the zoo's folder,
`ZOO_HUB_DIR`, and looks a repo up in it, `zoo_repo_dir`). `install` copies the zoo into the
local hub and into the Hugging Face cache, where LeRobot's own loaders (`lerobot-eval
--policy.path=lerobot_drail/<task>_drail`) find it offline.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lerobot_drail.io import repos

EVAL_INFO = "eval_info.json"
TRAINING_SUMMARY = "training_summary.json"


@dataclass(frozen=True)
class ZooModel:
    """One shipped model: its repo id, folder and what its files record."""

    repo_id: str
    folder: Path
    task: str | None
    method: str | None
    env_steps: int | None
    seed: int | None
    success: float | None  # percent, None for return-judged tasks
    mean_return: float | None
    n_episodes: int | None


def zoo_models(zoo_dir: Path | None = None) -> list[ZooModel]:
    """Every model repo in the zoo folder (default: the package's), sorted by repo id."""
    models = []
    for config in sorted((zoo_dir or repos.ZOO_HUB_DIR).glob("*/*/config.json")):
        folder = config.parent
        models.append(_describe(f"{folder.parent.name}/{folder.name}", folder))
    return models


def _read(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _describe(repo_id: str, folder: Path) -> ZooModel:
    summary = _read(folder / TRAINING_SUMMARY)
    overall = _read(folder / EVAL_INFO).get("overall", {})
    success = overall.get("pc_success") if _judged_by_success(summary.get("task")) else None
    return ZooModel(
        repo_id=repo_id,
        folder=folder,
        task=summary.get("task"),
        method=summary.get("method"),
        env_steps=summary.get("env_steps"),
        seed=summary.get("seed"),
        success=None if success is None else float(success),
        mean_return=overall.get("avg_sum_reward"),
        n_episodes=overall.get("n_episodes"),
    )


def _judged_by_success(task: str | None) -> bool:
    from lerobot_drail.tasks.registry import UnknownTaskError, get_task

    if task is None:
        return True
    try:
        return get_task(task).success_metric
    except UnknownTaskError:
        return True


def snapshot_revision(folder: Path) -> str:
    """A 40-hex-digit revision for the Hugging Face cache: the SHA-1 of the folder's files
    (relative paths and bytes), so the same files always get the same snapshot."""
    digest = hashlib.sha1()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode() + b"\0")
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def install_into_hf_cache(source: Path, repo_id: str, cache_dir: str | Path | None = None) -> Path:
    """Place the repo folder `source` in the Hugging Face cache as the `main` revision of the
    model repo `repo_id` (`<cache>/models--<owner>--<name>/snapshots/<revision>/`, with
    `refs/main` naming it), so that `hf_hub_download` and `snapshot_download` find it offline.
    Returns the snapshot folder."""
    from huggingface_hub import constants

    cache = Path(cache_dir or constants.HF_HUB_CACHE).expanduser()
    owner, name = repo_id.split("/")
    repo_folder = cache / f"models--{owner}--{name}"
    revision = snapshot_revision(source)
    snapshot = repo_folder / "snapshots" / revision
    if not snapshot.is_dir():
        snapshot.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{revision}.tmp-", dir=snapshot.parent))
        try:
            shutil.copytree(source, staging, dirs_exist_ok=True)
            os.rename(staging, snapshot)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    refs = repo_folder / "refs"
    refs.mkdir(exist_ok=True)
    tmp = refs / ".main.tmp"
    tmp.write_text(revision)
    os.replace(tmp, refs / "main")
    return snapshot


def install(
    hub_dir: str | Path | None = None,
    hf_cache: bool = True,
    cache_dir: str | Path | None = None,
    zoo_dir: Path | None = None,
) -> list[tuple[ZooModel, Path, Path | None]]:
    """Copy every zoo model into the local hub (and, with `hf_cache`, the Hugging Face cache).
    Returns (model, local hub folder, cache snapshot or None) per model."""
    from lerobot_drail.io.repos import local_repo_dir
    from lerobot_drail.publishing.hub import copy_published_repo

    installed = []
    for model in zoo_models(zoo_dir):
        target = local_repo_dir(model.repo_id, hub_dir)
        copy_published_repo(model.folder, target)
        snapshot = install_into_hf_cache(model.folder, model.repo_id, cache_dir) if hf_cache else None
        installed.append((model, target, snapshot))
    return installed
