"""A sweep: grids of `lerobot-drail-train` runs (tasks x methods x seeds x one study axis),
each in its own run folder `<sweep>/<task>/<method>/<axis>=<value>/seed<k>` (no axis level
without an axis), and the state of each run folder (finished, resumable, new)."""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import yaml

from lerobot_drail.runs import checkpoint as ckpt


@dataclass
class AxisSettings:
    """The study axis: one training field (or env option) set to each of `values` in turn.

    `field` is a dotted `lerobot-drail-train` field (`dataset.max_transitions`,
    `reward_model.learning_rate`) or `env_options.<name>` (merged into the config's options);
    with `scale: true` a value multiplies the config's own value (learning-rate multiples).
    `also` sets further fields from templates of `{value}` (e.g. a dataset recorded at that
    coverage); `convert` holds `lerobot-drail-convert` arguments (templates too) that record the
    dataset named by `also`'s `dataset.root` when that folder is missing.
    """

    name: str | None = None  # the folder / report label; default: the field's last part
    field: str | None = None
    values: list[float] = dataclasses.field(default_factory=list)
    task_values: dict[str, list[float]] = dataclasses.field(
        default_factory=dict
    )  # per task, instead of values
    scale: bool = False
    also: dict[str, str] = dataclasses.field(default_factory=dict)
    convert: list[str] = dataclasses.field(default_factory=list)

    def check(self) -> None:
        """Fill the default name; ValueError for an inconsistent axis (checked by SweepConfig,
        whose error draccus reports in one line)."""
        if self.field is None and not self.also:
            raise ValueError("axis needs a field (or `also` templates)")
        if self.name is None:
            if self.field is None:
                raise ValueError("axis needs a name when it has no field")
            self.name = self.field.split(".")[-1]
        if not self.values and not self.task_values:
            raise ValueError(f"axis {self.name} has no values")
        if self.scale and (self.field is None or self.field.startswith("env_options.")):
            raise ValueError("axis.scale needs a config field (not an env option)")
        if self.convert and "dataset.root" not in self.also:
            raise ValueError("axis.convert needs axis.also to set dataset.root")

    def values_for(self, task: str) -> list[float]:
        return list(self.task_values.get(task, self.values))


@dataclass
class GridSettings:
    """tasks x methods x seeds (x the axis values); `overrides` go to each of its runs."""

    tasks: list[str] = dataclasses.field(default_factory=list)
    methods: list[str] = dataclasses.field(default_factory=list)
    seeds: list[int] = dataclasses.field(default_factory=list)
    axis: AxisSettings | None = None
    overrides: list[str] = dataclasses.field(default_factory=list)


@dataclass
class SweepConfig:
    """`lerobot-drail-sweep`: every run of `grids`, on Ray, resumable."""

    grids: list[GridSettings] = dataclasses.field(default_factory=list)
    output_dir: str | None = None  # default: outputs/sweeps/<config file stem>
    seeds: list[int] | None = None  # replaces every grid's seeds
    # `lerobot-drail-train` arguments for every run; online (PPO) and offline runs get theirs too.
    overrides: list[str] = dataclasses.field(default_factory=list)
    online_overrides: list[str] = dataclasses.field(default_factory=list)
    offline_overrides: list[str] = dataclasses.field(default_factory=list)
    # Relative to the working folder; a `configs/...` file absent there is the installed
    # package's (`lerobot_drail.io.package_files`).
    config_template: str = "configs/{task}/{method}.yaml"
    address: str | None = None  # a Ray cluster (else $RAY_ADDRESS, else an embedded local Ray)
    max_concurrent: int | None = None  # runs at once (default: the CPUs Ray sees / cpus_per_run)
    cpus_per_run: float = 1.0
    # Times a run lost with its node or Ray worker is submitted again (resuming from its last
    # checkpoint) within the sweep; a trainer's own failure is never retried.
    max_node_retries: int = 3
    dry_run: bool = False  # list the runs and their state, launch nothing

    def __post_init__(self) -> None:
        if self.cpus_per_run <= 0:
            raise ValueError(f"cpus_per_run must be positive, got {self.cpus_per_run}")
        if self.max_node_retries < 0:
            raise ValueError(f"max_node_retries must be 0 or more, got {self.max_node_retries}")
        if self.max_concurrent is not None and self.max_concurrent <= 0:
            raise ValueError(f"max_concurrent must be positive, got {self.max_concurrent}")
        for i, grid in enumerate(self.grids):
            seeds = self.seeds if self.seeds is not None else grid.seeds
            if not grid.tasks or not grid.methods or not seeds:
                raise ValueError(f"grid {i} is empty: it needs tasks, methods and seeds")
            if grid.axis is not None:
                grid.axis.check()
        if not self.grids:
            raise ValueError("the sweep has no grids (an empty grid)")


