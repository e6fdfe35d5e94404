"""Publishing datasets: local hub round trip, Hugging Face Hub errors and card handling."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from lerobot_drail.data.load import load_expert_transitions
from lerobot_drail.io import repos
from lerobot_drail.publishing import hub
from lerobot_drail.scripts import push as push_cmd


@pytest.fixture(autouse=True)
def _offline(monkeypatch, tmp_path):
    import huggingface_hub.constants

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setenv(repos.HUB_ENV_VAR, str(tmp_path / "default_hub"))
    monkeypatch.chdir(tmp_path)


def run_cli(argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        push_cmd.main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code or 0, captured.out, captured.err


def files(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_local_hub_round_trip(tmp_path, capsys, maze_dataset, maze_task):
    hub_dir = tmp_path / "hub"
    code, out, err = run_cli(
        [f"--dataset={maze_dataset}", "--repo_id=me/maze_demos", f"--hub_dir={hub_dir}"], capsys
    )
    assert code == 0, err
    repo = hub_dir / "datasets" / "me" / "maze_demos"
    assert str(repo) in out and "LeRobotDataset('me/maze_demos'" in out
    assert [p.name for p in (hub_dir / "datasets" / "me").iterdir()] == ["maze_demos"]  # no temp folder

    # LeRobot loads it offline from the published folder, and so does our loader.
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("me/maze_demos", root=repo)
    original = load_expert_transitions(maze_dataset, trim_at_success=False)
    assert ds.num_frames == len(original) and ds.num_episodes == original.n_episodes
    assert torch.equal(ds[5]["observation.state"], original.obs[5])
    published = load_expert_transitions(repo, task=maze_task, trim_at_success=False)
    assert torch.equal(published.obs, original.obs) and torch.equal(published.actions, original.actions)
    assert torch.equal(published.episode_index, original.episode_index)

    # The card is ours (from datasets_cards/maze.md), renamed to the published repo id.
    card = (repo / "README.md").read_text()
    assert card.startswith("---\nlicense: apache-2.0")
    assert "# me/maze_demos" in card and 'LeRobotDataset("me/maze_demos")' in card
    assert "test/maze_expert" not in card
    assert "Scripted-expert demonstrations for the **Maze** task" in card
    # Everything else is an exact copy; the source folder is unchanged.
    src, dst = files(maze_dataset), files(repo)
    assert set(src) == set(dst)
    assert all(src[f] == dst[f] for f in src if f != "README.md")


def test_republish_replaces_and_failure_keeps_the_old_copy(tmp_path, monkeypatch, maze_dataset):
    hub_dir = tmp_path / "hub"
    hub.publish_dataset(maze_dataset, "me/d", hub_dir=hub_dir)
    repo = hub_dir / "datasets" / "me" / "d"
    before = files(repo)
    hub.publish_dataset(maze_dataset, "me/d", hub_dir=hub_dir)
    assert files(repo) == before

    def broken_copy(src, dst):
        (Path(dst) / "meta").mkdir(parents=True)
        raise OSError("disk full")

    monkeypatch.setattr(hub, "_copy_tree_files", broken_copy)
    with pytest.raises(OSError, match="disk full"):
        hub.publish_dataset(maze_dataset, "me/d", hub_dir=hub_dir)
    assert files(repo) == before
    assert [p.name for p in (hub_dir / "datasets" / "me").iterdir()] == ["d"]


def test_bad_inputs_give_one_line_errors(tmp_path, capsys, maze_dataset):
    no_card = tmp_path / "no_card"
    shutil.copytree(maze_dataset, no_card)
    (no_card / "README.md").unlink()
    not_dataset = tmp_path / "plain"
    not_dataset.mkdir()
    hub_dir = tmp_path / "hub"
    cases = [
        ([f"--dataset={tmp_path / 'missing'}", "--repo_id=me/d"], ["does not exist"]),
        ([f"--dataset={not_dataset}", "--repo_id=me/d"], ["not a LeRobot v3 dataset"]),
        ([f"--dataset={no_card}", "--repo_id=me/d"], ["no README.md dataset card"]),
        ([f"--dataset={maze_dataset}", "--repo_id=bad"], ["invalid repo id"]),
        ([f"--dataset={maze_dataset}"], ["--repo_id is required"]),
        ([f"--dataset={maze_dataset}", "--repo_id=me/d", "--hub=s3"], ["unknown hub 's3'"]),
        ([f"--dataset={maze_dataset}", "--repo_id=me/d", "--checkpoint=x"], ["not both"]),
        ([f"--dataset={maze_dataset}", "--repo_id=me/d", "--eval_info=e.json"], ["--eval_info applies"]),
    ]
    for argv, needles in cases:
        code, _, err = run_cli([*argv, f"--hub_dir={hub_dir}"], capsys)
        lines = [line for line in err.strip().splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (argv, err)
        for needle in needles:
            assert needle in lines[0], (argv, lines[0])
    assert not hub_dir.exists()


def test_hf_hub_offline_gives_a_clear_error(tmp_path, capsys, maze_dataset):
    code, out, err = run_cli([f"--dataset={maze_dataset}", "--repo_id=me/d", "--hub=hf"], capsys)
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "cannot reach the Hugging Face Hub (offline)" in err and "--hub=local" in err
    assert not (tmp_path / "default_hub").exists()


def test_hf_hub_unreachable_uploads_nothing(tmp_path, monkeypatch, maze_dataset):
    import huggingface_hub.constants
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    monkeypatch.delenv("HF_HUB_OFFLINE")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(huggingface_hub.constants, "ENDPOINT", "http://127.0.0.1:9")  # nothing listens
    monkeypatch.setenv("HF_TOKEN", "hf_dummy")
    pushed = []
    monkeypatch.setattr(LeRobotDataset, "push_to_hub", lambda self, **kw: pushed.append(kw))
    with pytest.raises(hub.HubUnreachableError, match="cannot reach the Hugging Face Hub"):
        hub.publish_dataset(maze_dataset, "me/d", hub="hf")
    assert pushed == []  # the repo could not be created, so LeRobot's push never started


def test_hf_push_goes_through_lerobot_then_our_card(monkeypatch, maze_dataset):
    """The HF path with the network replaced by a recorder: LeRobot's push first, our card after
    it, then the version tag on that commit."""
    import huggingface_hub
    import huggingface_hub.constants
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    monkeypatch.delenv("HF_HUB_OFFLINE")
    calls: list[tuple] = []

    class FakeApi:
        def create_repo(self, repo_id, repo_type, private, exist_ok):
            calls.append(("create_repo", repo_id, repo_type))
            return f"https://huggingface.co/datasets/{repo_id}"

        def upload_file(self, path_or_fileobj, path_in_repo, repo_id, repo_type, commit_message):
            calls.append(("upload_file", path_in_repo, repo_type, path_or_fileobj.decode()))

        def delete_tag(self, repo_id, tag, repo_type):
            calls.append(("delete_tag", tag))

        def create_tag(self, repo_id, tag, repo_type):
            calls.append(("create_tag", tag))

    def fake_push(self, **kwargs):
        calls.append(("lerobot_push", self.repo_id, str(self.root), kwargs["tag_version"]))

    monkeypatch.setattr(huggingface_hub, "HfApi", FakeApi)
    monkeypatch.setattr(LeRobotDataset, "push_to_hub", fake_push)
    url = hub.publish_dataset(maze_dataset, "me/maze_demos", hub="hf")
    assert url == "https://huggingface.co/datasets/me/maze_demos"
    names = [c[0] for c in calls]
    assert names == ["create_repo", "lerobot_push", "upload_file", "delete_tag", "create_tag"]
    assert calls[1] == ("lerobot_push", "me/maze_demos", str(maze_dataset), False)
    _, path_in_repo, repo_type, card = calls[2]
    assert (path_in_repo, repo_type) == ("README.md", "dataset")
    assert "# me/maze_demos" in card and "Scripted-expert demonstrations" in card
    assert calls[-1] == ("create_tag", "v3.0")


def test_dataset_by_repo_id_in_lerobot_home(tmp_path, monkeypatch, maze_dataset):
    import lerobot.utils.constants

    home = tmp_path / "lerobot_home"
    shutil.copytree(maze_dataset, home / "lerobot_drail" / "maze_expert")
    monkeypatch.setattr(lerobot.utils.constants, "HF_LEROBOT_HOME", home)
    location = hub.publish_dataset("lerobot_drail/maze_expert", "me/m", hub_dir=tmp_path / "hub")
    assert Path(location) == tmp_path / "hub" / "datasets" / "me" / "m"
    assert "# me/m" in (Path(location) / "README.md").read_text()
    with pytest.raises(FileNotFoundError, match="neither a folder nor a dataset in"):
        hub.publish_dataset("lerobot_drail/other", "me/m", hub_dir=tmp_path / "hub")
