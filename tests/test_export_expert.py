"""`scripts/export_expert.py`: the training stages behind an expert, through `--init_from` runs
and through a shipped expert that a run started from."""

from __future__ import annotations

import json
from pathlib import Path

from factories import load_script


def fake_run(run: Path, steps: int, wall: float, init_from: Path | None) -> Path:
    """A run folder with one checkpoint at `steps` and a metrics record every 1000 env steps."""
    model = run / "checkpoints" / f"{steps:09d}" / "pretrained_model"
    model.mkdir(parents=True)
    config = {"output_dir": str(run), "init_from": None if init_from is None else str(init_from)}
    (model / "train_config.json").write_text(json.dumps(config))
    summary = {"env_steps": steps, "wall_time_s": wall, "command": f"train {run.name}"}
    (model / "training_summary.json").write_text(json.dumps(summary))
    records = [{"env_steps": s, "wall_time_s": s / 100} for s in range(1000, steps + 2000, 1000)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return model.parent


def test_stages_continue_through_a_shipped_expert(tmp_path):
    shipped = tmp_path / "experts" / "ant_reach"
    shipped.mkdir(parents=True)
    earlier = [
        {"run": "a", "checkpoint": "000005000", "command": "train a", "env_steps": 5000, "wall_time_s": 50.0}
    ]
    info = {
        "run": "b",
        "checkpoint": "000002000",
        "train_command": "train b",
        "env_steps": 7000,  # the whole chain: 5000 of stage a, 2000 of its own
        "wall_time_s": 80.0,
        "init_chain": earlier,
    }
    (shipped / "expert_info.json").write_text(json.dumps(info))
    first = fake_run(tmp_path / "c", 3000, 30.0, init_from=shipped)
    second = fake_run(tmp_path / "d", 2000, 20.0, init_from=first / "pretrained_model")

    stages = load_script("scripts/export_expert.py").training_stages(second)

    assert [stage["run"] for stage in stages] == ["a", "b", str(tmp_path / "c"), str(tmp_path / "d")]
    assert [stage["env_steps"] for stage in stages] == [5000, 2000, 3000, 2000]
    assert [stage["wall_time_s"] for stage in stages] == [50.0, 30.0, 30.0, 20.0]
    assert stages[1]["command"] == "train b" and stages[0]["metrics"] == stages[1]["metrics"] == []
    # Each run's records up to its checkpoint, counted from the start of the first stage.
    assert [r["env_steps"] for r in stages[2]["metrics"]] == [8000, 9000, 10000]
    assert [r["env_steps"] for r in stages[3]["metrics"]] == [11000, 12000]
    assert stages[3]["metrics"][0]["wall_time_s"] == 10.0 + 50.0 + 30.0 + 30.0


def test_a_shipped_expert_shipped_over_since_gives_the_stages_it_had(tmp_path):
    # Run c started from the shipped expert b, run d from c, and d was shipped over b: a run
    # continuing d walks back through c to the folder, which now holds d's stages [a, b, c, d].
    shipped = tmp_path / "experts" / "ant_reach"
    shipped.mkdir(parents=True)
    first = fake_run(tmp_path / "c", 3000, 30.0, init_from=shipped)
    second = fake_run(tmp_path / "d", 2000, 20.0, init_from=first / "pretrained_model")
    earlier = [
        {"run": "a", "checkpoint": "000005000", "command": "train a", "env_steps": 5000, "wall_time_s": 50.0},
        {"run": "b", "checkpoint": "000002000", "command": "train b", "env_steps": 2000, "wall_time_s": 30.0},
        {
            "run": str(tmp_path / "c"),
            "checkpoint": first.name,
            "command": "train c",
            "env_steps": 3000,
            "wall_time_s": 30.0,
        },
    ]
    info = {
        "run": str(tmp_path / "d"),
        "checkpoint": second.name,
        "train_command": "train d",
        "init_chain": earlier,
    }
    info.update(env_steps=12000, wall_time_s=130.0)
    (shipped / "expert_info.json").write_text(json.dumps(info))
    third = fake_run(tmp_path / "e", 1000, 10.0, init_from=second / "pretrained_model")

    stages = load_script("scripts/export_expert.py").training_stages(third)

    runs = ["a", "b", *(str(tmp_path / name) for name in "cde")]
    assert [stage["run"] for stage in stages] == runs
    assert [stage["env_steps"] for stage in stages] == [5000, 2000, 3000, 2000, 1000]
