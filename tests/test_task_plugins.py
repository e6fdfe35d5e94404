"""Tasks from other installed packages: the entry-point group `lerobot_drail.tasks`, and the
example package examples/lerobot_drail_example_task installed and used by the commands."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import types
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from lerobot_drail.tasks import plugins, registry
from lerobot_drail.tasks.sine import SINE

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "lerobot_drail_example_task"


@pytest.fixture
def plugin_module(monkeypatch):
    """A module of plugin objects, importable by entry points, and a registry of our own."""
    import dataclasses

    module = types.ModuleType("fake_task_plugin")
    module.ONE = dataclasses.replace(SINE, name="plugin_one", gym_id="fake/One-v0", env_type="fake_one")
    module.make_two = lambda: [dataclasses.replace(SINE, name=f"plugin_two_{k}") for k in "ab"]
    module.TAKEN = SINE  # the name "sine" exists

    def registers_itself() -> None:
        registry.register_task(dataclasses.replace(SINE, name="plugin_self"))

    def broken():
        raise RuntimeError("no simulator here")

    module.registers_itself, module.broken, module.NOT_A_TASK = registers_itself, broken, 42
    monkeypatch.setitem(sys.modules, "fake_task_plugin", module)
    monkeypatch.setattr(registry, "_TASKS", dict(registry._TASKS))
    monkeypatch.setattr(plugins, "PLUGIN_TASKS", {})
    return module


def test_plugins_register_their_tasks_and_a_broken_one_is_skipped_with_a_warning(
    plugin_module, monkeypatch, caplog
):
    names = ["ONE", "make_two", "registers_itself", "TAKEN", "broken", "NOT_A_TASK"]
    points = [
        EntryPoint(name.lower(), f"fake_task_plugin:{name}", plugins.ENTRY_POINT_GROUP) for name in names
    ]
    monkeypatch.setattr(plugins, "entry_points", lambda group: [p for p in points if p.group == group])
    with caplog.at_level(logging.WARNING, logger=plugins.__name__):
        found = plugins.load_task_plugins()
    assert sorted(found) == ["plugin_one", "plugin_self", "plugin_two_a", "plugin_two_b"]
    assert registry.get_task("plugin_one").gym_id == "fake/One-v0"
    assert plugins.PLUGIN_TASKS["plugin_one"].endswith("(one = fake_task_plugin:ONE)")
    warnings = "\n".join(r.getMessage() for r in caplog.records)
    assert "skipped task 'sine'" in warnings and "a task of that name exists" in warnings
    assert "(broken = fake_task_plugin:broken): RuntimeError: no simulator here" in warnings
    assert "loads a int, not a TaskSpec" in warnings
    assert registry.get_task("sine") is SINE


FLOW = """
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
from lerobot_drail.tasks import get_task, task_names
from lerobot_drail.tasks.plugins import PLUGIN_TASKS
from lerobot_drail.scripts import convert, eval as eval_cmd, train
assert "example_reach" in task_names(), task_names()
convert.main(["--task=example_reach", "--n_episodes=20", f"--root={out / 'demos'}"])
train.main([
    f"--config_path={sys.argv[2]}", f"--dataset.root={out / 'demos'}", f"--output_dir={out / 'run'}",
    "--total_env_steps=1024", "--eval.n_episodes=10", "--progress=false",
])
eval_cmd.main([f"--policy.path={out / 'run'}", "--n_episodes=10", f"--output_dir={out / 'eval'}"])
print("PLUGIN", json.dumps({"origin": PLUGIN_TASKS["example_reach"], "horizon": get_task("example_reach").horizon}))
"""


@pytest.mark.packaging
def test_the_installed_example_package_adds_a_task_every_command_finds(tmp_path):
    """pip installs the example (offline, into a folder); a fresh interpreter with it on the path
    finds `example_reach` with no flag, records its expert, trains DRAIL briefly and evaluates."""
    source = tmp_path / "src"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    site = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index"]
    subprocess.run([*pip, "--quiet", "--target", str(site), str(source)], check=True, cwd=tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)]), "HF_HUB_OFFLINE": "1"}
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-c", FLOW, str(out), str(EXAMPLE / "configs" / "drail.yaml")],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(line for line in proc.stdout.splitlines() if line.startswith("PLUGIN "))
    facts = json.loads(line.removeprefix("PLUGIN "))
    assert facts["origin"].startswith(
        "lerobot_drail_example_task (example_reach = lerobot_drail_example_task:REACH)"
    )
    assert facts["horizon"] == 30
    assert "expert success rate: 1.000" in proc.stdout
    summary = json.loads(
        (out / "run" / "checkpoints" / "last" / "pretrained_model" / "training_summary.json").read_text()
    )
    assert summary["task"] == "example_reach" and summary["method"] == "drail"
    assert (
        json.loads((out / "eval" / "eval_info.json").read_text())["eval_settings"]["task"] == "example_reach"
    )
