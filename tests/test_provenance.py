"""Provenance: what a run records of its source, versions, machine and dataset, per segment."""

import json
import os
import shutil
import subprocess
from pathlib import Path

from test_train import tiny_config

from lerobot_drail.data.cards import card_command, command_options
from lerobot_drail.publishing.model_card import provenance_section
from lerobot_drail.runs import provenance
from lerobot_drail.training.online import train

REPO = Path(__file__).resolve().parents[1]


def read_provenance(checkpoint: Path) -> dict:
    return json.loads((checkpoint / "pretrained_model" / "provenance.json").read_text())


def test_tiny_run_writes_provenance_and_resume_appends_a_segment(maze_dataset, tmp_path):
    result = train(tiny_config(maze_dataset, tmp_path / "run"))
    checkpoints = sorted((tmp_path / "run" / "checkpoints").glob("0*"))
    assert [p.name for p in checkpoints] == ["000000256", "000000512", "000000768"]
    record = read_provenance(result.checkpoint)
    assert all(read_provenance(c) == record for c in checkpoints)  # one segment, in every checkpoint
    assert record["format"] == 1 and len(record["segments"]) == 1
    first = record["segments"][0]
    assert set(first) == {"started_at", "time", "source", "versions", "machine", "dataset"}
    assert first["started_at"] == {"env_steps": 0, "iteration": 0}
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert first["source"]["commit"] == head.stdout.strip() and isinstance(first["source"]["dirty"], bool)
    assert set(first["versions"]) == {
        "lerobot_drail",
        "lerobot",
        "torch",
        "mujoco",
        "gymnasium",
        "numpy",
        "python",
    }
    assert all(first["versions"].values())
    assert set(first["machine"]) == {"host", "cpu", "cpu_cores", "system", "device", "gpu"}
    assert first["machine"]["device"] == "cpu" and first["machine"]["gpu"] is None
    dataset = first["dataset"]
    assert dataset["repo_id"] == "test/maze_expert" and dataset["root"] == str(maze_dataset.resolve())
    assert (dataset["n_episodes"], dataset["n_frames"]) == (
        20,
        json.loads((maze_dataset / "meta" / "info.json").read_text())["total_frames"],
    )
    assert dataset["sha256"] == provenance.content_hash(maze_dataset)
    assert dataset["record_options"]["task"] == "maze" and dataset["record_options"]["seed"] == 0
    assert dataset["record_options"]["n_episodes"] == 20
    assert dataset["record_command"].startswith("lerobot-drail-convert --task=maze")

    # Resume from the second checkpoint: the first segment is kept, the resumed one appended.
    resumed = tmp_path / "resumed"
    shutil.copytree(tmp_path / "run", resumed, symlinks=True)
    shutil.rmtree(resumed / "checkpoints" / "000000768")
    (resumed / "checkpoints" / "last").unlink()
    (resumed / "checkpoints" / "last").symlink_to("000000512")
    again = train(tiny_config(maze_dataset, resumed, resume="true"))
    segments = read_provenance(again.checkpoint)["segments"]
    assert len(segments) == 2 and segments[0] == first
    assert segments[1]["started_at"] == {"env_steps": 512, "iteration": 2}
    assert segments[1]["dataset"]["sha256"] == dataset["sha256"]
    assert read_provenance(resumed / "checkpoints" / "000000512") == record  # untouched


