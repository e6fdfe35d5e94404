from lerobot_drail.rewards.drail.configuration_drail import DrailConfig

__all__ = ["DrailConfig"]
