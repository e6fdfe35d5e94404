# The AntReach expert: PPO on the task's dense reward (reward_model: null), no demonstrations:
# speed toward the goal - 0.05 |a|^2 + 10 on success (lerobot_drail/tasks/ant.py). Trained and
# evaluated at the demonstration level (noise 0.00); 16 envs x 250 steps (5 episodes each) per
# iteration.
task: ant_reach
total_env_steps: 10000000
seed: 1
reward_model: null
env_options: {noise: 0.0, end_on_success: true, contact_forces: true}   # as the expert was trained: episodes end on success, live contact forces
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
  n_steps: 250
  n_epochs: 10
  n_minibatches: 8
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0
  normalize_env_reward: true
  env_reward_clip: 10.0
eval:
  n_episodes: 50
  n_envs: 10
  seed: 1000
  every_env_steps: 250000
save_every_env_steps: 250000
