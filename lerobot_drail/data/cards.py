"""Dataset cards: the README.md templates of `datasets_cards/` (shipped with the package,
`lerobot_drail.io.package_files`) and the values that fill their `{placeholders}` (task facts,
recording settings, recorded counts), and the recording command read back from a dataset's card
(`card_command`, `command_options`)."""

from __future__ import annotations

import json
import shlex
import string
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

from lerobot_drail.io.package_files import cards_dir

if TYPE_CHECKING:
    from lerobot_drail.data.writer import Episode
    from lerobot_drail.tasks.registry import TaskSpec


DYNAMIC_CARD_KEYS = {
    "n_episodes",
    "n_frames",
    "attempts",
    "expert_success_rate",
    "expert_success_percent",
    "mean_episode_length",
    "episode_returns",
    "date",
}


def recorded_counts(kept: list[Episode], attempts: int) -> dict[str, Any]:
    """The `DYNAMIC_CARD_KEYS` of a recorded dataset: its kept episodes out of `attempts`."""
    n_frames = sum(len(ep) for ep in kept)
    success_rate = len(kept) / attempts
    return {
        "n_episodes": len(kept),
        "n_frames": n_frames,
        "attempts": attempts,
        "expert_success_rate": f"{success_rate:.3f}",
        "expert_success_percent": f"{100 * success_rate:.1f}",
        "mean_episode_length": f"{n_frames / len(kept):.1f}",
        "episode_returns": ", ".join(f"{float(ep.rewards.sum()):.1f}" for ep in kept),
        "date": datetime.now(UTC).date().isoformat(),
    }


FALLBACK_CARD = """---
license: apache-2.0
task_categories:
- robotics
tags:
- LeRobot
- drail
- imitation-learning
---

# {repo_id}

Scripted-expert demonstrations for the `{task}` task of `lerobot_drail`
({description}), recorded with LeRobot {lerobot_version} on {date}.

- Episodes: {n_episodes} successful of {attempts} attempts (expert success rate {expert_success_rate})
- Frames: {n_frames} at {fps} fps; horizon {horizon}
- `observation.state` ({obs_dim}): {obs_names}
- `action` ({action_dim}): {action_names}

Regenerate with:

```bash
{command}
```
"""


def card_template(task: TaskSpec) -> str:
    """The card template of `task`'s recorded datasets (`FALLBACK_CARD` when it names none)."""
    if task.dataset_card is None:
        return FALLBACK_CARD
    path = cards_dir() / task.dataset_card
    if not path.is_file():
        raise FileNotFoundError(
            f"dataset card template {path} for task {task.name!r} is missing (the package ships datasets_cards/ "
            "in lerobot_drail/package_data/; a source checkout reads the repository's datasets_cards/)"
        )
    return path.read_text()


def fill_card(template: str, values: dict[str, Any], task: TaskSpec) -> str:
    """`template` (a datasets_cards/ file) with its placeholders filled from `values`."""
    check_placeholders(template, set(values), task)
    return template.format_map(values)


def check_placeholders(template: str, known: set[str], task: TaskSpec) -> None:
    """Raises ValueError when `template` uses a placeholder outside `known`."""
    fields = {
        name.split(".")[0].split("[")[0] for _, name, _, _ in string.Formatter().parse(template) if name
    }
    unknown = sorted(fields - known)
    if unknown:
        raise ValueError(
            f"dataset card template for task {task.name!r} uses unknown placeholders {unknown}; "
            f"known: {sorted(known)}"
        )


def task_card_values(task: TaskSpec, repo_id: str) -> dict[str, Any]:
    """The card placeholders every dataset of `task` shares, recorded or converted."""
    return {
        "repo_id": repo_id,
        "task": task.name,
        "description": task.description,
        "gym_id": task.gym_id,
        "robot_type": task.robot_type,
        "fps": task.fps,
        "horizon": task.horizon,
        "obs_dim": task.obs_dim,
        "action_dim": task.action_dim,
        "obs_names": ", ".join(task.obs_names),
        "action_names": ", ".join(task.action_names),
    }


def recorded_card_values(
    task: TaskSpec,
    env: Any,
    expert: Any,
    repo_id: str,
    n_episodes: int,
    seed: int,
    env_options: dict[str, Any],
    expert_kwargs: dict | None,
    n_transitions: int | None = None,
) -> dict[str, Any]:
    """The card values of a recording fixed before its first episode (settings, task facts,
    the command that records it again)."""
    from importlib.metadata import version

    start_cells = getattr(env.unwrapped, "start_cells", None)
    goal_cells = getattr(env.unwrapped, "goal_cells", None)
    action_noise = getattr(expert, "action_noise", (expert_kwargs or {}).get("action_noise"))
    command = [
        f"lerobot-drail-convert --task={task.name}",
        f"--repo_id={repo_id}",
        f"--n_episodes={n_episodes}" if n_transitions is None else f"--n_transitions={n_transitions}",
        f"--seed={seed}",
    ]
    if "coverage" in env_options:
        command.append(f"--coverage={env_options['coverage']}")
    if "noise" in env_options:
        command.append(f"--noise={env_options['noise']}")
    if action_noise is not None:
        command.append(f"--action_noise={action_noise}")
    if task.demo_min_return is not None:
        command.append(f"--min_return={task.demo_min_return:g}")
    return {
        **task_card_values(task, repo_id),
        "seed": seed,
        "options": ", ".join(f"{k}={v}" for k, v in env_options.items()) or "none",
        "coverage": env_options.get("coverage", "n/a"),
        "noise": env_options.get("noise", "n/a"),
        "start_cells": _cell_list(start_cells),
        "goal_cells": _cell_list(goal_cells),
        "n_coverage_cells": len(start_cells) if start_cells is not None else "n/a",
        "demo_length_bounds": (
            "{} < length < {}".format(*task.demo_length_bounds) if task.demo_length_bounds else "n/a"
        ),
        "action_noise": action_noise if action_noise is not None else "n/a",
        "expert_summary": getattr(expert, "summary", "n/a"),
        "demo_min_return": f"{task.demo_min_return:g}" if task.demo_min_return is not None else "n/a",
        "command": " ".join(command),
        "lerobot_version": version("lerobot"),
        "codebase_version": CODEBASE_VERSION,
    }


def _cell_list(cells: list[tuple[int, int]] | None) -> str:
    return ", ".join(f"({i}, {j})" for i, j in sorted(cells)) if cells is not None else "n/a"


CONVERT_COMMAND = "lerobot-drail-convert"


def card_command(root: Path) -> str | None:
    """The command that recorded or converted the dataset at `root`, as its card (README.md)
    states it (`{command}` in every template); None without a card or such a line."""
    try:
        text = (Path(root) / "README.md").read_text()
    except (OSError, UnicodeDecodeError):
        return None
    for line in text.splitlines():
        if line.startswith(CONVERT_COMMAND + " "):
            return line.strip()
    return None


def command_options(command: str) -> dict[str, Any]:
    """The `--name=value` options of a `card_command`, values as JSON where they parse as JSON
    (numbers, booleans), else as strings."""
    try:
        words = shlex.split(command)
    except ValueError:  # an unbalanced quote
        words = command.split()
    options: dict[str, Any] = {}
    for word in words[1:]:
        name, sep, value = word.removeprefix("--").partition("=")
        if not sep:
            continue
        try:
            options[name] = json.loads(value)
        except ValueError:
            options[name] = value
    return options
