# DRAIL on the example package's task (examples/lerobot_drail_example_task), e.g.
#   lerobot-drail-convert --task=example_reach --root=outputs/datasets/example_reach
#   lerobot-drail-train --config_path=examples/lerobot_drail_example_task/configs/drail.yaml --dataset.root=outputs/datasets/example_reach
task: example_reach
total_env_steps: 200000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.0003      # decayed linearly to 0
  optimizer_eps: 1.0e-05
  grad_clip_norm: 0.5
  stochastic_eval: false
reward_model:
  type: drail
  hidden_dims: [128, 128]
  label_dim: 10
  learning_rate: 0.001
  batch_size: 128
  normalize_reward: true
  reward_offset: 0.0
ppo:
  n_envs: 8
  n_steps: 64
  n_epochs: 5
  n_minibatches: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0
eval:
  n_episodes: 50
  n_envs: 10
  seed: 1000
  every_env_steps: 50000
save_every_env_steps: 50000