class RunState(Enum):
    FINISHED = "finished"  # the final evaluation is in its last checkpoint
    RESUMABLE = "resumable"  # unfinished, with a checkpoint
    NEW = "new"  # no folder, or one without a checkpoint (restarted cleanly)


def final_eval_info(run_dir: Path) -> dict[str, Any] | None:
    """The final evaluation (LeRobot's eval_info.json) of a finished run, else None.

    The trainer writes it into the final checkpoint as its very last step."""
    last = ckpt.last_checkpoint(run_dir)
    path = last / ckpt.EVAL_INFO if last is not None else None
    return json.loads(path.read_text()) if path is not None and path.is_file() else None


def run_state(run_dir: Path) -> RunState:
    if final_eval_info(run_dir) is not None:
        return RunState.FINISHED
    return RunState.RESUMABLE if ckpt.last_checkpoint(run_dir) is not None else RunState.NEW


def run_progress(run_dir: Path) -> str | None:
    """Where a run stands, from its last checkpoint (None before its first): the env steps
    done of its budget (epochs for an offline run) and its latest evaluation, e.g.
    `15.74M of 25M env steps, last evaluation 83.0 % at 14.99M`."""
    last = ckpt.last_checkpoint(run_dir)
    if last is None:
        return None
    pretrained = last / ckpt.PRETRAINED_MODEL_DIR
    summary = ckpt.read_training_summary(pretrained)
    try:
        config = json.loads((pretrained / ckpt.TRAIN_CONFIG_NAME).read_text())
    except (OSError, ValueError):
        config = {}
    offline = not summary.get("env_steps") and "epochs" in summary
    done, budget, unit = (
        (summary["epochs"], config.get("epochs"), "epochs")
        if offline
        else (_millions(summary.get("env_steps")), config.get("total_env_steps"), "env steps")
    )
    if budget is not None:
        done = f"{done} of {budget if offline else _millions(budget)}"
    done = f"{done} {unit}"
    last_eval = summary.get("last_eval")
    if not isinstance(last_eval, dict):
        return f"{done}, not evaluated yet"
    if offline:
        per_epoch = summary.get("steps", 0) / summary["epochs"] if summary["epochs"] else 0
        when = f"epoch {round(last_eval.get('step', 0) / per_epoch)}" if per_epoch else "step ?"
    else:
        when = _millions(last_eval.get("env_steps"))
    return f"{done}, last evaluation {_eval_figure(last_eval, summary.get('task'))} at {when}"


def _millions(env_steps: Any) -> str:
    """15740928 -> 15.74M, 25000000 -> 25M; under a million in full (65,536)."""
    if not isinstance(env_steps, int | float):
        return "?"
    if env_steps < 1_000_000:
        return f"{int(env_steps):,}"
    return f"{env_steps / 1e6:.2f}".rstrip("0").rstrip(".") + "M"


def task_metric(task: str) -> str:
    """`success` for tasks with a success signal, else `return` (Walker, CarRacing)."""
    from lerobot_drail.tasks import get_task

    try:
        return "success" if get_task(task).success_metric else "return"
    except Exception:
        return "success"


def _eval_figure(last_eval: dict[str, Any], task: Any) -> str:
    """The success rate, or the return of a task judged by its return."""
    success_metric = not isinstance(task, str) or task_metric(task) == "success"
    value = last_eval.get("pc_success" if success_metric else "avg_sum_reward")
    if not isinstance(value, int | float):
        return "?"
    return f"{value:.1f} %" if success_metric else f"return {value:.1f}"


def format_value(value: float) -> str:
    """An axis value as it appears in folder names and arguments (2000.0 -> 2000, 0.25 -> 0.25)."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def config_value(config: dict[str, Any], dotted: str) -> Any:
    node: Any = config
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ValueError(f"{dotted} is not set in the run config, so it cannot be scaled")
        node = node[part]
    return node


@dataclass
class Run:
    """One training run of the sweep."""

    task: str
    method: str
    seed: int
    folder: Path
    config_path: Path
    args: list[str]  # the train arguments besides --output_dir / --resume
    axis: str | None = None
    value: float | None = None
    convert: list[str] | None = None  # lerobot-drail-convert arguments of its dataset, if any
    dataset_root: Path | None = None

    @property
    def name(self) -> str:
        axis = f" {self.axis}={format_value(self.value)}" if self.axis is not None else ""
        return f"{self.task}/{self.method}{axis} seed {self.seed}"

    def command(self, state: RunState) -> list[str]:
        """The `lerobot-drail-train` command line that starts or resumes this run."""
        cmd = [sys.executable, "-m", "lerobot_drail.scripts.train", f"--config_path={self.config_path}"]
        cmd += [*self.args, f"--output_dir={self.folder}", "--progress=false"]
        return cmd + (["--resume=true"] if state is RunState.RESUMABLE else [])


def check_field(config: dict[str, Any], dotted: str) -> None:
    """Raise ValueError unless `dotted` names a `lerobot-drail-train` field of this run config
    (`env_options.<name>` is always accepted: options are checked by the task)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.rewards import RewardModelConfig

    from lerobot_drail.training.config import TrainConfig

    head, _, rest = dotted.partition(".")
    if head == "env_options" and rest:
        return
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    if head not in fields:
        raise ValueError(f"axis field {dotted}: TrainConfig has no field {head}")
    if not rest:
        return
    section = config.get(head, {}) if isinstance(config.get(head, {}), dict) else {}
    if head in ("policy", "reward_model"):
        registry = PreTrainedConfig if head == "policy" else RewardModelConfig
        if head == "reward_model" and config.get("reward_model", "absent") is None:
            raise ValueError(f"axis field {dotted}: this run config has no reward model")
        cls = registry.get_choice_class(section.get("type", "ppo" if head == "policy" else "drail"))
    else:
        cls = type(fields[head].default_factory())  # type: ignore[misc]
    name = rest.split(".")[0]
    if not dataclasses.is_dataclass(cls) or name not in {f.name for f in dataclasses.fields(cls)}:
        raise ValueError(f"axis field {dotted}: {head} ({cls.__name__}) has no field {name}")


