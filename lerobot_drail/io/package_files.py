"""The folders the package ships besides its code: `configs/` (run and sweep configs, which the
commands' `--config=<name>` names without a path) and `datasets_cards/` (dataset card templates).

The repository's top-level `configs/` and `datasets_cards/` are the source of truth; a built
wheel carries them as package data in `lerobot_drail/package_data/` (pyproject.toml maps the
folders there). At run time the installed copy is used when it is there, else the repository's
folder (a source checkout, or an editable install, whose package folder is the repository's).

A config's name is its path under `configs/` without `.yaml`: `maze/drail` is
`configs/maze/drail.yaml`, `sweeps/main` is `configs/sweeps/main.yaml`.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # lerobot_drail/
PACKAGE_DATA = PACKAGE_DIR / "package_data"
CONFIGS = "configs"
CARDS = "datasets_cards"
SWEEPS = "sweeps"  # the sweep configs' folder under configs/
CONFIG_SUFFIX = ".yaml"


class UnknownConfigError(ValueError):
    """A `--config=<name>` that names no packaged config."""


def shipped_folder(name: str) -> Path:
    """The installed copy of the top-level folder `name` (`lerobot_drail/package_data/<name>`),
    else the repository's `<name>/` next to the package."""
    installed = PACKAGE_DATA / name
    return installed if installed.is_dir() else PACKAGE_DIR.parent / name


def configs_dir() -> Path:
    """The run and sweep configs (`configs/`)."""
    return shipped_folder(CONFIGS)


def cards_dir() -> Path:
    """The dataset card templates (`datasets_cards/`)."""
    return shipped_folder(CARDS)


def config_names(sweeps: bool = False) -> list[str]:
    """The names of the run configs (`maze/drail`, ...) or, with `sweeps`, of the sweep configs
    (`sweeps/main`, ...), sorted."""
    root = configs_dir()
    names = (path.relative_to(root).with_suffix("").as_posix() for path in root.rglob(f"*{CONFIG_SUFFIX}"))
    return sorted(name for name in names if (name.split("/")[0] == SWEEPS) == sweeps)


def config_path(name: str, sweeps: bool = False) -> Path:
    """The file of the packaged config `name` (`maze/drail` or `maze/drail.yaml`; with `sweeps`
    a sweep config, `sweeps/main`). Raises `UnknownConfigError` listing the available names."""
    stem = name.removesuffix(CONFIG_SUFFIX).strip("/")
    names = config_names(sweeps)
    if stem not in names:
        kind = "sweep config" if sweeps else "config"
        raise UnknownConfigError(
            f"unknown {kind} {name!r} (--config names a file of {configs_dir()} without .yaml); "
            f"available: {', '.join(names) or '(none)'}"
        )
    return configs_dir() / f"{stem}{CONFIG_SUFFIX}"


def config_name(path: str | Path) -> str | None:
    """The name of a packaged config given by its absolute path, None for any other path (a
    relative path stays as it was typed)."""
    path = Path(path)
    if not path.is_absolute() or path.suffix != CONFIG_SUFFIX:
        return None
    try:
        return path.resolve().relative_to(configs_dir().resolve()).with_suffix("").as_posix()
    except ValueError:
        return None


def with_config_names(args: list[str]) -> list[str]:
    """Command-line `args` with each `--config_path=<a packaged config's absolute path>` written
    back as `--config=<name>` (what the user typed, and what works on another installation)."""
    prefix = "--config_path="
    out = []
    for arg in args:
        name = config_name(arg.removeprefix(prefix)) if arg.startswith(prefix) else None
        out.append(arg if name is None else f"--config={name}")
    return out
