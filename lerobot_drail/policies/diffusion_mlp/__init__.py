from lerobot_drail.policies.diffusion_mlp.configuration_diffusion_mlp import DiffusionMLPConfig

__all__ = ["DiffusionMLPConfig"]