def _axis_args(axis: AxisSettings, config: dict[str, Any], value: float) -> tuple[list[str], dict[str, str]]:
    """The train arguments that put the run at `value`, and the `also` fields it sets."""
    if axis.field is not None:
        check_field(config, axis.field)
    text = format_value(value)
    also = {k: v.format(value=text) for k, v in axis.also.items()}
    args = [f"--{k}={v}" for k, v in also.items()]
    if axis.field is None:
        return args, also
    if axis.field.startswith("env_options."):
        options = dict(config.get("env_options") or {})
        options[axis.field.split(".", 1)[1]] = value
        return [*args, f"--env_options={json.dumps(options)}"], also
    if axis.scale:
        base = config_value(config, axis.field)
        return [*args, f"--{axis.field}={float(base) * value!r}"], also
    return [*args, f"--{axis.field}={text}"], also


def find_config(root: Path, relative: str) -> Path:
    """`root / relative`, or where that is no file and `relative` is under `configs/`, the file
    the package ships there (`root / relative` again when neither exists)."""
    from lerobot_drail.io.package_files import CONFIGS, configs_dir

    path = root / relative
    parts = Path(relative).parts
    if not path.is_file() and len(parts) > 1 and parts[0] == CONFIGS:
        shipped = configs_dir().joinpath(*parts[1:])
        if shipped.is_file():
            return shipped
    return path


def expand(cfg: SweepConfig, sweep_dir: Path, root: Path = Path(".")) -> list[Run]:
    """Every run of the sweep, grid by grid, seed-major (each setting gets a seed before any gets
    a second). Config paths are relative to `root` (`find_config`)."""
    runs: list[Run] = []
    for grid in cfg.grids:
        seeds = cfg.seeds if cfg.seeds is not None else grid.seeds
        settings = []
        for task in grid.tasks:
            for method in grid.methods:
                config_path = find_config(root, cfg.config_template.format(task=task, method=method))
                if not config_path.is_file():
                    raise FileNotFoundError(f"no config {config_path} for task {task}, method {method}")
                config = yaml.safe_load(config_path.read_text()) or {}
                online = (
                    config.get("reward_model", "absent") is not None
                    or config.get("policy", {}).get("type") == "ppo"
                )
                base = [*cfg.overrides, *(cfg.online_overrides if online else cfg.offline_overrides)]
                base += grid.overrides
                values = grid.axis.values_for(task) if grid.axis is not None else [None]
                for value in values:
                    folder = sweep_dir / task / method
                    args, also, convert = list(base), {}, None
                    if grid.axis is not None and value is not None:
                        folder = folder / f"{grid.axis.name}={format_value(value)}"
                        axis_args, also = _axis_args(grid.axis, config, value)
                        args += axis_args
                        if grid.axis.convert:
                            text = format_value(value)
                            convert = [a.format(value=text) for a in grid.axis.convert]
                    settings.append((task, method, config_path, args, value, folder, also, convert))
        for seed in seeds:
            for task, method, config_path, args, value, folder, also, convert in settings:
                root_text = also.get("dataset.root")
                runs.append(
                    Run(
                        task=task,
                        method=method,
                        seed=seed,
                        folder=folder / f"seed{seed}",
                        config_path=config_path,
                        args=[*args, f"--seed={seed}"],
                        axis=grid.axis.name if grid.axis is not None else None,
                        value=value,
                        convert=convert,
                        dataset_root=Path(root_text) if root_text else None,
                    )
                )
    folders = [r.folder for r in runs]
    if len(set(folders)) != len(folders):
        raise ValueError("two runs of the sweep share a run folder (the same grid point twice)")
    return runs
