"""`lerobot-drail-convert`: record a task's scripted-expert demonstrations as a LeRobotDataset,
convert an original demonstration file (`--source=<file.pt>`) or a local Minari dataset
(`--source=minari:<id>`) into the same kind of dataset, or record a trained policy's episodes
(`--source=policy:<checkpoint or hub id>`).

Examples:

    lerobot-drail-convert --task=maze
    lerobot-drail-convert --task=maze --coverage=0.25 --repo_id=me/maze_expert_cov25 --overwrite=true
    lerobot-drail-convert --config_path=convert.yaml --n_episodes=50
    lerobot-drail-convert --task=maze --source=maze2d_100.pt       # -> lerobot_drail/maze_maze2d_100
    lerobot-drail-convert --task=maze --source=minari:D4RL/pointmaze/medium-v2   # a local Minari dataset
    lerobot-drail-convert --task=gym:PointMaze_UMaze-v3 --source=minari:<dataset>  # a gym: task
    lerobot-drail-convert --source=policy:outputs/train/hopper_ppo --n_episodes=10 --min_return=3000

The dataset goes to `--root` (default `$HF_LEROBOT_HOME/<repo_id>`, i.e.
`~/.cache/huggingface/lerobot/<repo_id>`, where `LeRobotDataset(repo_id)` and `lerobot-train
--dataset.repo_id=<repo_id>` find it without a root).
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import dataclasses
import json
import logging
import re
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lerobot.configs import parser

from lerobot_drail.io import locks
from lerobot_drail.io.repos import default_dataset_root
from lerobot_drail.scripts._cli import CommandError, cli_entry, import_task_modules
from lerobot_drail.tasks.registry import TaskSpec, get_task, task_names
from lerobot_drail.training.config import default_dataset_repo_id, task_slug

MINARI_PREFIX = "minari:"
POLICY_PREFIX = "policy:"
DEFAULT_TASK = "maze"


@dataclass
class ConvertConfig:
    """Options of `lerobot-drail-convert`."""

    # Task name (see lerobot_drail.tasks), or gym:<env id> for a registered gymnasium env; default
    # maze, or with --source=policy:... the task the policy was trained on.
    task: str | None = None
    # Dataset repo id; default lerobot_drail/<task>_expert.
    repo_id: str | None = None
    # Output folder; default $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None
    # Successful episodes to keep; default the task's (100 for maze).
    n_episodes: int | None = None
    # Transition budget instead of an episode count: whole episodes until it is reached, the
    # last cut at it; default the task's (671 for car_racing, the paper's dataset size).
    n_transitions: int | None = None
    # Episode k is reset with seed + k; the expert's noise is seeded with seed.
    seed: int = 0
    # Maze only: fraction of the 26 cells used as start/goal, in (0, 1]; default 0.5.
    coverage: float | None = None
    # Tasks with a noise level (Fetch, HandRotate: ratio r; AntReach: joint noise eps); default
    # the task's record_options.
    noise: float | None = None
    # Std of the expert's Gaussian action noise; default the expert's (0.5 for maze).
    action_noise: float | None = None
    # Return-judged tasks with a demonstration floor (Walker): keep only full-horizon episodes
    # whose return is above this; default the task's (5000 for walker, the paper's). With
    # --source=policy:... (any task): keep only episodes whose return is above this.
    min_return: float | None = None
    # With --source=policy:...: keep only episodes that reach the task's success at some step;
    # default true for tasks with a success metric, false for those judged by return.
    require_success: bool | None = None
    # With --source=policy:...: the device the policy runs on.
    device: str = "cpu"
    # With --source=policy:<repo id>: the local hub folder searched first (default
    # $LEROBOT_DRAIL_HUB or ~/.cache/lerobot_drail/hub), then the Hugging Face Hub.
    hub_dir: str | None = None
    # Task options, as the trainer's --env_options: levels such as '{noise: 0.5}', or for a
    # gym:<env id> task its time limit, frame skip, success key and env kwargs.
    env_options: dict[str, Any] = field(default_factory=dict)
    # Replace an existing dataset at root (only once the new one is complete).
    overwrite: bool = False
    # torch's intra-op threads while recording (a policy source's network, batch of one). 1, as
    # for training and evaluation: with more, each tiny op waits on threads that other processes
    # hold (results/torch_threads/).
    torch_threads: int = 1
    # Convert this original demonstration file (torch.save dict, see lerobot_drail.data.original),
    # or with `minari:<dataset id or folder>` a local Minari dataset (lerobot_drail.data.minari_source),
    # or with `policy:<checkpoint folder or hub repo id>` record a trained policy's episodes
    # (lerobot_drail.runs.demonstrator), instead of recording the scripted expert.
    source: str | None = None

    def is_policy_source(self) -> bool:
        return self.source is not None and self.source.startswith(POLICY_PREFIX)


def resolve_repo_id(cfg: ConvertConfig) -> str:
    if cfg.repo_id:
        return cfg.repo_id
    task = cfg.task or DEFAULT_TASK
    if cfg.is_policy_source():
        ref = cfg.source.removeprefix(POLICY_PREFIX).rstrip("/")
        path = Path(ref).expanduser()
        # A run folder's name, or a repo id's name (checkpoints/last, pretrained_model: the run's).
        parts = [p for p in (path.resolve().parts if path.exists() else Path(ref).parts) if p]
        while len(parts) > 1 and (parts[-1] in ("pretrained_model", "last") or parts[-2] == "checkpoints"):
            parts = parts[:-2] if parts[-2] == "checkpoints" else parts[:-1]
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", parts[-1] if parts else "").strip("._-") or "policy"
        return f"lerobot_drail/{task_slug(task)}_{stem}"
    if cfg.source and cfg.source.startswith(MINARI_PREFIX):
        ref = cfg.source.removeprefix(MINARI_PREFIX)
        name = Path(ref).name if Path(ref).expanduser().exists() else ref
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._-") or "minari"
        return f"lerobot_drail/{task_slug(task)}_{stem}"
    if cfg.source:
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(cfg.source).stem).strip("._-") or "original"
        return f"lerobot_drail/{task_slug(task)}_{stem}"
    return default_dataset_repo_id(task)


def resolve_root(cfg: ConvertConfig) -> Path:
    if cfg.root:
        return Path(cfg.root).expanduser()
    return default_dataset_root(resolve_repo_id(cfg))


def load_task(name: str, options: dict[str, Any] | None = None) -> TaskSpec:
    """Looks `name` up (with its task `options`) after importing the task modules (which
    register themselves)."""
    import_task_modules()
    return get_task(name, options)


def validate(cfg: ConvertConfig, task: TaskSpec) -> None:
    """Raises ValueError for option values that cannot work; nothing is written before this."""
    if cfg.torch_threads < 1:
        raise ValueError(f"--torch_threads must be >= 1, got {cfg.torch_threads}")
    task.check_options(cfg.env_options)
    if cfg.is_policy_source():
        given = [f"--{k}" for k in ("coverage", "noise", "action_noise") if getattr(cfg, k) is not None]
        if given:
            raise ValueError(
                f"{', '.join(given)} apply to recording the scripted expert; with --source=policy:... "
                "pass task levels in --env_options"
            )
        if cfg.require_success and not task.success_metric:
            raise ValueError(
                f"--require_success=true: task {task.name} has no success metric (it is judged by its return)"
            )
        _check_counts(cfg)
        return
    if cfg.require_success is not None:
        raise ValueError("--require_success applies to --source=policy:..., not to the scripted expert")
    if cfg.source is not None:
        given = [
            f"--{k}"
            for k in ("n_episodes", "n_transitions", "coverage", "noise", "action_noise", "min_return")
            if getattr(cfg, k, None) is not None
        ]
        if given:
            raise ValueError(f"{', '.join(given)} apply to recording the scripted expert, not to --source")
        return
    _check_counts(cfg)
    if cfg.coverage is not None:
        if "coverage" not in task.record_options:
            raise ValueError(f"--coverage applies to the maze task only, not to {task.name}")
        if not 0 < cfg.coverage <= 1:
            raise ValueError(f"--coverage must be in (0, 1], got {cfg.coverage}")
    if cfg.noise is not None:
        if "noise" not in task.record_options:
            with_noise = ", ".join(t for t in task_names() if "noise" in get_task(t).record_options)
            raise ValueError(
                f"--noise applies to the tasks with a noise level ({with_noise}), not to {task.name}"
            )
        task.make_env(noise=cfg.noise).close()  # the task validates its own level
    if cfg.min_return is not None and task.demo_min_return is None:
        raise ValueError(
            f"--min_return applies to return-judged tasks with a floor (walker), not to {task.name}"
        )
    if cfg.action_noise is not None and cfg.action_noise < 0:
        raise ValueError(f"--action_noise must be >= 0, got {cfg.action_noise}")
    if task.make_expert is None:
        raise ValueError(
            f"task {task.name} has no scripted expert; convert a dataset of it with "
            "--source=minari:<dataset> or --source=<file.pt>"
        )


def _check_counts(cfg: ConvertConfig) -> None:
    if cfg.n_episodes is not None and cfg.n_episodes <= 0:
        raise ValueError(f"--n_episodes must be positive, got {cfg.n_episodes}")
    if cfg.n_transitions is not None and cfg.n_transitions <= 0:
        raise ValueError(f"--n_transitions must be positive, got {cfg.n_transitions}")
    if cfg.n_episodes is not None and cfg.n_transitions is not None:
        raise ValueError("give either --n_episodes or --n_transitions, not both")


@parser.wrap()
def convert(cfg: ConvertConfig) -> None:
    """Records the dataset described by `cfg` and prints a short summary."""
    from lerobot_drail.blocks.nn import torch_threads

    demonstrator = None
    if cfg.is_policy_source():
        from lerobot_drail.runs.demonstrator import load_demonstrator

        import_task_modules()
        demonstrator, options = load_demonstrator(
            cfg.source, cfg.task, cfg.env_options, seed=cfg.seed, device=cfg.device, hub_dir=cfg.hub_dir
        )
        task, cfg.task = demonstrator.task, demonstrator.task.name
    else:
        cfg.task = cfg.task or DEFAULT_TASK
        task = load_task(cfg.task, cfg.env_options)
    validate(cfg, task)
    repo_id, root = resolve_repo_id(cfg), resolve_root(cfg)
    # One writer per dataset root; what an interrupted conversion left next to it goes first.
    with locks.exclusive(root, "dataset root"), torch_threads(cfg.torch_threads):
        locks.clean_leftovers(root)
        try:
            if demonstrator is not None:
                _record_policy(cfg, demonstrator, options, repo_id, root)
            else:
                _convert_into(cfg, task, repo_id, root)
        except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: the same exception type, with a message
            raise type(e)(
                f"the dataset at {root} is unchanged (written only once complete); run the same command again"
            ) from None


def _convert_into(cfg: ConvertConfig, task: TaskSpec, repo_id: str, root: Path) -> None:
    from lerobot_drail.data.record import ExpertFailedError, record_expert_dataset

    if root.exists() and not cfg.overwrite:
        raise FileExistsError(f"{root} already exists; pass --overwrite=true to replace it")
    if cfg.source is not None and cfg.source.startswith(MINARI_PREFIX):
        return _convert_minari(cfg, task, repo_id, root)
    if cfg.source is not None:
        return _convert_source(cfg, task, repo_id, root)
    options = dict(cfg.env_options)
    if cfg.coverage is not None:
        options["coverage"] = cfg.coverage
    if cfg.noise is not None:
        options["noise"] = cfg.noise
    expert_kwargs = {} if cfg.action_noise is None else {"action_noise": cfg.action_noise}
    if cfg.min_return is not None:
        task = dataclasses.replace(task, demo_min_return=cfg.min_return)
    # LeRobot logs a long warning at import when torchcodec cannot load; it only matters for videos.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    print(f"recording {task.name} expert demonstrations into {root} ...", flush=True)
    try:
        summary = record_expert_dataset(
            task,
            root,
            repo_id,
            n_episodes=cfg.n_episodes,
            n_transitions=cfg.n_transitions,
            seed=cfg.seed,
            options=options,
            expert_kwargs=expert_kwargs,
            overwrite=cfg.overwrite,
        )
    except ExpertFailedError as e:
        raise CommandError(str(e)) from e
    opts = ", ".join(f"{k}={v}" for k, v in summary.options.items()) or "defaults"
    if task.success_metric:
        success = f"  expert success rate: {summary.expert_success_rate:.3f} ({summary.attempts} attempts)\n"
    elif task.demo_min_return is not None:
        success = (
            f"  kept {summary.n_episodes} of {summary.attempts} episodes (full length, return above "
            f"{task.demo_min_return:g})\n"
        )
    else:
        success = "  (the task has no success: every episode is kept)\n"
    print(
        f"wrote {summary.root}\n"
        f"  repo_id: {summary.repo_id}  ({opts}, seed {summary.seed})\n"
        f"  episodes: {summary.n_episodes}  frames: {summary.n_frames}\n"
        f"{success}"
        f"load it with:\n"
        f"  from lerobot_drail.data.load import load_expert_transitions\n"
        f"  data = load_expert_transitions({str(summary.root)!r}"
        f"{'' if task.trims_demos_at_success else ', trim_at_success=False'})\n"
        f"  # or: LeRobotDataset({summary.repo_id!r}, root={str(summary.root)!r})"
    )


def _record_policy(
    cfg: ConvertConfig, demonstrator: Any, options: dict[str, Any], repo_id: str, root: Path
) -> None:
    from lerobot_drail.data.record import EpisodeFilter, ExpertFailedError, record_policy_dataset

    task = demonstrator.task
    if root.exists() and not cfg.overwrite:
        raise FileExistsError(f"{root} already exists; pass --overwrite=true to replace it")
    keep = EpisodeFilter(
        require_success=task.success_metric if cfg.require_success is None else cfg.require_success,
        min_return=cfg.min_return,
    )
    count = (
        f"--n_transitions={cfg.n_transitions}"
        if cfg.n_transitions is not None
        else f"--n_episodes={cfg.n_episodes or task.default_episodes}"
    )
    command = [
        f"lerobot-drail-convert --task={task.name}",
        f"--source={cfg.source}",
        f"--repo_id={repo_id}",
        count,
        f"--seed={cfg.seed}",
    ]
    if cfg.min_return is not None:
        command.append(f"--min_return={cfg.min_return:g}")
    if cfg.require_success is not None:
        command.append(f"--require_success={str(cfg.require_success).lower()}")
    if cfg.env_options:
        command.append("--env_options=" + shlex.quote(json.dumps(cfg.env_options, separators=(",", ":"))))
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    print(f"recording {task.name} episodes of {demonstrator.reference} into {root} ...", flush=True)
    try:
        summary = record_policy_dataset(
            task,
            root,
            repo_id,
            demonstrator,
            options=task.env_options(options, record=True),
            keep=keep,
            card_values={
                "policy_reference": demonstrator.reference,
                "policy_folder": str(demonstrator.folder),
                "command": " ".join(command),
            },
            n_episodes=cfg.n_episodes,
            n_transitions=cfg.n_transitions,
            seed=cfg.seed,
            overwrite=cfg.overwrite,
            who=f"policy {demonstrator.reference}",
        )
    except ExpertFailedError as e:
        raise CommandError(str(e)) from e
    print(
        f"wrote {summary.root}\n"
        f"  repo_id: {summary.repo_id}  (from {demonstrator.summary}; seed {summary.seed})\n"
        f"  episodes: {summary.n_episodes} kept of {summary.attempts} ({keep.describe()})  frames: {summary.n_frames}\n"
        f"load it with:\n"
        f"  from lerobot_drail.data.load import load_expert_transitions\n"
        f"  data = load_expert_transitions({str(summary.root)!r}"
        f"{'' if task.trims_demos_at_success else ', trim_at_success=False'})"
    )


def _convert_source(cfg: ConvertConfig, task: TaskSpec, repo_id: str, root: Path) -> None:
    from lerobot_drail.data.original import convert_original

    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    logging.getLogger("lerobot_drail.data.original").setLevel(logging.ERROR)  # warned below
    print(f"converting {cfg.source} ({task.name}) into {root} ...", flush=True)
    demos = convert_original(cfg.source, task, root, repo_id, overwrite=cfg.overwrite)
    if demos.n_dropped:
        print(
            f"warning: dropped the {demos.n_dropped} transition(s) after the last done of {cfg.source} "
            "(an unfinished episode)",
            file=sys.stderr,
        )
    n_episodes = int(demos.done.sum())
    success = (
        f"{int(sum(ep.success.any() for ep in demos.episodes()))} episodes reach ep_found_goal"
        if demos.has_success
        else "no ep_found_goal in the file: next.success is false everywhere"
    )
    print(
        f"wrote {root}\n"
        f"  repo_id: {repo_id}  (from {demos.path.name}, sha256 {demos.sha256[:12]}..., {demos.source_dtype})\n"
        f"  episodes: {n_episodes}  frames: {len(demos)}"
        + (f"  (dropped {demos.n_dropped} after the last done)" if demos.n_dropped else "")
        + f"\n  {success}\n"
        f"load it with:\n"
        f"  from lerobot_drail.data.load import load_expert_transitions\n"
        f"  data = load_expert_transitions({str(root)!r}, trim_at_success=False)\n"
        f"  # or: LeRobotDataset({repo_id!r}, root={str(root)!r})"
    )


def _convert_minari(cfg: ConvertConfig, task: TaskSpec, repo_id: str, root: Path) -> None:
    from lerobot_drail.data.minari_source import convert_minari

    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    print(f"converting {cfg.source} ({task.name}) into {root} ...", flush=True)
    demos = convert_minari(cfg.source, task, root, repo_id, overwrite=cfg.overwrite)
    layout = " + ".join(f"{key} ({dim})" for key, dim in demos.layout)
    success = (
        f"next.success from info {demos.success_key!r}"
        if demos.success_key
        else "no success info: next.success is false everywhere"
    )
    print(
        f"wrote {root}\n"
        f"  repo_id: {repo_id}  (from Minari {demos.dataset_id}, observation.state = {layout})\n"
        f"  episodes: {len(demos.episodes)}  frames: {demos.n_frames}  fps: {demos.fps} ({demos.fps_source})\n"
        f"  {success}\n"
        f"load it with:\n"
        f"  from lerobot_drail.data.load import load_expert_transitions\n"
        f"  data = load_expert_transitions({str(root)!r}, trim_at_success=False)\n"
        f"  # or: LeRobotDataset({repo_id!r}, root={str(root)!r})"
    )


main = cli_entry(convert)


if __name__ == "__main__":
    main()
