# GAIL on the Sine toy (paper section "Reward function visualization"; method-facts sections 2, 3, 4).
# The paper's appendix tables have no Sine column: the values follow the authors' run config
# (NVlabs/DRAIL configs/sine/*.yaml) and their code's defaults (docs/protocol-audit.md, Sine).
task: sine
total_env_steps: 5000000    # the paper's Sine budget; a reward-map run can be much shorter
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]     # the original default ppo-hidden-dim 64, 2 layers
  optimizer_lr: 0.000001    # eta_pi, decayed linearly to 0 (the original run config configs/sine: lr 1e-6)
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5       # PPO gradient-norm clip
reward_model:
  type: gail
  # The original's discriminator (rlf InjectNet): a tanh input layer, then discrim-depth
  # (the default 4) tanh layers, a linear output; the paper's table counts 5 hidden layers.
  hidden_dims: [64, 64, 64, 64, 64]
  learning_rate: 0.001      # eta_phi, constant (the original run config: disc-lr 1e-3)
  batch_size: 128
  # The reward-return normalisation is listed for DRAIL on Sine; the same is used here so that
  # only the discriminator differs between the two runs (open for GAIL).
  normalize_reward: true
  reward_offset: 0.0
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 10              # the original run config: num-epochs 10
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.001       # the original run config: entropy-coef 0.001
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
  every_env_steps: 1000000
save_every_env_steps: 1000000