def test_dataset_hash_follows_the_data_files(maze_dataset, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(maze_dataset, copy)
    original = provenance.content_hash(maze_dataset)
    assert provenance.content_hash(copy) == original and len(original) == 64  # not the folder's path
    (copy / "README.md").write_text("another card")
    assert provenance.content_hash(copy) == original  # the card is not data
    parquet = sorted((copy / "data").glob("*/*.parquet"))[0]
    data = bytearray(parquet.read_bytes())
    data[len(data) // 2] ^= 0xFF
    parquet.write_bytes(bytes(data))
    changed = provenance.content_hash(copy)
    assert changed != original
    info = copy / "meta" / "info.json"
    info.write_text(info.read_text().replace('"fps": ', '"fps":  '))
    assert provenance.content_hash(copy) not in (original, changed)


def test_source_revision_without_git(tmp_path, monkeypatch):
    # Not in a git checkout (an installed package): no commit, no dirty flag.
    (tmp_path / "__init__.py").write_text("")
    assert provenance.source_revision(tmp_path) == {"commit": None, "dirty": None}
    # No git at all: the same, and a segment is still written.
    monkeypatch.setenv("PATH", str(tmp_path / "no_bin"))
    assert provenance.source_revision() == {"commit": None, "dirty": None}
    segment = provenance.segment({"step": 0, "epoch": 0}, "cpu", None, None)
    assert segment["source"] == {"commit": None, "dirty": None} and segment["dataset"] is None
    assert provenance.labels({"segments": [segment]}) == {
        "commits": ["unknown"],
        "machines": [provenance.cpu_model()],
        "datasets": ["none"],
    }


def test_source_revision_reads_the_checkout_without_writing_its_index(tmp_path):
    """A run's provenance never takes `.git/index.lock`: a training run killed or out of space
    while `git status` refreshed the index would leave the lock, and every later git command of
    the checkout would fail."""

    def git(*args: str) -> str:
        env = {
            "GIT_AUTHOR_NAME": "t",
            "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t",
            "GIT_COMMITTER_EMAIL": "t@t",
        }
        return subprocess.run(
            ["git", "-C", str(tmp_path), *args], check=True, capture_output=True, text=True, env=env
        ).stdout

    package = tmp_path / "lerobot_drail"
    package.mkdir()
    (package / "__init__.py").write_text("")
    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "one")
    index = tmp_path / ".git" / "index"
    before = index.read_bytes(), index.stat().st_mtime_ns
    os.utime(package / "__init__.py", ns=(1, 1))  # stale stat data: a plain `git status` rewrites the index
    revision = provenance.source_revision(package)
    assert revision == {"commit": git("rev-parse", "HEAD").strip(), "dirty": False}
    assert (index.read_bytes(), index.stat().st_mtime_ns) == before


def test_record_options_from_the_card(maze_dataset):
    command = card_command(maze_dataset)
    assert command is not None and command.startswith("lerobot-drail-convert --task=maze")
    assert command_options(
        "lerobot-drail-convert --task=maze --repo_id=me/maze --n_episodes=20 --seed=0 --coverage=0.5 "
        "--source=demos.pkl --flag=true"
    ) == {
        "task": "maze",
        "repo_id": "me/maze",
        "n_episodes": 20,
        "seed": 0,
        "coverage": 0.5,
        "source": "demos.pkl",
        "flag": True,
    }


def test_labels_of_a_resumed_run():
    record = {
        "segments": [
            {
                "source": {"commit": "a" * 40, "dirty": False},
                "machine": {"cpu": "CPU A"},
                "dataset": {"sha256": "1" * 64},
            },
            {
                "source": {"commit": "b" * 40, "dirty": True},
                "machine": {"cpu": "CPU B", "gpu": "H100"},
                "dataset": {"sha256": "1" * 64},
            },
        ]
    }
    assert provenance.labels(record) == {
        "commits": ["a" * 10, "b" * 10 + "-dirty"],
        "machines": ["CPU A", "H100"],
        "datasets": ["1" * 12],
    }
    # Begun before provenance was recorded, then resumed: its first steps are unknown.
    record["segments"][0]["started_at"] = {"env_steps": 2998272, "iteration": 732}
    assert provenance.labels(record)["commits"] == ["unknown", "a" * 10, "b" * 10 + "-dirty"]
    assert "| the start | not recorded" in "\n".join(provenance_section(record))
    record["segments"][0]["started_at"] = {"env_steps": 0, "iteration": 0}
    assert "not recorded" not in "\n".join(provenance_section(record))
    assert provenance.labels(None) == {
        "commits": ["unknown"],
        "machines": ["unknown"],
        "datasets": ["unknown"],
    }
