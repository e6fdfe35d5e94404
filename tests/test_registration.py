"""LeRobot finds the extension on its own: distribution name, plugin discovery, registries."""

import importlib.metadata
import subprocess
import sys


def test_distribution_name_matches_lerobot_plugin_prefix():
    dist = importlib.metadata.distribution("lerobot_policy_drail")
    assert dist.metadata["Name"] == "lerobot_policy_drail"
    scripts = {ep.name for ep in dist.entry_points if ep.group == "console_scripts"}
    assert {
        "lerobot-drail-convert",
        "lerobot-drail-train",
        "lerobot-drail-eval",
        "lerobot-drail-push",
    } <= scripts


def test_lerobot_plugin_discovery_registers_everything():
    # A fresh interpreter that only runs LeRobot's own discovery, as lerobot-train/-eval do.
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "from lerobot.configs.policies import PreTrainedConfig\n"
        "from lerobot.configs import RewardModelConfig\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "assert 'ppo' not in PreTrainedConfig.get_known_choices()\n"
        "register_third_party_plugins()\n"
        "assert 'ppo' in PreTrainedConfig.get_known_choices()\n"
        "assert 'drail' in RewardModelConfig.get_known_choices()\n"
        "assert 'drail_maze' in EnvConfig.get_known_choices()\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("ok")
