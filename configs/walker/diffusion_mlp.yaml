# The MLP diffusion policy on Walker with the paper's hyperparameters (appendix tables;
# method-facts sections 2, 5). Offline: no reward model, no environment interaction.
#   lerobot-drail-train --config_path=configs/walker/diffusion_mlp.yaml
task: walker
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # The table's "7 layers, hidden 1024 (input 23 = noisy action 6 + state 17)", counted like DRAIL's denoisers (two layers fewer than the table).
  hidden_dims: [1024, 1024, 1024, 1024, 1024]
  num_diffusion_steps: 1000
  sampling_steps: null      # null: the full 1000-step ancestral DDPM chain (method-facts)
  sampling_variance: beta   # the original sampler: beta_k noise at every step, the last included
  clip_sample: null         # no clamp in the chain (as the original); the env clips what it executes
  optimizer_lr: 0.0001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 10000               # the original run config: bc-num-epochs 10000
batch_size: 128
# Sampling the full chain is slow on CPU: evaluate only at the end by default.
eval_every_epochs: 0
save_every_epochs: 500
eval:
  n_episodes: 10
  n_envs: 10
  seed: 1000
