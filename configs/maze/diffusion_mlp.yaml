# The MLP diffusion policy on Maze with the paper's hyperparameters (appendix tables;
# method-facts sections 2, 5). Offline: no reward model, no environment interaction.
#   lerobot-drail-train --config_path=configs/maze/diffusion_mlp.yaml
task: maze
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # The architecture table lists it on Maze as "5 layers, hidden 256" (input 8 = noisy action 2
  # + state 6). The diffusion denoisers are counted like DRAIL's, whose "5 layers, hidden 128"
  # on Maze method-facts gives as 3 effective hidden layers (same TimeEmbeddedMLP, ReLU,
  # learned timestep embeddings), so 5 layers = 3 hidden layers of 256.
  hidden_dims: [256, 256, 256]
  # States as recorded, not normalised: bc-state-norm is off in the original run config
  # (maze/50/diffusion-policy.yaml; rlf/algos/il/bc.py `_norm_state`).
  normalization_mapping: {STATE: IDENTITY, ENV: MEAN_STD, VISUAL: IDENTITY, ACTION: IDENTITY}
  num_diffusion_steps: 1000
  sampling_steps: null      # null: the full 1000-step ancestral DDPM chain (method-facts)
  sampling_variance: beta   # the original sampler: beta_k noise at every step, the last included
  clip_sample: null         # no clamp in the chain (as the original); the env clips what it executes
  optimizer_lr: 0.0002      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 20000
batch_size: 128
# Sampling the full chain costs about 0.5 s per batched action on a busy 2-core machine, so
# one 100-episode evaluation takes tens of minutes: evaluate only at the end by default.
eval_every_epochs: 0
save_every_epochs: 1000
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
