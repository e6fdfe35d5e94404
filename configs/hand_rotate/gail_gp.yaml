# GAIL-GP on HandRotate with the paper's hyperparameters (appendix tables; method-facts sections 1-3).
# Expert data: about 10000 transitions of successful episodes at noise 1.00 (lerobot-drail-convert --task=hand_rotate); training at the task's train_options.
task: hand_rotate
total_env_steps: 5000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.0001      # eta_pi, decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: gail_gp
  # The original's discriminator (rlf InjectNet): a tanh input layer, then discrim-depth
  # (3 in the run config) tanh layers, a linear output; the paper's table counts 4 hidden layers.
  hidden_dims: [128, 128, 128, 128]
  learning_rate: 0.0001      # eta_phi, constant
  batch_size: 128
  disc_epochs: 5            # the original run config: n-gail-epochs 5 (matters only with fewer expert transitions than a rollout)
  normalize_reward: false    # the task's DRAIL choice (the paper leaves the baselines open)
  reward_offset: 0.0    # none
  gradient_penalty: 1.0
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
  every_env_steps: 500000
save_every_env_steps: 250000
