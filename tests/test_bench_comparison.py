"""The comparison benchmark keeps finished runs of its previous report when their folders are gone."""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts" / "bench"))
from comparison import collect  # noqa: E402


def _args(tmp_path: Path, fresh: bool = False) -> argparse.Namespace:
    return argparse.Namespace(
        task="maze",
        methods=["bc", "gail"],
        seeds=[1, 2],
        total_env_steps=1000,
        runs=str(tmp_path / "runs"),
        out=str(tmp_path / "comparison"),
        fresh=fresh,
    )


def _write_run(folder: Path, final: float) -> None:
    folder.mkdir(parents=True)
    records = [
        {"env_steps": 500, "wall_time_s": 1.0, "eval_pc_success": final - 10},
        {"env_steps": 1000, "final": True, "eval_pc_success": final},
    ]
    (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_previous_report_fills_missing_runs_and_folders_take_precedence(tmp_path):
    previous = {
        "task": "maze",
        "online_env_steps": 1000,
        "methods": {
            "bc": {"final_per_seed": {"1": 50.0}, "curves": {}},
            "gail": {
                "final_per_seed": {"1": 60.0, "2": 70.0},
                "curves": {"1": [[1000, 60.0]], "2": [[1000, 70.0]]},
            },
        },
    }
    (tmp_path / "comparison.json").write_text(json.dumps(previous))
    _write_run(tmp_path / "runs" / "maze_gail" / "seed2", 80.0)

    methods = collect(_args(tmp_path))
    assert methods["bc"]["final_per_seed"] == {1: 50.0} and methods["bc"]["carried"] == [1]
    assert methods["gail"]["final_per_seed"] == {1: 60.0, 2: 80.0}
    assert methods["gail"]["carried"] == [1]
    assert methods["gail"]["curves"][2] == [(500, 70.0), (1000, 80.0)]

    fresh = collect(_args(tmp_path, fresh=True))
    assert fresh["bc"]["final_per_seed"] == {} and fresh["gail"]["final_per_seed"] == {2: 80.0}


def test_previous_report_of_another_budget_is_ignored(tmp_path):
    previous = {"task": "maze", "online_env_steps": 5, "methods": {"bc": {"final_per_seed": {"1": 50.0}}}}
    (tmp_path / "comparison.json").write_text(json.dumps(previous))
    assert collect(_args(tmp_path))["bc"]["final_per_seed"] == {}
