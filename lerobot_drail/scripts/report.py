"""`lerobot-drail-report`: tables and plots of a sweep (or of a comparison JSON of the former comparison script).

lerobot-drail-report outputs/sweeps/generalization_cpu            # -> <sweep>/report.md/.json/*.png
lerobot-drail-report outputs/sweeps/generalization_cpu --out=outputs/reports/generalization_cpu --untrained=true
lerobot-drail-report <comparison>.json --out=/tmp/maze_comparison
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser

from lerobot_drail.scripts._cli import cli_entry


@dataclass
class ReportConfig:
    """Options of `lerobot-drail-report` (the sweep folder may also come first, unnamed)."""

    sweep_dir: str | None = None  # a sweep folder, or a bench_comparison JSON
    out: str | None = None  # path prefix; default <sweep_dir>/report (<json stem>_report for a JSON)
    # Add an `untrained` column: each seed's randomly initialised PPO policy, evaluated with the
    # protocol of that seed's online runs (one evaluation per task, setting and seed: minutes).
    untrained: bool = False
    bootstrap_reps: int = 2000
    bootstrap_seed: int = 0

    def __post_init__(self) -> None:
        if self.bootstrap_reps <= 0:
            raise ValueError(f"bootstrap_reps must be positive, got {self.bootstrap_reps}")


@parser.wrap()
def _report(cfg: ReportConfig) -> None:
    from lerobot_drail.sweep.report import write_report

    if cfg.sweep_dir is None:
        raise ValueError("which sweep? lerobot-drail-report <sweep folder> (or --sweep_dir=...)")
    source = Path(cfg.sweep_dir)
    if cfg.out is not None:
        out = Path(cfg.out)
    else:
        out = source.with_name(source.stem + "_report") if source.is_file() else source / "report"
    for path in write_report(source, out, cfg.bootstrap_reps, cfg.bootstrap_seed, cfg.untrained):
        print(f"wrote {path}")


_main = cli_entry(_report)


def main(argv: Sequence[str] | None = None) -> None:
    """`lerobot-drail-report <sweep folder> [--out=...]`: a leading bare path is the sweep folder."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and not args[0].startswith("-"):
        args[0] = f"--sweep_dir={args[0]}"
    _main(args)


if __name__ == "__main__":
    main()
