"""Tasks from other installed packages, found through the entry-point group `lerobot_drail.tasks`.

A package registers its tasks by naming them in its `pyproject.toml`:

    [project.entry-points."lerobot_drail.tasks"]
    reach = "my_package.task:TASK"

The entry point loads to a `TaskSpec` (its env with the success rule in `info["is_success"]`,
its options, horizon, scripted expert if any), an iterable of them, or a callable with no
arguments returning either (or registering its tasks itself and returning None). Importing
`lerobot_drail.tasks` loads every entry point of the group once, after the built-in tasks, so
every command (convert, train, eval, push, sweep) and LeRobot's own tools (a task with
`lerobot_env=True` also gets its `--env.type`) find them with no flag, as LeRobot finds the
`lerobot_policy_*` packages. A plugin that fails to load, or whose task name is taken, is
skipped with a warning naming it; the other tasks are unaffected. The user's guide is
docs/your-own-task.md; a minimal package is examples/lerobot_drail_example_task/.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from importlib.metadata import EntryPoint, entry_points

from lerobot_drail.tasks.registry import TaskSpec, register_task, task_names

ENTRY_POINT_GROUP = "lerobot_drail.tasks"

logger = logging.getLogger(__name__)

# Task name -> where it came from ("<distribution> (<entry point value>)").
PLUGIN_TASKS: dict[str, str] = {}


def _origin(entry_point: EntryPoint) -> str:
    dist = getattr(entry_point, "dist", None)
    name = getattr(dist, "name", None) or "an installed package"
    return f"{name} ({entry_point.name} = {entry_point.value})"


def _specs(loaded: object) -> list[TaskSpec]:
    """The `TaskSpec`s an entry point's object stands for (see the module doc)."""
    if isinstance(loaded, TaskSpec):
        return [loaded]
    if callable(loaded):
        loaded = loaded()
        if loaded is None:
            return []
        if isinstance(loaded, TaskSpec):
            return [loaded]
    if isinstance(loaded, Iterable) and not isinstance(loaded, str | bytes):
        specs = list(loaded)
        if all(isinstance(spec, TaskSpec) for spec in specs):
            return specs
    raise TypeError(
        f"it loads a {type(loaded).__name__}, not a TaskSpec, a list of them or a function returning one"
    )


def load_task_plugins(group: str = ENTRY_POINT_GROUP) -> list[str]:
    """Registers the tasks of every entry point of `group`; returns the names registered."""
    registered: list[str] = []
    for entry_point in sorted(entry_points(group=group), key=lambda ep: ep.name):
        origin = _origin(entry_point)
        before = set(task_names())
        try:
            specs = _specs(entry_point.load())
        except Exception as e:  # noqa: BLE001  (a broken plugin must not break the package)
            logger.warning(
                "skipped the task plugin %s: %s", origin, " ".join(f"{type(e).__name__}: {e}".split())
            )
            continue
        for spec in specs:
            try:
                register_task(spec)
            except ValueError:
                logger.warning(
                    "skipped task %r of the plugin %s: a task of that name exists", spec.name, origin
                )
                continue
        # Tasks the plugin registered itself (a callable returning None) count as its own too.
        for name in sorted(set(task_names()) - before):
            PLUGIN_TASKS[name] = origin
            registered.append(name)
    return registered
