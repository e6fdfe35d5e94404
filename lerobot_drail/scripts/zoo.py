"""`lerobot-drail-zoo`: the models shipped with the package (`lerobot_drail.publishing.zoo`).

Examples:

    lerobot-drail-zoo                  # list them: task, method, budget, seed, result, the paper's figure
    lerobot-drail-zoo --install=true   # copy them into the local hub and the Hugging Face cache

Without installing, `lerobot-drail-eval --policy.path=lerobot_drail/<task>_drail` and
`lerobot-drail-score --reward_model.path=lerobot_drail/<task>_drail` load a zoo model in place.
After `--install=true`, LeRobot's `lerobot-eval --policy.path=lerobot_drail/<task>_drail` finds it
offline in the Hugging Face cache.
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
from dataclasses import dataclass

from lerobot.configs import parser

from lerobot_drail.scripts._cli import cli_entry


@dataclass
class ZooCommandConfig:
    """Options of `lerobot-drail-zoo`."""

    # Copy every zoo model into the local hub (and the Hugging Face cache, see --hf_cache).
    install: bool = False
    # Local hub folder; default $LEROBOT_DRAIL_HUB or ~/.cache/lerobot_drail/hub.
    hub_dir: str | None = None
    # With --install: also place each model in the Hugging Face cache ($HF_HUB_CACHE), for lerobot-eval.
    hf_cache: bool = True


def result_text(model) -> str:
    """The model's evaluation as its card states it: success rate or mean return, and episodes."""
    if model.success is not None:
        text = f"{model.success:.1f} % success"
    elif model.mean_return is not None:
        text = f"return {model.mean_return:.1f}"
    else:
        return "not evaluated"
    return text + (f" ({model.n_episodes} episodes)" if model.n_episodes else "")


def paper_text(model) -> str:
    from lerobot_drail.tasks.paper import paper_result

    cell = paper_result(model.task or "", model.method or "") if model.task and model.method else None
    if cell is None:
        return "-"
    mean, std = cell
    return f"{mean:g} +- {std:g}"


@parser.wrap()
def zoo(cfg: ZooCommandConfig) -> None:
    """Lists the zoo, or installs it."""
    from lerobot_drail.io.repos import ZOO_HUB_DIR
    from lerobot_drail.publishing.zoo import install, zoo_models

    models = zoo_models()
    if not models:
        print(f"the zoo ({ZOO_HUB_DIR}) has no models")
        return
    if cfg.install:
        for model, target, snapshot in install(hub_dir=cfg.hub_dir, hf_cache=cfg.hf_cache):
            where = f"{target}" + (f" and {snapshot}" if snapshot is not None else "")
            print(f"installed {model.repo_id}: {where}")
        print("load one with: lerobot-drail-eval --policy.path=<repo id>")
        return
    print("| repo | task | method | env steps | seed | ours | paper |")
    print("|---|---|---|---|---|---|---|")
    for m in models:
        steps = f"{m.env_steps:,}" if m.env_steps else "-"
        print(
            f"| {m.repo_id} | {m.task or '-'} | {m.method or '-'} | {steps} | {m.seed if m.seed is not None else '-'} "
            f"| {result_text(m)} | {paper_text(m)} |"
        )


main = cli_entry(zoo)


if __name__ == "__main__":
    main()
