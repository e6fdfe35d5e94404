"""scripts/worked_example.py: the plan it runs (dry run), what it skips and what it resumes."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from lerobot_drail.io.package_files import config_path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("worked_example", ROOT / "scripts" / "worked_example.py")
worked_example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(worked_example)


def test_the_plan_skips_what_is_done_and_resumes_what_is_not(tmp_path, capsys):
    expert = tmp_path / "experts" / "hopper" / "checkpoints" / "last"
    expert.mkdir(parents=True)
    (expert / "eval_info.json").write_text(json.dumps({"overall": {"avg_sum_reward": 1.0}}))
    (tmp_path / "demos" / "hopper").mkdir(parents=True)
    unfinished = tmp_path / "runs" / "hopper" / "drail" / "seed1"
    unfinished.mkdir(parents=True)

    worked_example.main(["--out", str(tmp_path), "--dry_run"])
    lines = capsys.readouterr().out.splitlines()
    assert (
        f"done: {tmp_path / 'experts' / 'hopper'}" in lines
        and f"done: {tmp_path / 'demos' / 'hopper'}" in lines
    )
    runs = [line for line in lines if "--config=gym/" in line and "expert_ppo" not in line]
    assert len(runs) == 2 * 3 * 3  # envs x methods x seeds
    assert runs[0] == (
        f"would run: lerobot-drail-train --config=gym/hopper/drail --output_dir={unfinished} --resume=true "
        f"--seed=1 --dataset.root={tmp_path / 'demos' / 'hopper'}"
    )
    assert all("--seed=1" in line for line in runs[:6])  # seed-major
    assert any("lerobot-drail-train --config=gym/half_cheetah/expert_ppo" in line for line in lines)
    convert = next(line for line in lines if "lerobot-drail-convert" in line)
    assert f"--source=policy:{tmp_path / 'experts' / 'half_cheetah'} --n_episodes=5 --seed=0" in convert
    assert lines[-1].startswith("would run: lerobot-drail-report ")


def test_every_config_it_names_is_shipped():
    for env in worked_example.ENVS:
        for method in ("expert_ppo", *worked_example.METHODS):
            assert config_path(f"gym/{env}/{method}").is_file()
