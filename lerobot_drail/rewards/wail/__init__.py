from lerobot_drail.rewards.wail.configuration_wail import WAILConfig

__all__ = ["WAILConfig"]
