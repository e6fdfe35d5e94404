from lerobot_drail.rewards.gail.configuration_gail import GAILConfig, GAILGPConfig

__all__ = ["GAILConfig", "GAILGPConfig"]
