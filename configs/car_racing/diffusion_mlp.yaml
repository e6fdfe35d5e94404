# The MLP diffusion policy on CarRacing with the paper's hyperparameters (appendix tables and
# image-based architectures). Offline: no reward model, no environment interaction.
#   lerobot-drail-train --config_path=configs/car_racing/diffusion_mlp.yaml
task: car_racing
seed: 1
reward_model: null
policy:
  type: diffusion_mlp
  # Condition: the U-Net's down path (3 levels of 2 ResNet layers, GroupNorm(4), channels
  # 4/8/16, a stride-2 conv after each) flattened to 16 x 8 x 8 = 1024 features; the denoiser
  # is the MLP of the vector tasks (3 hidden layers of 256; width not stated for CarRacing).
  unet_channels: [4, 8, 16]
  hidden_dims: [256, 256, 256]
  num_diffusion_steps: 1000
  sampling_steps: null      # the full 1000-step ancestral DDPM chain
  sampling_variance: beta   # the sampler of the vector tasks' Diffusion Policy (the original code's)
  clip_sample: 1.0          # steer in [-1, 1], gas and brake in [0, 1]: clamp to +-1 (not in the original code)
  optimizer_lr: 0.0001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 100000
batch_size: 128
eval_every_epochs: 0        # the full chain makes evaluation slow: only at the end
save_every_epochs: 10000
eval:
  n_episodes: 20
  n_envs: 10
  seed: 1000
