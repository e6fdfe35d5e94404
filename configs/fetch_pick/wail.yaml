# WAIL on FetchPick with the paper's hyperparameters (appendix tables; method-facts sections 2, 3).
# Expert data at noise level 1.00 (lerobot-drail-convert --task=fetch_pick); training and
# evaluation at the task's train_options (noise 1.50, the main results).
task: fetch_pick
total_env_steps: 25000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.0005      # eta_pi, decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: wail
  # The original's critic (rlf InjectNet, no sigmoid): a tanh input layer, then discrim-depth
  # (3 in the run config) tanh layers, a linear output; the paper's table counts 4 hidden layers.
  hidden_dims: [64, 64, 64, 64]
  optimizer: rmsprop
  learning_rate: 0.0001    # eta_phi, constant
  epsilon: 0.0       # no transport regulariser on FetchPick
  batch_size: 128
  normalize_reward: false   # FetchPick uses the raw reward
  reward_offset: 0.0
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 10              # the original run config (configs/pick/1.50): num-epochs 10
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
