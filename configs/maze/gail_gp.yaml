# GAIL-GP on Maze with the paper's hyperparameters (appendix tables; method-facts sections 2, 3):
# GAIL (same learning rates) plus a gradient penalty of weight 1 on the whole discriminator input.
task: maze
total_env_steps: 25000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.0001       # eta_pi, decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: gail_gp
  # As the original ran it on Maze (its code's discriminator, not the appendix table): a 64-wide
  # input layer plus 4 tanh layers of 64, i.e. 5 hidden layers of 64.
  hidden_dims: [64, 64, 64, 64, 64]
  learning_rate: 0.001      # eta_phi, constant
  batch_size: 128
  normalize_reward: false   # Maze uses the raw reward (the logit)
  reward_offset: 0.0
  gradient_penalty: 1.0
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 10              # the original's Maze GAIL runs use 10 PPO epochs (configs/maze/50/gail.yaml)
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
