from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig

__all__ = ["PPOConfig"]
