# Behaviour cloning on HandRotate with the paper's hyperparameters (appendix tables; method-facts
# sections 2, 5). Offline: no reward model, no environment interaction during training.
#   lerobot-drail-train --config_path=configs/hand_rotate/bc.yaml
task: hand_rotate
seed: 1
reward_model: null
policy:
  type: bc
  # The table's "4 layers, hidden 512" counts the Linear layers of the tanh MLP.
  hidden_dims: [512, 512, 512]
  activation: tanh
  optimizer_lr: 0.0001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 5000
batch_size: 128
eval_every_epochs: 500
save_every_epochs: 500
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
