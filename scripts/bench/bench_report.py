"""Report pieces shared by the benchmark scripts (standard library only, so that a script timing
an older code version can import it next to that version's package)."""

from __future__ import annotations

import platform
from collections.abc import Mapping
from pathlib import Path

# The phases of one `OnlineLoop.iteration()`, as its `time_<phase>_s` metrics name them.
PHASES = ("rollout", "discriminator", "relabel", "ppo")


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def phase_cells(seconds: Mapping[str, float]) -> str:
    """The markdown cells "s (share)" of each phase of an iteration, in `PHASES` order."""
    total = sum(seconds[k] for k in PHASES)
    return " | ".join(f"{seconds[k]:.3f} ({seconds[k] / total:.0%})" for k in PHASES)
