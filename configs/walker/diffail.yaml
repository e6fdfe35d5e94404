# DiffAIL on Walker with the paper's hyperparameters (appendix tables; method-facts sections 1-3).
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
  type: diffail
  # Same denoiser as DRAIL without the label input ("5 layers, hidden 1024").
  hidden_dims: [1024, 1024, 1024]
  learning_rate: 0.0001      # eta_phi, constant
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
