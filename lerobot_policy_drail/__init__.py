import lerobot_drail  # noqa: F401  (registers lerobot_drail's policies, reward models and envs)
