# Behaviour cloning on AntReach with the paper's hyperparameters (appendix tables; method-facts
# sections 2, 5). Offline: no reward model, no environment interaction during training.
#   lerobot-drail-train --config_path=configs/ant_reach/bc.yaml
task: ant_reach
dataset:
  # 0.4 = the original's traj-frac 0.5 times its traj-val-ratio 0.2 hold-out (the held-out 20 %
  # only gives a logged validation loss, so training sees 40 % of the transitions).
  fraction: 0.4
seed: 1
reward_model: null
policy:
  type: bc
  # The table's "3 layers, hidden 256" counts the Linear layers of the tanh MLP.
  hidden_dims: [256, 256]
  activation: tanh
  # States as recorded, not normalised: bc-state-norm is off in the original run config
  # (ant/0.03/bc.yaml; rlf/algos/il/bc.py `_norm_state`).
  normalization_mapping: {STATE: IDENTITY, ENV: MEAN_STD, VISUAL: IDENTITY, ACTION: IDENTITY}
  optimizer_lr: 0.001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 1000
batch_size: 128
eval_every_epochs: 100
save_every_epochs: 100
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
