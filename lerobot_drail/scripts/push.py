"""`lerobot-drail-push`: publish an evaluated checkpoint with a model card, or a dataset with
its dataset card.

Examples:

    lerobot-drail-push --checkpoint=outputs/train/maze_drail/checkpoints/last --repo_id=me/maze_drail
    lerobot-drail-push --checkpoint=... --repo_id=me/maze_drail --hub=hf --private=true
    lerobot-drail-push --dataset=outputs/datasets/maze_expert --repo_id=me/maze_expert
    lerobot-drail-push --dataset=outputs/datasets/maze_expert --repo_id=me/maze_expert --hub=hf

A model repo gets the policy files at its root, `reward_model/`, `eval_info.json`, the
checkpoint's `provenance.json` and a README.md whose `model-index` carries the success rate (run
`lerobot-drail-eval` on the checkpoint first) and whose Provenance table gives the commit, versions,
machine and dataset it was trained with.
A dataset repo is the LeRobotDataset folder with the card it was written with (README.md, from
`datasets_cards/`). `--hub=local` (default) writes `<hub_dir>/<repo_id>/` for models and
`<hub_dir>/datasets/<repo_id>/` for datasets (default hub `$LEROBOT_DRAIL_HUB` or
`~/.cache/lerobot_drail/hub`); `--hub=hf` uploads to the Hugging Face Hub (datasets through
LeRobot's `LeRobotDataset.push_to_hub`).
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from lerobot_drail.scripts._cli import CommandError, cli_entry


@dataclass
class PushCommandConfig:
    """Options of `lerobot-drail-push`."""

    # Run folder or `<run>/checkpoints/<step|last>[/pretrained_model]` (a model; or --dataset).
    checkpoint: str = ""
    # LeRobotDataset folder, or a repo id in $HF_LEROBOT_HOME, to publish as a dataset repo.
    dataset: str | None = None
    # Target repo, `user/name` (required).
    repo_id: str = ""
    # eval_info.json to publish; default <run>/checkpoints/<step>/eval_info.json (written by lerobot-drail-eval).
    eval_info: str | None = None
    # "local" (a folder hub) or "hf" (the Hugging Face Hub).
    hub: str = "local"
    # Local hub folder; default $LEROBOT_DRAIL_HUB or ~/.cache/lerobot_drail/hub.
    hub_dir: str | None = None
    # Hugging Face Hub only: create the repo as private.
    private: bool = False


def load_eval_info(cfg: PushCommandConfig, default_path: Path) -> tuple[dict, Path]:
    """The eval_info.json to publish with the checkpoint (`--eval_info`, else `default_path`)."""
    from lerobot_drail.runs.eval_schema import check_eval_info

    path = Path(cfg.eval_info).expanduser() if cfg.eval_info else default_path
    if not path.is_file():
        if cfg.eval_info:
            raise FileNotFoundError(f"--eval_info={cfg.eval_info} does not exist")
        raise FileNotFoundError(
            f"no eval_info.json for checkpoint {cfg.checkpoint} (looked for {path}); run "
            f"lerobot-drail-eval --policy.path={cfg.checkpoint} first, or pass --eval_info=<file>"
        )
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON: {e}") from e
    return check_eval_info(info, str(path)), path


def check_destination(cfg: PushCommandConfig) -> None:
    """`--repo_id` and `--hub`, checked before anything is read or written."""
    from lerobot_drail.io.repos import validate_repo_id
    from lerobot_drail.publishing.hub import HUBS

    if not cfg.repo_id:
        raise ValueError("--repo_id is required (user/name)")
    if cfg.hub not in HUBS:
        raise ValueError(f"unknown hub {cfg.hub!r}; use --hub=local or --hub=hf")
    validate_repo_id(cfg.repo_id)


@parser.wrap()
def push(cfg: PushCommandConfig) -> str:
    """Publishes the checkpoint described by `cfg` and prints where it went."""
    from lerobot_drail.io.repos import local_hub_dir
    from lerobot_drail.publishing.hub import HubError, publish_checkpoint
    from lerobot_drail.runs.checkpoint import read_training_summary, recorded_task, resolve_checkpoint
    from lerobot_drail.runs.eval_schema import result_line
    from lerobot_drail.tasks import get_task

    if cfg.dataset is not None:
        return push_dataset(cfg)
    if not cfg.checkpoint:
        raise ValueError("--checkpoint is required (or --dataset to publish a dataset)")
    check_destination(cfg)
    ckpt = resolve_checkpoint(cfg.checkpoint)
    info, info_path = load_eval_info(cfg, ckpt.eval_info_path)
    try:
        location = publish_checkpoint(
            ckpt,
            cfg.repo_id,
            info,
            hub=cfg.hub,
            hub_dir=cfg.hub_dir,
            private=cfg.private,
        )
    except HubError as e:
        raise CommandError(str(e)) from e

    try:
        options = read_training_summary(ckpt.pretrained_dir).get("env_options")
        spec = get_task(recorded_task(ckpt.pretrained_dir) or "", options)
    except ValueError:  # an unknown task, or a gym: task that cannot be built here
        spec = None
    env_type = spec.env_type if spec else "<env type>"
    # The gym: tasks have no LeRobot env config (no `lerobot-eval --env.type=` line).
    lerobot_eval = spec is None or spec.lerobot_env
    where = "local hub" if cfg.hub == "local" else "Hugging Face Hub"
    lines = [
        f"published {cfg.checkpoint} as {cfg.repo_id} on the {where}: {location}",
        f"  eval_info: {info_path}"
        + (f": {result_line(info, spec.success_metric if spec else None)}" if info.get("overall") else ""),
        "load it with:",
    ]
    if cfg.hub == "local":
        hub = local_hub_dir(cfg.hub_dir)
        env = "" if cfg.hub_dir is None else f"LEROBOT_DRAIL_HUB={hub} "
        lines += [
            f"  {env}lerobot-drail-eval --policy.path={cfg.repo_id}",
            *(
                [
                    f"  MUJOCO_GL=egl lerobot-eval --policy.path={location} --env.type={env_type} --policy.device=cpu"
                ]
                if lerobot_eval
                else []
            ),
            "  from lerobot_drail.runs.checkpoint import load_policy; "
            f"policy, pre, post, _ = load_policy({cfg.repo_id!r}"
            + ("" if cfg.hub_dir is None else f", hub_dir={str(hub)!r}")
            + ")",
        ]
    else:
        lines += [
            f"  lerobot-drail-eval --policy.path={cfg.repo_id}",
            *(
                [
                    f"  MUJOCO_GL=egl lerobot-eval --policy.path={cfg.repo_id} --env.type={env_type} --policy.device=cpu"
                ]
                if lerobot_eval
                else []
            ),
        ]
    print("\n".join(lines))
    return location


def push_dataset(cfg: PushCommandConfig) -> str:
    """Publishes the dataset `cfg.dataset` and prints where it went and how to load it."""
    import logging

    from lerobot_drail.io.repos import local_hub_dir
    from lerobot_drail.publishing.hub import HubError, publish_dataset

    if cfg.checkpoint:
        raise ValueError("give either --checkpoint (a model) or --dataset (a dataset), not both")
    if cfg.eval_info is not None:
        raise ValueError("--eval_info applies to checkpoints, not to --dataset")
    if not cfg.dataset:
        raise ValueError("--dataset must name a dataset folder")
    check_destination(cfg)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    try:
        location = publish_dataset(
            cfg.dataset, cfg.repo_id, hub=cfg.hub, hub_dir=cfg.hub_dir, private=cfg.private
        )
    except HubError as e:
        raise CommandError(str(e)) from e
    where = "local hub" if cfg.hub == "local" else "Hugging Face Hub"
    lines = [f"published dataset {cfg.dataset} as {cfg.repo_id} on the {where}: {location}", "load it with:"]
    if cfg.hub == "local":
        lines += [
            "  from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"ds = LeRobotDataset({cfg.repo_id!r}, root={location!r})",
            "  from lerobot_drail.data.load import load_expert_transitions; "
            f"data = load_expert_transitions({location!r})",
            f"  lerobot-drail-train ... --dataset.root={location} --dataset.repo_id={cfg.repo_id}",
        ]
        if cfg.hub_dir is not None:
            lines.append(f"  (local hub: {local_hub_dir(cfg.hub_dir)})")
    else:
        lines += [
            "  from lerobot.datasets.lerobot_dataset import LeRobotDataset; "
            f"ds = LeRobotDataset({cfg.repo_id!r})",
        ]
    print("\n".join(lines))
    return location


main = cli_entry(push)


if __name__ == "__main__":
    main()
