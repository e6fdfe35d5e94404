"""Training: the run's configuration (`config`: `TrainConfig`), the PPO core (`ppo`, `rollout`),
the online adversarial / RL loop (`online`), the offline loop (`offline`) and the harness both
run in (`run`)."""
