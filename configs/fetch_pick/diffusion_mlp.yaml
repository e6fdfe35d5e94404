# The MLP diffusion policy on FetchPick with the paper's hyperparameters (appendix tables;
# method-facts sections 2, 5). Offline: no reward model, no environment interaction;
# evaluated at the task's train_options (noise 1.50).
#   lerobot-drail-train --config_path=configs/fetch_pick/diffusion_mlp.yaml
task: fetch_pick
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # The architecture table lists it on FetchPick as "5 layers, hidden 1200" (input 20 = noisy action 4 + state 16).
  # Counted like DRAIL's denoisers (see configs/maze/diffusion_mlp.yaml): 3 hidden layers of 1200.
  hidden_dims: [1200, 1200, 1200]
  num_diffusion_steps: 1000
  sampling_steps: null      # null: the full 1000-step ancestral DDPM chain (method-facts)
  sampling_variance: beta   # the original sampler: beta_k noise at every step, the last included
  clip_sample: null         # no clamp in the chain (as the original); the env clips what it executes
  # --il-in-action-norm --il-out-action-norm: the chain runs over action / std, the sample is
  # multiplied by std (no clip before it: the original evaluates DP without --clip-actions).
  action_std_scaling: true
  optimizer_lr: 0.00001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 20000
batch_size: 128
# Sampling the full chain is slow on CPU (one 100-episode evaluation takes tens of minutes):
# evaluate only at the end by default.
eval_every_epochs: 0
save_every_epochs: 1000
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
