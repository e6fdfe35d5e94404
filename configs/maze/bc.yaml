# Behaviour cloning on Maze with the paper's hyperparameters (appendix tables; method-facts
# sections 2, 5). Offline: no reward model, no environment interaction during training.
#   lerobot-drail-train --config_path=configs/maze/bc.yaml
task: maze
seed: 1
reward_model: null
policy:
  type: bc
  # The original run config (NVlabs/DRAIL configs/maze/50/bc.yaml) sets depth 3 with the parser's
  # hidden-dim 256: rlf's MLPBasic builds that many tanh hidden layers, then a Linear action head
  # (as for FetchPick and HandRotate). The architecture table's "3 layers" undercounts it here.
  hidden_dims: [256, 256, 256]
  activation: tanh
  optimizer_lr: 0.00005     # decayed linearly to 0 over all steps
  # --il-in-action-norm --il-out-action-norm with --clip-actions: regress action / std, act with
  # clip(output, -1, 1) * std (see BCConfig).
  action_std_scaling: true
  grad_clip_norm: 0.5
epochs: 2000                # passes over the dataset (as recorded, not trimmed at success)
batch_size: 128
eval_every_epochs: 200
save_every_epochs: 200
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
