# Behaviour cloning on Maze with the paper's hyperparameters (appendix tables; method-facts
# sections 2, 5). Offline: no reward model, no environment interaction during training.
#   lerobot-drail-train --config_path=configs/maze/bc.yaml
task: maze
seed: 1
reward_model: null
policy:
  type: bc
  # The architecture table lists BC on Maze as "3 layers, hidden 256". The table counts the
  # Linear layers of the tanh MLPs (its PPO policy rows say "3 layers, hidden 64", which
  # method-facts confirms as 2 hidden layers of 64), so 3 layers = 2 hidden layers of 256.
  hidden_dims: [256, 256]
  activation: tanh
  optimizer_lr: 0.00005     # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 2000                # passes over the dataset (as recorded, not trimmed at success)
batch_size: 128
eval_every_epochs: 200
save_every_epochs: 200
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
