# The MLP diffusion policy on FetchPush with the paper's hyperparameters (appendix tables;
# method-facts sections 2, 5). Offline: no reward model, no environment interaction;
# evaluated at the task's train_options (noise 1.50).
#   lerobot-drail-train --config_path=configs/fetch_push/diffusion_mlp.yaml
task: fetch_push
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # The architecture table lists it on FetchPush as "5 layers, hidden 1200" (input 19 = noisy action 3 + state 16).
  # Counted like DRAIL's denoisers (see configs/maze/diffusion_mlp.yaml): 3 hidden layers of 1200.
  hidden_dims: [1200, 1200, 1200]
  # States as recorded, not normalised: bc-state-norm is off in the original run config
  # (push/1.50/20311/diffusion-policy.yaml; rlf/algos/il/bc.py `_norm_state`).
  normalization_mapping: {STATE: IDENTITY, ENV: MEAN_STD, VISUAL: IDENTITY, ACTION: IDENTITY}
  num_diffusion_steps: 1000
  sampling_steps: null      # null: the full 1000-step ancestral DDPM chain (method-facts)
  sampling_variance: beta   # the original sampler: beta_k noise at every step, the last included
  clip_sample: null         # no clamp in the chain (as the original); the env clips what it executes
  optimizer_lr: 0.0001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 15000              # the original run config: bc-num-epochs 15000
batch_size: 128
# Sampling the full chain is slow on CPU (one 100-episode evaluation takes tens of minutes):
# evaluate only at the end by default.
eval_every_epochs: 0
save_every_epochs: 1000
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
