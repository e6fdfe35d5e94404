"""`scripts/sweep_state.py`: a sweep's run folders saved small (the last checkpoint of an
unfinished run, the records of a finished one) and put back so the sweep resumes them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from factories import load_script, make_run_checkpoint

from lerobot_drail.runs.checkpoint import last_checkpoint
from lerobot_drail.sweep.grid import RunState, run_state


def sweep_state():
    return load_script("scripts/sweep_state.py")


def two_checkpoint_run(run: Path, finished: bool) -> None:
    """A run folder with checkpoints 1000 and 2000 (`last` -> 2000), finished or not."""
    make_run_checkpoint(run)
    ckpts = run / "checkpoints"
    shutil.copytree(ckpts / "000001000", ckpts / "000002000")
    (ckpts / "last").unlink()
    (ckpts / "last").symlink_to("000002000")
    (run / "metrics.jsonl").write_text('{"env_steps": 1000}\n{"env_steps": 2000}\n')
    if finished:
        (ckpts / "000002000" / "eval_info.json").write_text(json.dumps({"overall": {"pc_success": 50.0}}))


def test_save_keeps_what_resumes_or_reports_and_restore_puts_it_back(tmp_path, capsys):
    module = sweep_state()
    sweep = tmp_path / "sweep"
    two_checkpoint_run(sweep / "maze" / "gail" / "seed1", finished=False)
    two_checkpoint_run(sweep / "maze" / "gail" / "seed2", finished=True)
    two_checkpoint_run(sweep / "maze" / "drail" / "seed1", finished=True)
    saved = tmp_path / "saved"
    assert module.main(["save", str(sweep), str(saved)]) == 0

    unfinished, finished, drail = (
        saved / "maze" / m / s for m, s in (("gail", "seed1"), ("gail", "seed2"), ("drail", "seed1"))
    )
    assert sorted(p.name for p in (unfinished / "checkpoints").iterdir()) == ["000002000", "last"]
    original = sweep / "maze" / "gail" / "seed1" / "checkpoints" / "000002000"
    for path in original.rglob("*"):  # the whole last checkpoint, byte for byte
        if path.is_file():
            assert (
                unfinished / "checkpoints" / "000002000" / path.relative_to(original)
            ).read_bytes() == path.read_bytes()
    assert run_state(unfinished) is RunState.RESUMABLE
    assert run_state(finished) is RunState.FINISHED
    kept = {p.relative_to(finished).as_posix() for p in finished.rglob("*") if p.is_file()}
    assert "checkpoints/000002000/pretrained_model/model.safetensors" not in kept
    assert "checkpoints/000002000/pretrained_model/training_summary.json" in kept
    assert (drail / "checkpoints" / "000002000" / "pretrained_model" / "model.safetensors").is_file()
    assert not (drail / "checkpoints" / "000002000" / "training_state").exists()

    restored = tmp_path / "restored"
    assert module.main(["restore", str(saved), str(restored)]) == 0
    assert last_checkpoint(restored / "maze" / "gail" / "seed1").name == "000002000"
    assert run_state(restored / "maze" / "gail" / "seed2") is RunState.FINISHED
    # A run folder that got further since is never replaced by an older save.
    newer = restored / "maze" / "gail" / "seed1" / "checkpoints"
    shutil.copytree(newer / "000002000", newer / "000003000")
    (newer / "last").unlink()
    (newer / "last").symlink_to("000003000")
    capsys.readouterr()
    module.main(["restore", str(saved), str(restored)])
    assert "kept" in capsys.readouterr().out
    assert last_checkpoint(restored / "maze" / "gail" / "seed1").name == "000003000"


def test_a_large_unfinished_checkpoint_is_left_out_on_request(tmp_path, capsys):
    module = sweep_state()
    sweep = tmp_path / "sweep"
    two_checkpoint_run(sweep / "maze" / "drail" / "seed1", finished=False)
    two_checkpoint_run(sweep / "maze" / "gail" / "seed1", finished=True)
    last = sweep / "maze" / "drail" / "seed1" / "checkpoints" / "000002000"
    (last / "reward_model" / "model.safetensors").write_bytes(bytes(3 * 2**20))  # 3 MB
    saved = tmp_path / "saved"
    assert module.main(["save", str(sweep), str(saved), "--max_checkpoint_mb=2"]) == 0
    out = capsys.readouterr().out
    assert "maze/drail/seed1: resumable: checkpoint 000002000 (3 MB) is over --max_checkpoint_mb 2" in out
    young = saved / "maze" / "drail" / "seed1"
    assert sorted(p.name for p in young.iterdir()) == ["metrics.jsonl"]
    assert run_state(saved / "maze" / "gail" / "seed1") is RunState.FINISHED  # finished runs as before
    # Restoring leaves such a run to start again: nothing is put in its place.
    restored = tmp_path / "restored"
    assert module.main(["restore", str(saved), str(restored)]) == 0
    assert "maze/drail/seed1: nothing saved" in capsys.readouterr().out
    assert not (restored / "maze" / "drail" / "seed1").exists()
    # Under the limit, the checkpoint is saved whole as before.
    assert module.main(["save", str(sweep), str(tmp_path / "whole"), "--max_checkpoint_mb=10"]) == 0
    assert run_state(tmp_path / "whole" / "maze" / "drail" / "seed1") is RunState.RESUMABLE


def test_an_over_limit_checkpoint_is_saved_without_the_reward_optimizer_when_that_fits(tmp_path, capsys):
    module = sweep_state()
    sweep = tmp_path / "sweep"
    run = sweep / "ant_reach" / "drail" / "seed1"
    two_checkpoint_run(run, finished=False)
    last = run / "checkpoints" / "000002000"
    for name in ("policy", "reward_model"):
        (last / "training_state" / name).mkdir()
        (last / "training_state" / name / "optimizer_param_groups.json").write_text("[]")
    (last / "training_state" / "reward_model" / "optimizer_state.safetensors").write_bytes(bytes(3 * 2**20))
    (last / "reward_model" / "model.safetensors").write_bytes(bytes(2**20 + 2**19))  # 1.5 MB
    saved = tmp_path / "saved"
    assert module.main(["save", str(sweep), str(saved), "--max_checkpoint_mb=2"]) == 0
    out = capsys.readouterr().out
    assert (
        "checkpoint 000002000 (5 MB) is over --max_checkpoint_mb 2: saved without the reward model's optimizer"
        in out
    )
    kept = last_checkpoint(saved / "ant_reach" / "drail" / "seed1")
    assert kept is not None and kept.name == "000002000"
    assert not (kept / "training_state" / "reward_model").exists()
    assert (kept / "training_state" / "policy" / "optimizer_param_groups.json").is_file()
    assert (kept / "reward_model" / "model.safetensors").stat().st_size == 2**20 + 2**19
    assert run_state(saved / "ant_reach" / "drail" / "seed1") is RunState.RESUMABLE
    # Restored, the run resumes from it (the trainer starts a fresh reward-model optimizer).
    assert module.main(["restore", str(saved), str(tmp_path / "restored")]) == 0
    assert "ant_reach/drail/seed1: restored 000002000" in capsys.readouterr().out
    # Over the limit even without it: metrics only, as before.
    assert module.main(["save", str(sweep), str(tmp_path / "tiny"), "--max_checkpoint_mb=1"]) == 0
    assert "only metrics.jsonl saved" in capsys.readouterr().out
