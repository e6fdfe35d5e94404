# The Walker expert: PPO on Walker2d-v5's own reward (reward_model: null), no demonstrations.
# Standard MuJoCo PPO settings (lr 3e-4 decayed to 0, GAE 0.95, clip 0.2, observation and
# return-std reward normalisation) with wider networks and more parallel envs than CleanRL's,
# so one iteration is one batched rollout of 16 x 256 steps.
task: walker
total_env_steps: 20000000
seed: 1
reward_model: null
policy:
  type: ppo
  hidden_dims: [256, 256]
  activation: tanh
  init_log_std: -0.5
  optimizer_lr: 0.0003
  optimizer_eps: 1.0e-05
  grad_clip_norm: 0.5
  stochastic_eval: false    # the expert demonstrates with its mean action
ppo:
  n_envs: 16
  n_steps: 256
  n_epochs: 10
  n_minibatches: 16
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0
  normalize_env_reward: true
  env_reward_clip: 10.0
eval:
  n_episodes: 10
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 500000
