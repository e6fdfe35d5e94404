"""Pre/post-processors of the BC policy: MEAN_STD states from the dataset stats, raw actions."""

from __future__ import annotations

from lerobot.processor.factory import make_default_pre_post_processors

from lerobot_drail.policies.bc.configuration_bc import BCConfig


def make_bc_pre_post_processors(config: BCConfig, dataset_stats=None, **kwargs):
    return make_default_pre_post_processors(config, dataset_stats)
