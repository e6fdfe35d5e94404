"""Publishing and loading checkpoints (local hub, offline Hugging Face Hub) and the
`lerobot-drail-eval` / `lerobot-drail-push` commands."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"

import json  # noqa: E402
from pathlib import Path  # noqa: E402

import factories  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from huggingface_hub import ModelCard  # noqa: E402

import lerobot_drail  # noqa: E402, F401
from lerobot_drail.io import repos  # noqa: E402
from lerobot_drail.policies.ppo.modeling_ppo import PPOPolicy  # noqa: E402
from lerobot_drail.publishing import hub  # noqa: E402
from lerobot_drail.runs.checkpoint import load_policy  # noqa: E402
from lerobot_drail.scripts import eval as eval_cmd  # noqa: E402
from lerobot_drail.scripts import push as push_cmd  # noqa: E402


@pytest.fixture(autouse=True)
def _offline(monkeypatch, tmp_path):
    import huggingface_hub.constants

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setenv(repos.HUB_ENV_VAR, str(tmp_path / "default_hub"))
    monkeypatch.chdir(tmp_path)


def make_run_checkpoint(root: Path, obs_dim: int = 6, task: str = "maze", seed: int = 0) -> PPOPolicy:
    return factories.make_run_checkpoint(root, obs_dim=obs_dim, task=task, seed=seed)


def fake_eval_info(pc_success: float = 42.0, task: str = "maze") -> dict:
    return {
        "per_task": [{"task_group": "drail_maze", "task_id": 0, "metrics": {"successes": [True, False]}}],
        "per_group": {},
        "overall": {
            "avg_sum_reward": 0.42,
            "avg_max_reward": 0.42,
            "pc_success": pc_success,
            "n_episodes": 50,
        },
        "eval_settings": {"task": task, "n_episodes": 50, "seed": 1000, "stochastic": True, "options": {}},
    }


def run_cli(main, argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    captured = capsys.readouterr()
    return exc.value.code or 0, captured.out, captured.err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


def tree(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*")) if path.exists() else []


# --- publish / load ----------------------------------------------------------------------------


def test_publish_local_and_load_back(tmp_path):
    original = make_run_checkpoint(tmp_path / "run")
    hub_dir = tmp_path / "hub"
    location = hub.publish_checkpoint(
        tmp_path / "run" / "checkpoints" / "last", "me/maze_drail", fake_eval_info(), hub_dir=hub_dir
    )
    repo = hub_dir / "me" / "maze_drail"
    assert Path(location) == repo
    files = tree(repo)
    assert {
        "config.json",
        "model.safetensors",
        "policy_preprocessor.json",
        "eval_info.json",
        "README.md",
    } <= set(files)
    assert "reward_model/config.json" in files
    assert not any(f.startswith("training_state") for f in files)
    assert [p.name for p in (hub_dir / "me").iterdir()] == ["maze_drail"]  # no temp folders left

    policy, _, _, ckpt_dir = load_policy("me/maze_drail", hub_dir=hub_dir)
    assert ckpt_dir == repo.resolve()
    assert policy.state_dict().keys() == original.state_dict().keys()
    for key, value in original.state_dict().items():
        assert torch.equal(policy.state_dict()[key], value), key
    assert PPOPolicy.from_pretrained(repo, strict=True) is not None  # from_pretrained(<repo>) works

    card = ModelCard.load(repo / "README.md")
    assert card.data.license == "apache-2.0" and card.data.library_name == "lerobot"
    assert card.data.pipeline_tag == "robotics"
    assert {"lerobot", "drail", "maze", "imitation-learning"} <= set(card.data.tags)
    assert card.data.datasets == ["lerobot_drail/maze_expert"]
    text = (repo / "README.md").read_text()
    assert "model-index:" in text and "pc_success" in text and "42.0" in text
    result = next(r for r in card.data.eval_results if r.metric_name == "pc_success")
    assert result.metric_value == 42.0 and result.dataset_name == "lerobot_drail/Maze-v0"
    assert "lerobot-drail-train --config=maze/drail --seed=0" in text
    assert "lerobot-drail-eval --policy.path=me/maze_drail" in text
    assert "stochastic" in text and "1000 .. 1049" in text


def test_published_card_shows_the_provenance(tmp_path):
    record = factories.provenance_record(("c0ffee" + "0" * 34, "beef" + "1" * 36), cpu="Test CPU")
    record["segments"][1]["source"]["dirty"] = True
    record["segments"][1]["machine"]["gpu"] = "NVIDIA H100"
    factories.make_run_checkpoint(tmp_path / "run", provenance=record)
    hub_dir = tmp_path / "hub"
    hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(), hub_dir=hub_dir)
    repo = hub_dir / "me" / "m"
    assert json.loads((repo / "provenance.json").read_text()) == record  # beside the model
    text = (repo / "README.md").read_text()
    assert "## Provenance" in text and "| From | Commit | Dirty | Versions | Machine | Dataset |" in text
    dataset = "`lerobot_drail/maze_expert`, sha256 `dddddddddddddddd` (100 episodes, 9000 frames)"
    versions = "lerobot_drail 0.1.0, lerobot 0.7.1, torch 2.8.0, python 3.12.1"
    assert f"| env step 0 | `c0ffee000000` | no | {versions} | Test CPU, 2 cores | {dataset} |" in text
    assert (
        f"| env step 1000 | `beef11111111` | yes | {versions} | NVIDIA H100 (Test CPU, 2 cores) | {dataset} |"
        in text
    )

    make_run_checkpoint(tmp_path / "old")  # a checkpoint from before provenance.json
    hub.publish_checkpoint(tmp_path / "old", "me/old", fake_eval_info(), hub_dir=hub_dir)
    assert not (hub_dir / "me" / "old" / "provenance.json").exists()
    assert "Not recorded" in (hub_dir / "me" / "old" / "README.md").read_text()


def test_republish_replaces_atomically(tmp_path, monkeypatch):
    make_run_checkpoint(tmp_path / "run")
    hub_dir = tmp_path / "hub"
    hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(10.0), hub_dir=hub_dir)
    hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(20.0), hub_dir=hub_dir)
    repo = hub_dir / "me" / "m"
    assert json.loads((repo / "eval_info.json").read_text())["overall"]["pc_success"] == 20.0

    def broken_stage(ckpt, staging, eval_info, card):
        (staging / "config.json").write_text("{}")
        raise OSError("disk full")

    monkeypatch.setattr(hub, "_stage_repo", broken_stage)
    with pytest.raises(OSError, match="disk full"):
        hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(30.0), hub_dir=hub_dir)
    assert json.loads((repo / "eval_info.json").read_text())["overall"]["pc_success"] == 20.0
    assert (repo / "model.safetensors").is_file()
    assert [p.name for p in (hub_dir / "me").iterdir()] == ["m"]


def test_publish_rejects_mismatched_eval_info(tmp_path):
    make_run_checkpoint(tmp_path / "run")
    with pytest.raises(ValueError, match="trained on 'maze'"):
        hub.publish_checkpoint(
            tmp_path / "run", "me/m", fake_eval_info(task="other"), hub_dir=tmp_path / "hub"
        )
    with pytest.raises(ValueError, match="unknown hub"):
        hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(), hub="s3")
    with pytest.raises(ValueError, match="invalid repo id"):
        hub.publish_checkpoint(tmp_path / "run", "../escape", fake_eval_info(), hub_dir=tmp_path / "hub")
    assert not (tmp_path / "hub").exists()


def test_hf_hub_offline_gives_a_clear_error(tmp_path):
    make_run_checkpoint(tmp_path / "run")
    with pytest.raises(hub.HubUnreachableError, match="offline.*--hub=local"):
        hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(), hub="hf")


def test_hf_hub_unreachable_gives_a_clear_error(tmp_path, monkeypatch):
    import huggingface_hub.constants

    make_run_checkpoint(tmp_path / "run")
    monkeypatch.delenv("HF_HUB_OFFLINE")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(huggingface_hub.constants, "ENDPOINT", "http://127.0.0.1:9")  # nothing listens
    monkeypatch.setenv("HF_TOKEN", "hf_dummy")
    with pytest.raises(hub.HubUnreachableError, match="cannot reach the Hugging Face Hub"):
        hub.publish_checkpoint(tmp_path / "run", "me/m", fake_eval_info(), hub="hf")


def test_resolve_pretrained(tmp_path):
    make_run_checkpoint(tmp_path / "run")
    folder = tmp_path / "run" / "checkpoints" / "last"
    assert repos.resolve_pretrained(str(folder)) == folder
    hub.publish_checkpoint(folder, "me/m", None, hub_dir=tmp_path / "hub")
    assert repos.resolve_pretrained("me/m", hub_dir=tmp_path / "hub") == tmp_path / "hub" / "me" / "m"
    with pytest.raises(repos.PretrainedNotFoundError, match="neither a folder nor a repo in the local hub"):
        repos.resolve_pretrained("me/unknown", hub_dir=tmp_path / "hub")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        repos.resolve_pretrained(str(tmp_path / "no" / "such" / "dir"))


def test_local_hub_dir_precedence(tmp_path, monkeypatch):
    monkeypatch.setenv(repos.HUB_ENV_VAR, str(tmp_path / "env_hub"))
    assert repos.local_hub_dir() == tmp_path / "env_hub"
    assert repos.local_hub_dir(tmp_path / "arg") == tmp_path / "arg"
    monkeypatch.delenv(repos.HUB_ENV_VAR)
    assert repos.local_hub_dir() == Path("~/.cache/lerobot_drail/hub").expanduser()


# --- commands ------------------------------------------------------------------------------------


def test_eval_then_push_commands(tmp_path, capsys):
    original = make_run_checkpoint(tmp_path / "run")
    ckpt = str(tmp_path / "run" / "checkpoints" / "last")
    out = tmp_path / "eval_out"
    code, stdout, err = run_cli(
        eval_cmd.main,
        [f"--policy.path={ckpt}", "--n_episodes=3", "--n_envs=3", f"--output_dir={out}"],
        capsys,
    )
    assert code == 0, err
    assert "success rate:" in stdout and "avg return:" in stdout and str(out / "eval_info.json") in stdout
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 3 and info["eval_settings"]["env_steps"] == 1000
    returns = info["per_task"][0]["metrics"]["sum_rewards"]
    assert f"min {min(returns):.1f}, max {max(returns):.1f}" in stdout
    step_copy = tmp_path / "run" / "checkpoints" / "000001000" / "eval_info.json"
    assert json.loads(step_copy.read_text()) == info

    hub_dir = tmp_path / "hub"
    code, stdout, err = run_cli(
        push_cmd.main, [f"--checkpoint={ckpt}", "--repo_id=me/maze_drail", f"--hub_dir={hub_dir}"], capsys
    )
    assert code == 0, err
    assert str(hub_dir / "me" / "maze_drail") in stdout and "load_policy" in stdout
    policy, _, _, _ = load_policy("me/maze_drail", hub_dir=hub_dir)
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in original.state_dict().items())
    assert f"{info['overall']['pc_success']}" in (hub_dir / "me" / "maze_drail" / "README.md").read_text()

    # The published repo evaluates by id; nothing is written into the hub.
    repo = hub_dir / "me" / "maze_drail"
    before = {f: (repo / f).read_bytes() for f in tree(repo) if (repo / f).is_file()}
    code, _, err = run_cli(
        eval_cmd.main,
        [
            "--policy.path=me/maze_drail",
            f"--hub_dir={hub_dir}",
            "--n_episodes=1",
            f"--output_dir={tmp_path / 'e2'}",
        ],
        capsys,
    )
    assert code == 0, err
    assert (tmp_path / "e2" / "eval_info.json").is_file()
    assert {f: (repo / f).read_bytes() for f in tree(repo) if (repo / f).is_file()} == before


def test_eval_command_config_file(tmp_path, capsys):
    make_run_checkpoint(tmp_path / "run")
    cfg = tmp_path / "eval.yaml"
    cfg.write_text(f"policy:\n  path: {tmp_path / 'run'}\nn_episodes: 5\nn_envs: 2\nseed: 3\n")
    out = tmp_path / "o"
    code, _, err = run_cli(
        eval_cmd.main, [f"--config_path={cfg}", "--n_episodes=2", f"--output_dir={out}"], capsys
    )
    assert code == 0, err
    settings = json.loads((out / "eval_info.json").read_text())["eval_settings"]
    assert settings["n_episodes"] == 2 and settings["seed"] == 3 and settings["n_envs"] == 2


def test_eval_command_bad_inputs(tmp_path, capsys):
    make_run_checkpoint(tmp_path / "run")
    make_run_checkpoint(tmp_path / "run16", obs_dim=16)
    no_task = tmp_path / "run_no_task"
    make_run_checkpoint(no_task)
    pretrained = no_task / "checkpoints" / "000001000" / "pretrained_model"
    (pretrained / "training_summary.json").unlink()
    (pretrained / "train_config.json").unlink()
    out = tmp_path / "out"
    run = str(tmp_path / "run")
    cases = [
        ([f"--policy.path={run}", "--task=nope"], ["unknown task 'nope'"]),
        ([f"--policy.path={tmp_path / 'missing'}"], ["does not exist"]),
        (["--policy.path=nobody/nothing"], ["neither a folder nor a repo in the local hub"]),
        (
            [f"--policy.path={tmp_path / 'run16'}", "--task=maze"],
            ["trained for task maze (obs dim 16)", "expects obs dim 6"],
        ),
        ([f"--policy.path={run}", "--task=maze_other"], ["unknown task"]),
        ([f"--policy.path={no_task}"], ["records no task", "--task="]),
        ([f"--policy.path={run}", "--n_episodes=abc"], ["n_episodes"]),
        ([f"--policy.path={run}", "--n_episodes=0"], ["--n_episodes must be >= 1"]),
        ([f"--policy.path={run}", "--options={foo: 1}"], ["unknown option(s) foo"]),
        ([f"--policy.path={run}", "--policy.device=cuda:7"], ["not available"]),
        ([], ["--policy.path is required"]),
    ]
    for argv, needles in cases:
        code, _, err = run_cli(eval_cmd.main, [*argv, f"--output_dir={out}"], capsys)
        assert_one_line_error(code, err, *needles)
    assert not out.exists()
    assert not (tmp_path / "run" / "checkpoints" / "000001000" / "eval_info.json").exists()
    assert not (tmp_path / "outputs").exists()


def test_eval_command_task_contradicting_checkpoint(tmp_path, capsys, monkeypatch):
    from lerobot_drail.tasks import registry

    maze = registry.get_task("maze")
    monkeypatch.setitem(
        registry._TASKS, "maze_copy", registry.TaskSpec(**{**maze.__dict__, "name": "maze_copy"})
    )
    make_run_checkpoint(tmp_path / "run")
    code, _, err = run_cli(
        eval_cmd.main,
        [f"--policy.path={tmp_path / 'run'}", "--task=maze_copy", f"--output_dir={tmp_path / 'o'}"],
        capsys,
    )
    assert_one_line_error(code, err, "--task=maze_copy contradicts", "trained on task maze")
    assert not (tmp_path / "o").exists()


def test_push_command_bad_inputs(tmp_path, capsys):
    make_run_checkpoint(tmp_path / "run")
    make_run_checkpoint(tmp_path / "evaluated")
    (tmp_path / "evaluated" / "checkpoints" / "000001000" / "eval_info.json").write_text(
        json.dumps(fake_eval_info())
    )
    (tmp_path / "bad.json").write_text("{not json")
    hub_dir = tmp_path / "hub"
    run, evaluated = str(tmp_path / "run"), str(tmp_path / "evaluated")
    cases = [
        ([f"--checkpoint={run}", "--repo_id=me/m"], ["no eval_info.json", "run lerobot-drail-eval"]),
        ([f"--checkpoint={tmp_path / 'missing'}", "--repo_id=me/m"], ["does not exist"]),
        ([f"--checkpoint={evaluated}", "--repo_id=me/m", "--hub=gitlab"], ["unknown hub 'gitlab'"]),
        ([f"--checkpoint={evaluated}", "--repo_id=no_slash"], ["invalid repo id"]),
        (
            [f"--checkpoint={evaluated}", "--repo_id=me/m", f"--eval_info={tmp_path / 'bad.json'}"],
            ["not valid JSON"],
        ),
        ([f"--checkpoint={evaluated}", "--repo_id=me/m", "--private=maybe"], ["private"]),
        (["--repo_id=me/m"], ["--checkpoint is required"]),
    ]
    for argv, needles in cases:
        code, _, err = run_cli(push_cmd.main, [*argv, f"--hub_dir={hub_dir}"], capsys)
        assert_one_line_error(code, err, *needles)
    assert not hub_dir.exists()

    code, _, err = run_cli(push_cmd.main, [f"--checkpoint={evaluated}", "--repo_id=me/m", "--hub=hf"], capsys)
    assert code != 0 and err.count("\n") == 1 and "--hub=local" in err and "Traceback" not in err


def test_card_gives_a_portable_training_command():
    from lerobot_drail.publishing.model_card import portable_command

    recorded = (
        "lerobot-drail-train --config_path=/elsewhere/sweep/configs/hand_rotate/drail.yaml --compile=true "
        "--seed=1 --output_dir=/elsewhere/sweep/outputs/run --progress=false --resume=true"
    )
    assert (
        portable_command(recorded) == "lerobot-drail-train --config=hand_rotate/drail --compile=true --seed=1"
    )
    own = "lerobot-drail-train --config_path=/home/me/configs/my_task.yaml --seed=2 --env_options='{a: 1}'"
    assert portable_command(own) == own  # not a packaged config: kept as typed


def test_card_puts_the_papers_figure_beside_the_evaluation_of_the_papers_setting():
    from lerobot_drail.publishing.model_card import render_model_card
    from lerobot_drail.tasks import get_task

    summary = {"task": "maze", "method": "drail", "policy_type": "ppo", "env_steps": 25_000_000, "seed": 1}
    info = fake_eval_info(90.0)
    info["eval_settings"]["options"] = get_task("maze").env_options(None)
    paper = "The paper (DRAIL, NeurIPS 2024, its table of converged results at its budgets): drail success rate 96.83 % ± 0.49"
    assert paper in render_model_card("me/m", summary, info)
    info["eval_settings"]["options"] = {**info["eval_settings"]["options"], "coverage": 0.25}
    assert "The paper" not in render_model_card("me/m", summary, info)  # not the main table's setting
    assert "The paper" not in render_model_card("me/m", {**summary, "method": "gail_gp"}, fake_eval_info())


def test_eval_of_a_task_judged_by_its_return_prints_no_success_rate(tmp_path, capsys):
    run = tmp_path / "run"
    make_run_checkpoint(run, obs_dim=10, task="gym:Reacher-v5")  # Reacher reports no success
    code, out, err = run_cli(
        eval_cmd.main, [f"--policy.path={run}", "--n_episodes=2", f"--output_dir={tmp_path / 'eval'}"], capsys
    )
    assert code == 0, err
    assert "success rate: n/a (the task is judged by its return)" in out
    assert "avg return:" in out
