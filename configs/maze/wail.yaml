# WAIL on Maze with the paper's hyperparameters (appendix tables; method-facts sections 2, 3).
task: maze
total_env_steps: 25000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.00001      # eta_pi, decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: wail
  # The original's critic (rlf InjectNet, no sigmoid): a tanh input layer, then discrim-depth
  # (the default 4) tanh layers, a linear output; the paper's table counts 5 hidden layers.
  hidden_dims: [64, 64, 64, 64, 64]
  optimizer: rmsprop
  learning_rate: 0.00001    # eta_phi, constant
  epsilon: 0.0              # no transport regulariser on Maze
  batch_size: 128
  normalize_reward: false   # reward = D
  reward_offset: 0.0
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 5
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0001
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 1000000
