# WAIL on AntReach with the paper's hyperparameters (appendix tables; method-facts sections 1-3).
# Expert data: about 10000 transitions of successful episodes at noise 0.00 (lerobot-drail-convert --task=ant_reach); training and evaluation at the task's train_options (noise 0.03).
task: ant_reach
dataset:
  # A random half of the (trimmed) expert transitions, drawn with the run seed: the original
  # run configs' traj-frac 0.5 (configs/ant/0.03/*.yaml in NVlabs/DRAIL).
  fraction: 0.5
total_env_steps: 10000000
seed: 1
policy:
  type: ppo
  hidden_dims: [256, 256]
  optimizer_lr: 0.0001      # eta_pi, decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: wail
  # The original's critic (rlf InjectNet, no sigmoid): a tanh input layer, then discrim-depth
  # (the default 4) tanh layers, a linear output; the paper's table counts 5 hidden layers.
  hidden_dims: [64, 64, 64, 64, 64]
  optimizer: rmsprop
  learning_rate: 1e-05      # eta_phi, constant
  epsilon: 0.01    # L2 transport regulariser (architecture table and method-facts agree)
  batch_size: 128
  normalize_reward: true    # the task's DRAIL choice (the paper leaves the baselines open)
  reward_offset: 0.0    # none
ppo:
  n_envs: 32
  n_steps: 500
  n_epochs: 10
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.001
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 500000
