from lerobot_drail.rewards.diffail.configuration_diffail import DiffAILConfig

__all__ = ["DiffAILConfig"]
