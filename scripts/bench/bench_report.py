"""Report pieces shared by the benchmark scripts (standard library only, so that a script timing
an older code version can import it next to that version's package). The CPU's name comes from
this tree's `lerobot_drail/runs/provenance.py`, loaded by its path for the same reason (that module
imports only the standard library)."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Mapping
from pathlib import Path

# The phases of one `OnlineLoop.iteration()`, as its `time_<phase>_s` metrics name them.
PHASES = ("rollout", "discriminator", "relabel", "ppo")


def _provenance_module():
    path = Path(__file__).resolve().parents[2] / "lerobot_drail" / "runs" / "provenance.py"
    name = "_bench_lerobot_drail_provenance"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


cpu_model = _provenance_module().cpu_model


def phase_cells(seconds: Mapping[str, float]) -> str:
    """The markdown cells "s (share)" of each phase of an iteration, in `PHASES` order."""
    total = sum(seconds[k] for k in PHASES)
    return " | ".join(f"{seconds[k]:.3f} ({seconds[k] / total:.0%})" for k in PHASES)
