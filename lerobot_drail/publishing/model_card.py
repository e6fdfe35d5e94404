"""The README.md model card of a published checkpoint: YAML front matter with a model-index
(the evaluation's success rate and return) and a body that says what was trained, how it
scored, where it came from (its `provenance.json`: commit, versions, machine, dataset) and how
to reproduce and load it."""

from __future__ import annotations

import json
import shlex
from pathlib import Path, PurePosixPath
from typing import Any

from lerobot_drail.runs.eval_schema import headline_numbers
from lerobot_drail.runs.provenance import starts_unrecorded


def render_model_card(
    repo_id: str,
    summary: dict[str, Any],
    eval_info: dict[str, Any] | None,
    load_ref: str | None = None,
    local_folder: str | Path | None = None,
    provenance: dict[str, Any] | None = None,
) -> str:
    """The README.md of a published checkpoint (YAML front matter with a model-index + body).

    `load_ref` is what users pass to `--policy.path=` (default `repo_id`); `local_folder` is the
    repo's folder when it lives in a local hub (LeRobot's own commands need the folder path);
    `provenance` is the checkpoint's `provenance.json` (None where it has none).
    Card validation is skipped: it needs huggingface.co even for a local hub.
    """
    from huggingface_hub import EvalResult, ModelCard, ModelCardData

    from lerobot_drail.tasks.registry import get_task

    load_ref = load_ref or repo_id
    task_name = str(summary.get("task") or "unknown")
    method = str(summary.get("method") or "unknown")
    policy_type = str(summary.get("policy_type") or "unknown")
    dataset = summary.get("dataset") or {}
    dataset_repo = dataset.get("repo_id")
    try:
        spec = get_task(task_name, summary.get("env_options"))
    except ValueError:  # an unknown task, or a gym: task that cannot be built here
        spec = None
    gym_id = spec.gym_id if spec else task_name
    env_type = spec.env_type if spec else "<env type>"
    # The gym: tasks have no LeRobot env config, so no `lerobot-eval --env.type=` line.
    lerobot_env = spec.lerobot_env if spec else True
    has_success = spec.success_metric if spec else True

    settings = (eval_info or {}).get("eval_settings", {})
    numbers = headline_numbers(eval_info or {})
    pc, ret, n_eval = numbers["pc_success"], numbers["avg_sum_reward"], numbers["n_episodes"]
    results = []
    if pc is not None and has_success:
        results.append(
            EvalResult(
                task_type="robotics",
                dataset_type="gymnasium",
                dataset_name=gym_id,
                metric_type="success_rate",
                metric_name="pc_success",
                metric_value=round(pc, 2),
            )
        )
    if ret is not None:
        results.append(
            EvalResult(
                task_type="robotics",
                dataset_type="gymnasium",
                dataset_name=gym_id,
                metric_type="return",
                metric_name="avg_sum_reward",
                metric_value=round(ret, 4),
            )
        )
    tags = list(dict.fromkeys(["lerobot", "drail", method, task_name, "imitation-learning"]))
    data = ModelCardData(
        license="apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=tags,
        datasets=[dataset_repo] if dataset_repo else None,
        model_name=repo_id,
        eval_results=results or None,
    )

    def fmt(value: Any) -> str:
        return "?" if value is None else str(value)

    lines = [
        f"# {repo_id}",
        "",
        f"A **{policy_type}** policy for the **{task_name}** task, trained with **{method}** "
        "(`lerobot_drail`, a LeRobot extension implementing DRAIL: adversarial imitation "
        "learning with a diffusion discriminator as the reward, PPO as the learner).",
        "",
        "| | |",
        "|---|---|",
        f"| Task | `{task_name}`: {spec.description if spec else '?'} |",
        f"| Environment | gymnasium `{gym_id}`"
        + (f", LeRobot `--env.type={env_type}` |" if lerobot_env else " |"),
        f"| Dataset | `{fmt(dataset_repo)}` ({fmt(dataset.get('n_episodes'))} episodes, "
        f"{fmt(dataset.get('n_transitions'))} transitions) |",
        f"| Method | {method} |",
        f"| Env steps | {fmt(summary.get('env_steps'))} |",
        f"| Seed | {fmt(summary.get('seed'))} |",
        f"| lerobot_drail | {fmt(summary.get('lerobot_drail_version'))} |",
        "",
        "## Evaluation",
        "",
    ]
    if eval_info is None:
        lines += ["No evaluation results were provided.", ""]
    else:
        stochastic = settings.get("stochastic")
        policy_mode = (
            "unknown" if stochastic is None else ("stochastic" if stochastic else "deterministic (mean)")
        )
        lines += [
            "| Success rate (%) | Avg return | Episodes | Seeds | Policy |",
            "|---|---|---|---|---|",
            f"| {'n/a' if pc is None or not has_success else f'{pc:.1f}'} | "
            f"{'?' if ret is None else f'{ret:.3f}'} | {fmt(n_eval)} | "
            + (
                f"{settings['seed']} .. {settings['seed'] + (n_eval or 1) - 1}"
                if isinstance(settings.get("seed"), int)
                else "?"
            )
            + f" | {policy_mode} |",
            "",
        ]
        if settings.get("options"):
            lines += [f"Task options: `{json.dumps(settings['options'], sort_keys=True)}`.", ""]
        paper = paper_line(task_name, method, spec, settings.get("options"))
        if paper:
            lines += [paper, ""]
    lines += provenance_section(provenance)
    lines += ["## Reproduce", ""]
    if summary.get("command"):
        lines += [
            "Training (the run's command, without its output folder, resume and progress flags):",
            "",
            "```bash",
            portable_command(str(summary["command"])),
            "```",
            "",
        ]
    n_cmd = n_eval or 100
    seed_cmd = settings.get("seed", 1000)
    lines += [
        "Evaluation"
        + (
            f" (this copy lives in a local lerobot_drail hub: set `LEROBOT_DRAIL_HUB={Path(local_folder).parents[1]}`):"
            if local_folder
            else ":"
        ),
        "",
        "```bash",
        f"lerobot-drail-eval --policy.path={load_ref} --task={task_name} --n_episodes={n_cmd} --seed={seed_cmd}",
        *(
            [
                f"MUJOCO_GL=egl lerobot-eval --policy.path={local_folder or load_ref} --env.type={env_type} "
                f"--eval.n_episodes={n_cmd} --policy.device=cpu"
            ]
            if lerobot_env
            else []
        ),
        "```",
        "",
        "Loading in Python:",
        "",
        "```python",
        "from lerobot_drail.runs.checkpoint import load_policy",
        "",
        f'policy, preprocessor, postprocessor, _ = load_policy("{load_ref}")',
        "```",
        "",
    ]
    content = f"---\n{data.to_yaml()}\n---\n\n" + "\n".join(lines)
    return str(ModelCard(content))


