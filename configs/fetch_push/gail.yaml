# GAIL on FetchPush with the paper's hyperparameters (appendix tables; method-facts sections 2, 3).
# Expert data at noise level 1.00 (lerobot-drail-convert --task=fetch_push); training and
# evaluation at the task's train_options (noise 1.50, the main results).
task: fetch_push
total_env_steps: 5000000
seed: 1
policy:
  type: ppo
  hidden_dims: [256, 256]
  optimizer_lr: 0.0001      # eta_pi, decayed linearly to 0 (the original run config: lr 1e-4)
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: gail
  # The original's discriminator (rlf InjectNet): a tanh input layer, then discrim-depth
  # (the default 4) tanh layers, a linear output; the paper's table counts 5 hidden layers.
  hidden_dims: [64, 64, 64, 64, 64]
  learning_rate: 0.000008    # eta_phi, constant
  batch_size: 128
  normalize_reward: true    # FetchPush: divided by the running return std (method-facts states it for DRAIL; the paper leaves the baselines open, we use the task's choice)
  reward_offset: 0.0
  # gradient_penalty defaults to 0 for type gail (1.0 for gail_gp, see gail_gp.yaml)
ppo:
  n_envs: 32
  n_steps: 128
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
  every_env_steps: 500000
save_every_env_steps: 500000
