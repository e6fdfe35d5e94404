"""Pre/post-processors of the diffusion policy: MEAN_STD states from the dataset stats, raw actions."""

from __future__ import annotations

from lerobot.processor.factory import make_default_pre_post_processors

from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig


def make_diffusion_mlp_pre_post_processors(config: DiffusionMLPConfig, dataset_stats=None, **kwargs):
    return make_default_pre_post_processors(config, dataset_stats)
