"""The package works where pip puts it: the wheel ships configs/ and datasets_cards/, the commands
find them in the installed package (else in the repository), and `--config=<name>` names a
shipped config. The `packaging` test builds the wheel, installs it away from the repository and
runs convert -> train -> eval -> push from there (about 60 s of CPU time)."""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from lerobot_drail.io import package_files
from lerobot_drail.io.package_files import (
    UnknownConfigError,
    config_name,
    config_names,
    config_path,
    configs_dir,
    with_config_names,
)
from lerobot_drail.scripts import sweep as sweep_cmd
from lerobot_drail.scripts import train as train_cmd
from lerobot_drail.scripts._cli import RUN_CONFIGS, resolve_named_config

ROOT = Path(__file__).resolve().parents[1]
# What the wheel is built from (pyproject.toml's packages, its build hook and MANIFEST.in).
SOURCE_ITEMS = (
    "pyproject.toml",
    "README.md",
    "MANIFEST.in",
    "scripts/build_hooks.py",
    "lerobot_drail",
    "lerobot_policy_drail",
    "configs",
    "datasets_cards",
)


def run_cli(main, argv, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
        raise SystemExit(0)
    return exc.value.code, capsys.readouterr().err


def test_a_source_checkout_reads_the_repository_folders():
    assert configs_dir() == ROOT / "configs"
    assert package_files.cards_dir() == ROOT / "datasets_cards"
    names = config_names()
    assert {"maze/drail", "sine/drail", "walker/expert_ppo", "gym/expert_ppo", "gym/drail"} <= set(names)
    assert not any(name.startswith("sweeps/") for name in names)
    assert "sweeps/main" in config_names(sweeps=True)
    assert config_path("maze/drail") == config_path("maze/drail.yaml") == ROOT / "configs/maze/drail.yaml"


def test_the_installed_copy_comes_first(tmp_path, monkeypatch):
    shipped = tmp_path / "package_data"
    (shipped / "configs" / "toy").mkdir(parents=True)
    (shipped / "configs" / "toy" / "ppo.yaml").write_text("task: sine\n")
    monkeypatch.setattr(package_files, "PACKAGE_DATA", shipped)
    assert configs_dir() == shipped / "configs" and config_names() == ["toy/ppo"]
    assert package_files.cards_dir() == ROOT / "datasets_cards"  # not shipped there: the repository's


def test_named_configs_on_the_command_line(capsys):
    assert resolve_named_config(["--config=sine/drail", "--seed=2"], RUN_CONFIGS) == [
        f"--config_path={ROOT / 'configs/sine/drail.yaml'}",
        "--seed=2",
    ]
    assert resolve_named_config(["--config", "sine/drail"], RUN_CONFIGS)[0].endswith("sine/drail.yaml")
    assert resolve_named_config(["--seed=2"], RUN_CONFIGS) == ["--seed=2"]
    with pytest.raises(UnknownConfigError, match="available: ant_reach/bc, "):
        config_path("maze/nope")

    code, err = run_cli(train_cmd.main, ["--config=maze/nope"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: unknown config 'maze/nope'") and "maze/drail, maze/gail" in err
    code, err = run_cli(
        train_cmd.main, ["--config=maze/drail", "--config_path=configs/maze/drail.yaml"], capsys
    )
    assert code == 2 and "not both" in err
    code, err = run_cli(sweep_cmd.main, ["--config=maze/drail"], capsys)
    assert code == 2 and err.startswith("error: unknown sweep config 'maze/drail'") and "sweeps/main" in err


def test_sweep_run_configs_fall_back_on_the_shipped_ones(tmp_path):
    from lerobot_drail.sweep.grid import find_config

    assert find_config(tmp_path, "configs/maze/drail.yaml") == ROOT / "configs/maze/drail.yaml"
    (tmp_path / "configs" / "maze").mkdir(parents=True)
    (tmp_path / "configs" / "maze" / "drail.yaml").write_text("task: maze\n")
    assert find_config(tmp_path, "configs/maze/drail.yaml") == tmp_path / "configs/maze/drail.yaml"
    assert find_config(tmp_path, "mine/drail.yaml") == tmp_path / "mine/drail.yaml"  # absent: as given


def test_recorded_commands_name_the_shipped_config():
    path = str(ROOT / "configs/maze/drail.yaml")
    assert config_name(path) == "maze/drail" and config_name("configs/maze/drail.yaml") is None
    assert with_config_names([f"--config_path={path}", "--seed=1"]) == ["--config=maze/drail", "--seed=1"]
    assert with_config_names(["--config_path=configs/maze/drail.yaml"]) == [
        "--config_path=configs/maze/drail.yaml"
    ]


@pytest.mark.packaging
@pytest.mark.skipif(
    importlib.util.find_spec("pip") is None, reason="needs pip to build and install the wheel"
)
def test_the_wheel_works_outside_the_repository(tmp_path):
    src, dist, site, work = (tmp_path / name for name in ("src", "dist", "site", "work"))
    for item in SOURCE_ITEMS:
        target = src / item
        target.parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / item).is_dir():
            shutil.copytree(ROOT / item, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / item, target)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(dist), str(src)],
        check=True,
        cwd=tmp_path,
    )
    (wheel,) = dist.glob("*.whl")
    shipped = zipfile.ZipFile(wheel).namelist()
    assert "lerobot_drail/package_data/configs/sine/drail.yaml" in shipped
    assert "lerobot_drail/package_data/configs/sweeps/main.yaml" in shipped
    assert "lerobot_drail/package_data/datasets_cards/sine.md" in shipped
    assert not any(name.startswith("scripts/") for name in shipped)
    subprocess.run(
        [*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)], check=True
    )

    work.mkdir()
    env = {
        **os.environ,
        "PYTHONPATH": str(site),  # the installed copy only: the repository is not importable
        "HF_HUB_OFFLINE": "1",
        "HF_LEROBOT_HOME": str(tmp_path / "lerobot_home"),
        "LEROBOT_DRAIL_HUB": str(tmp_path / "hub"),
        "MUJOCO_GL": "egl",
    }

    def command(name: str, *args: str) -> subprocess.CompletedProcess:
        proc = subprocess.run(
            [sys.executable, str(site / "bin" / name), *args],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,  # generous: a busy machine can starve it for minutes
        )
        assert proc.returncode == 0, f"{name} {' '.join(args)}:\n{proc.stdout}\n{proc.stderr}"
        return proc

    # Outside the package there is no configs/ or datasets_cards/ to fall back on: what the
    # commands read comes from the installed package.
    assert not (site / "configs").exists() and not (site / "datasets_cards").exists()
    dataset = tmp_path / "sine_expert"
    command("lerobot-drail-convert", "--task=sine", "--n_episodes=2", f"--root={dataset}")
    assert "Scripted-expert demonstrations for the **Sine** toy task" in (dataset / "README.md").read_text()

    run = tmp_path / "run"
    command(
        "lerobot-drail-train",
        "--config=sine/drail",
        f"--dataset.root={dataset}",
        f"--output_dir={run}",
        "--total_env_steps=256",
        "--ppo.n_envs=2",
        "--ppo.n_minibatches=2",
        "--eval.n_episodes=2",
        "--eval.n_envs=2",
        "--progress=false",
    )
    last = run / "checkpoints" / "last"
    # The run recorded the installed package's config file (its name, written back from its path).
    summary = json.loads((last / "pretrained_model" / "training_summary.json").read_text())
    assert summary["command"].startswith("lerobot-drail-train --config=sine/drail ")

    eval_dir = tmp_path / "eval"
    command(
        "lerobot-drail-eval",
        f"--policy.path={last}",
        "--n_episodes=2",
        "--n_envs=2",
        f"--output_dir={eval_dir}",
    )
    assert json.loads((eval_dir / "eval_info.json").read_text())["overall"]["n_episodes"] == 2

    command("lerobot-drail-push", f"--checkpoint={last}", "--repo_id=me/sine_drail")
    published = tmp_path / "hub" / "me" / "sine_drail"
    assert "model-index" in (published / "README.md").read_text()
    assert (published / "model.safetensors").is_file()
    assert sorted(p.name for p in work.iterdir()) == []  # nothing written into the working folder


def test_commands_drop_torchs_cuda_toolkit_notice_and_nothing_else(caplog):
    from lerobot_drail.scripts._cli import run_cli as run_command

    torch_logger = logging.getLogger("torch.utils.cpp_extension")

    def command() -> None:
        torch_logger.warning("No CUDA runtime is found, using CUDA_HOME='%s'", "/usr/local")
        torch_logger.warning("Error checking compiler version for %s", "c++")

    with caplog.at_level(logging.WARNING, logger="torch.utils.cpp_extension"):
        run_command(command, [])
    messages = [record.getMessage() for record in caplog.records]
    assert messages == ["Error checking compiler version for c++"]
