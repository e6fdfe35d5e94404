"""Where published repos live, and how a policy or dataset reference resolves to a folder.

The local hub is a folder (default `~/.cache/lerobot_drail/hub`, or `$LEROBOT_DRAIL_HUB`) in
which the model repo `user/name` lives at `<hub>/user/name/` and the dataset repo `user/name`
at `<hub>/datasets/user/name/`. A policy reference is a folder, a local-hub repo id or a
Hugging Face Hub repo id (`resolve_pretrained`); a dataset reference is a folder or a repo id
in `$HF_LEROBOT_HOME` (`resolve_dataset_root`). The model zoo shipped with the package
(`lerobot_drail.publishing.zoo`) is a local hub folder too, `ZOO_HUB_DIR`, consulted after the
user's own (`zoo_repo_dir`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from lerobot_drail.io.files import dangling_link_error, one_line

HUB_ENV_VAR = "LEROBOT_DRAIL_HUB"
DEFAULT_HUB_DIR = Path("~/.cache/lerobot_drail/hub")
DATASETS_DIR = "datasets"  # dataset repos of the local hub live under <hub>/datasets/
# The zoo's local hub folder (its listing and installation: lerobot_drail.publishing.zoo).
ZOO_HUB_DIR = Path(__file__).resolve().parents[1] / "publishing" / "zoo"
_REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*/[A-Za-z0-9][A-Za-z0-9_.-]*$")
# Owners that name a hub's own namespaces: on the local hub `datasets/x` would be the folder of
# every dataset repo of owner x, on the Hugging Face Hub these prefixes select a repo type.
RESERVED_OWNERS = ("datasets", "models", "spaces")


class PretrainedNotFoundError(FileNotFoundError):
    """A policy reference is neither a folder, a local-hub repo nor a reachable Hub repo."""


def local_hub_dir(hub_dir: str | Path | None = None) -> Path:
    """`hub_dir`, else `$LEROBOT_DRAIL_HUB`, else `~/.cache/lerobot_drail/hub`."""
    return Path(hub_dir or os.environ.get(HUB_ENV_VAR) or DEFAULT_HUB_DIR).expanduser()


def validate_repo_id(repo_id: str) -> str:
    """`repo_id` if it is a `user/name` that resolves to its own folder and nothing else."""
    if not looks_like_repo_id(repo_id):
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


def looks_like_repo_id(ref: str) -> bool:
    """Whether `ref` has the form `user/name` (no `..`)."""
    return bool(_REPO_ID.match(ref)) and ".." not in ref


def local_repo_dir(repo_id: str, hub_dir: str | Path | None = None) -> Path:
    """Folder of the model repo `repo_id` in the local hub."""
    return local_hub_dir(hub_dir) / validate_repo_id(repo_id)


def local_dataset_dir(repo_id: str, hub_dir: str | Path | None = None) -> Path:
    """Folder of the dataset repo `repo_id` in the local hub."""
    return local_hub_dir(hub_dir) / DATASETS_DIR / validate_repo_id(repo_id)


def zoo_repo_dir(repo_id: str, zoo_dir: Path | None = None) -> Path | None:
    """The zoo folder of `repo_id`, or None when the zoo has no such model."""
    folder = (zoo_dir or ZOO_HUB_DIR) / repo_id
    return folder if (folder / "config.json").is_file() else None


def resolve_pretrained(path_or_id: str | Path, hub_dir: str | Path | None = None) -> Path:
    """An existing folder -> itself; a repo in the local hub -> its folder; a model of the
    package's zoo (`lerobot_drail.publishing.zoo`) -> its folder in place; else a Hugging Face Hub download
    (snapshot_download). Raises PretrainedNotFoundError when none works."""
    path = Path(path_or_id).expanduser()
    if path.is_dir():
        return path
    if path.is_symlink():  # a `last` link to a missing checkpoint
        raise dangling_link_error(path)
    ref = str(path_or_id)
    hub = local_hub_dir(hub_dir)
    if path.exists():
        raise NotADirectoryError(f"{ref} is a file, not a checkpoint folder")
    if not looks_like_repo_id(ref):
        raise PretrainedNotFoundError(f"{ref} does not exist (and is not a 'user/name' repo id)")
    local = hub / ref
    if local.is_dir():
        return local
    if (shipped := zoo_repo_dir(ref)) is not None:
        return shipped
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
            f"the Hugging Face Hub could not be reached: {one_line(e)}"
        ) from e


def resolve_dataset_root(ref: str | Path) -> Path:
    """A dataset folder, or a repo id looked up in `$HF_LEROBOT_HOME` (where lerobot-drail-convert
    writes by default)."""
    path = Path(ref).expanduser()
    if path.is_dir():
        return path
    if path.exists():
        raise NotADirectoryError(f"dataset {ref} is a file, not a dataset folder")
    if looks_like_repo_id(str(ref)):
        from lerobot.utils.constants import HF_LEROBOT_HOME

        candidate = default_dataset_root(str(ref))
        if candidate.is_dir():
            return candidate
        raise FileNotFoundError(f"dataset {ref} is neither a folder nor a dataset in {HF_LEROBOT_HOME}")
    raise FileNotFoundError(f"dataset {ref} does not exist")


def default_dataset_root(repo_id: str) -> Path:
    """Where LeRobot looks for a dataset by repo id (`$HF_LEROBOT_HOME/<repo_id>`)."""
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / repo_id
