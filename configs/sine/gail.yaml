# GAIL on the Sine toy (paper section "Reward function visualization"; method-facts sections 2, 3, 4).
# The paper's appendix tables have no Sine column: values marked "open" are not given by the paper
# and follow its Maze column (the other low-dimensional task).
task: sine
total_env_steps: 5000000    # the paper's Sine budget; a reward-map run can be much shorter
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]     # open (Maze: 2 hidden layers of 64)
  optimizer_lr: 0.0001      # eta_pi, decayed linearly to 0 (open; Maze value)
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: gail
  hidden_dims: [64, 64]     # tanh MLP of width 64 (method-facts); depth open (Maze: 2 hidden layers)
  learning_rate: 0.001      # eta_phi, constant (open; Maze value)
  batch_size: 128
  # The reward-return normalisation is listed for DRAIL on Sine; the same is used here so that
  # only the discriminator differs between the two runs (open for GAIL).
  normalize_reward: true
  reward_offset: 0.0
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 5               # open (Maze: 5)
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0001      # open (Maze: 1e-4)
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 1000000
