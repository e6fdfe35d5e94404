"""Pre/post-processors of the PPO policy: identity normalisation (the model normalises itself)."""

from __future__ import annotations

from lerobot.processor.factory import make_default_pre_post_processors

from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig


def make_ppo_pre_post_processors(config: PPOConfig, dataset_stats=None, **kwargs):
    return make_default_pre_post_processors(config, dataset_stats)
