# Behaviour cloning on CarRacing with the paper's hyperparameters (appendix tables and
# image-based architectures). Offline: no reward model, no environment interaction.
#   lerobot-drail-train --config_path=configs/car_racing/bc.yaml
task: car_racing
seed: 1
reward_model: null
policy:
  type: bc
  # CNN 32/64/64 (kernels 8/4/3, strides 4/2/1) -> 512 features -> MLP with 3 hidden layers
  # of 256 -> action (MSE on the raw action).
  hidden_dims: [256, 256, 256]
  cnn_feature_dim: 512
  activation: tanh          # not stated; as on the vector tasks
  optimizer_lr: 0.0003      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 25000               # the paper's; at 671 transitions that is ~6 minibatches an epoch
batch_size: 128
eval_every_epochs: 2500
save_every_epochs: 2500
eval:
  n_episodes: 20            # not stated for CarRacing; 20 episodes of up to 1000 steps
  n_envs: 10
  seed: 1000