_RUN_LOCAL_FLAGS = ("--output_dir=", "--resume=", "--progress=")


def portable_command(command: str) -> str:
    """A run's recorded command as another installation can run it: `--config_path=` of a
    file in some checkout's `configs/` folder that names a packaged config becomes
    `--config=<name>`, and the flags that only make sense for that run folder are left out."""
    from lerobot_drail.io.package_files import config_names

    try:
        words = shlex.split(command)
    except ValueError:
        return command
    names = set(config_names())
    out = []
    for word in words:
        if word.startswith(_RUN_LOCAL_FLAGS):
            continue
        if word.startswith("--config_path="):
            parts = PurePosixPath(word.removeprefix("--config_path=")).with_suffix("").parts
            if "configs" in parts:
                after = parts[len(parts) - 1 - parts[::-1].index("configs") + 1 :]
                name = "/".join(after)
                if name in names:
                    word = f"--config={name}"
        out.append(word)
    return command if out == words else shlex.join(out)


def paper_line(task_name: str, method: str, spec: Any, options: dict[str, Any] | None) -> str | None:
    """The paper's converged figure for this task and method, where the evaluation ran the
    task's own setting (the one of the paper's main table); None elsewhere."""
    from lerobot_drail.tasks.paper import paper_result

    cell = paper_result(task_name, method)
    if cell is None or spec is None or (options or {}) != spec.env_options(None):
        return None
    mean, std = cell
    unit = " %" if spec.success_metric else ""
    what = "success rate" if spec.success_metric else "return"
    return (
        f"The paper (DRAIL, NeurIPS 2024, its table of converged results at its budgets): "
        f"{method} {what} {mean:g}{unit} ± {std:g} over its seeds."
    )


def provenance_section(provenance: dict[str, Any] | None) -> list[str]:
    """The card's Provenance section: one table row per training segment (a run resumed on
    another commit or machine has several)."""
    lines = ["## Provenance", ""]
    segments = (provenance or {}).get("segments") or []
    if not segments:
        return lines + ["Not recorded (the checkpoint predates `provenance.json`).", ""]
    lines += [
        "| From | Commit | Dirty | Versions | Machine | Dataset |",
        "|---|---|---|---|---|---|",
    ]
    if starts_unrecorded(provenance):
        lines.append("| the start | not recorded (trained before `provenance.json`) | | | | |")
    for segment in segments:
        started = segment.get("started_at") or {}
        start = (
            f"env step {started['env_steps']}"
            if "env_steps" in started
            else f"step {started.get('step', '?')}"
        )
        source = segment.get("source") or {}
        commit = source.get("commit")
        dirty = source.get("dirty")
        versions = ", ".join(f"{k} {v}" for k, v in (segment.get("versions") or {}).items() if v)
        machine = segment.get("machine") or {}
        where = f"{machine.get('cpu', '?')}, {machine.get('cpu_cores', '?')} cores"
        if machine.get("gpu"):
            where = f"{machine['gpu']} ({where})"
        dataset = segment.get("dataset")
        data = (
            "none"
            if dataset is None
            else f"`{dataset.get('repo_id')}`, sha256 `{str(dataset.get('sha256'))[:16]}` "
            f"({dataset.get('n_episodes')} episodes, {dataset.get('n_frames')} frames)"
        )
        lines.append(
            f"| {start} | {'unknown' if commit is None else f'`{commit[:12]}`'} | "
            f"{'unknown' if dirty is None else ('yes' if dirty else 'no')} | {versions} | {where} | {data} |"
        )
    return lines + ["", "The full record (host, system, recording options) is `provenance.json`.", ""]
