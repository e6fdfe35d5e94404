"""`lerobot-drail-sweep`: a grid of `lerobot-drail-train` runs on Ray, resumable.

    lerobot-drail-sweep --config_path=configs/sweeps/generalization_cpu.yaml
    lerobot-drail-sweep --config_path=configs/sweeps/main.yaml --seeds='[1,2]' --max_concurrent=4
    lerobot-drail-sweep --config_path=configs/sweeps/main.yaml --address=head:6379
    lerobot-drail-sweep --config_path=configs/sweeps/main.yaml --dry_run=true
    lerobot-drail-sweep --config=sweeps/main --dry_run=true    # the sweep config shipped with the package

Each run is a normal run folder `<output_dir>/<task>/<method>/<axis>=<value>/seed<k>` (log
beside it, `seed<k>.log`). Rerunning the command skips finished runs (final evaluation in the
last checkpoint), resumes unfinished ones from their last checkpoint (`--resume=true`) and
restarts those that stopped before their first one. A run lost with its node or Ray worker is
retried within the sweep (`--max_node_retries`, default 3), resuming from its last checkpoint;
each attempt's node is appended to `seed<k>.nodes.jsonl`. Ray's own messages go to
`<output_dir>/ray.log`. `lerobot-drail-report <output_dir>` summarises the sweep. One sweep
writes a sweep folder at a time (a second is refused, naming the first's pid); Ctrl-C or SIGTERM
stops the running trainers at their last checkpoints (they get SIGTERM) before the sweep exits.
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import os
from pathlib import Path

from lerobot.configs import parser

from lerobot_drail.io import locks
from lerobot_drail.io.files import write_json_atomic
from lerobot_drail.scripts._cli import SWEEP_CONFIGS, CommandError, cli_entry
from lerobot_drail.sweep.grid import RunState, SweepConfig, expand, run_progress, run_state
from lerobot_drail.sweep.runner import (
    RAY_LOG,
    cluster_cpus,
    cluster_nodes,
    convert_dataset,
    init_ray,
    ray_output,
    run_all,
    shutdown_ray,
)

MANIFEST = "sweep.json"


def sweep_dir_of(cfg: SweepConfig) -> Path:
    if cfg.output_dir is not None:
        return Path(cfg.output_dir)
    config_path = parser.parse_arg("config_path")
    stem = Path(config_path).stem if config_path else "sweep"
    return Path("outputs/sweeps") / stem


@parser.wrap()
def _sweep(cfg: SweepConfig) -> None:
    sweep_dir = sweep_dir_of(cfg).resolve()
    if cfg.dry_run:
        _run_sweep(cfg, sweep_dir)
        return
    # One sweep per sweep folder, for the sweep's life (a second one would start the same runs).
    with locks.exclusive(sweep_dir, "sweep folder"):
        try:
            _run_sweep(cfg, sweep_dir)
        except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: the same exception type, with a message
            stopped = f" ({e})" if e.args else ""
            raise type(e)(
                f"sweep {sweep_dir} stopped{stopped}; run the same command again to resume it"
            ) from None


def _run_sweep(cfg: SweepConfig, sweep_dir: Path) -> None:
    cwd = os.getcwd()
    runs = expand(cfg, sweep_dir, Path(cwd))
    states = {r.folder: run_state(r.folder) for r in runs}
    todo = [r for r in runs if states[r.folder] is not RunState.FINISHED]
    todo.sort(key=lambda r: states[r.folder] is not RunState.RESUMABLE)  # resume first (stable)
    n_resume = sum(states[r.folder] is RunState.RESUMABLE for r in todo)
    print(
        f"sweep {sweep_dir}: {len(runs)} runs, {len(runs) - len(todo)} finished, "
        f"{n_resume} to resume, {len(todo) - n_resume} to start",
        flush=True,
    )
    if cfg.dry_run:
        for r in runs:
            progress = run_progress(r.folder) if states[r.folder] is not RunState.NEW else None
            where = f" ({progress})" if progress else ""
            print(
                f"  {states[r.folder].value:9s} {r.name}{where}: {' '.join(r.command(states[r.folder])[2:])}"
            )
        return
    sweep_dir.mkdir(parents=True, exist_ok=True)
    manifest = {
        "runs": [
            {
                "task": r.task,
                "method": r.method,
                "seed": r.seed,
                "axis": r.axis,
                "value": r.value,
                "folder": str(r.folder.relative_to(sweep_dir)),
            }
            for r in runs
        ]
    }
    write_json_atomic(sweep_dir / MANIFEST, manifest)
    if not todo:
        print(f"nothing to run; report: lerobot-drail-report {sweep_dir}")
        return
    for r in todo:
        convert_dataset(r, cwd)
    local_cpus = None
    if cfg.max_concurrent is not None:
        local_cpus = max(float(os.cpu_count() or 1), cfg.max_concurrent * cfg.cpus_per_run)
    with ray_output(sweep_dir / RAY_LOG) as echo:  # Ray's own messages go to the file
        try:
            init_ray(cfg.address, local_cpus)
            concurrency = cfg.max_concurrent or max(1, int(cluster_cpus() // cfg.cpus_per_run))
            echo(
                f"Ray: {cluster_cpus():g} CPUs on {cluster_nodes()} node(s), {concurrency} runs at once "
                f"(Ray's messages: {sweep_dir / RAY_LOG})"
            )
            failed = run_all(
                todo,
                concurrency,
                cfg.cpus_per_run,
                cwd,
                len(runs),
                len(runs) - len(todo),
                echo,
                cfg.max_node_retries,
            )
        finally:
            shutdown_ray()
    if failed:
        raise CommandError(
            f"{len(failed)} of {len(todo)} runs failed ({', '.join(r.name for r in failed)}); "
            "see their logs, then rerun the sweep to retry them"
        )
    print(f"all {len(runs)} runs finished; report: lerobot-drail-report {sweep_dir}")


main = cli_entry(_sweep, named_configs=SWEEP_CONFIGS)

if __name__ == "__main__":
    main()
