# WAIL on Walker with the paper's hyperparameters (appendix tables; method-facts sections 1-3).
# Expert data: 5 trajectories of 1000 steps with return > 5000 (lerobot-drail-convert --task=walker); subsets with --dataset.max_transitions=1000/2000/3000.
task: walker
total_env_steps: 25000000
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
  state_only: true    # the original run config: action-input False (the critic sees the state only)
  learning_rate: 5e-07      # eta_phi, constant (the original run config: disc-lr 5e-7)
  epsilon: 0.01    # L2 transport regulariser (the architecture table gives 0.1; method-facts (the runs) 0.01)
  batch_size: 128
  normalize_reward: true    # the task's DRAIL choice (the paper leaves the baselines open)
  reward_offset: 20.0    # +20 on every reward (method-facts section 2)
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 10
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_actions: true        # PPO and the discriminator see the clipped action (the original run config's clip-actions true)
  bootstrap_truncations: false  # the 1000-step time limit ends an episode with no bootstrap (no --use-proper-time-limits in the original run config)
  value_coef: 0.5
  entropy_coef: 0.001
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 500000
