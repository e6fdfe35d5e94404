# The MLP diffusion policy on AntReach with the paper's hyperparameters (appendix tables;
# method-facts sections 2, 5). Offline: no reward model, no environment interaction.
#   lerobot-drail-train --config_path=configs/ant_reach/diffusion_mlp.yaml
task: ant_reach
dataset:
  # 0.4 = the original's traj-frac 0.5 times its traj-val-ratio 0.2 hold-out (the held-out 20 %
  # only gives a logged validation loss, so training sees 40 % of the transitions).
  fraction: 0.4
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # The table's "6 layers, hidden 1200", counted like DRAIL's denoisers (two layers fewer than the table).
  hidden_dims: [1200, 1200, 1200, 1200]
  # States as recorded, not normalised: bc-state-norm is off in the original run config
  # (ant/0.03/diffusion-policy.yaml; rlf/algos/il/bc.py `_norm_state`).
  normalization_mapping: {STATE: IDENTITY, ENV: MEAN_STD, VISUAL: IDENTITY, ACTION: IDENTITY}
  num_diffusion_steps: 1000
  sampling_steps: null      # null: the full 1000-step ancestral DDPM chain (method-facts)
  sampling_variance: beta   # the original sampler: beta_k noise at every step, the last included
  clip_sample: null         # no clamp in the chain (as the original); the env clips what it executes
  optimizer_lr: 1e-05      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 10000
batch_size: 128
# Sampling the full chain is slow on CPU: evaluate only at the end by default.
eval_every_epochs: 0
save_every_epochs: 1000
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
