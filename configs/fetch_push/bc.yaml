# Behaviour cloning on FetchPush with the paper's hyperparameters (appendix tables; method-facts
# sections 2, 5). Offline: no reward model, no environment interaction during training;
# evaluated at the task's train_options (noise 1.50).
#   lerobot-drail-train --config_path=configs/fetch_push/bc.yaml
task: fetch_push
dataset:
  # The original trains BC on 80 % of the transitions (traj-val-ratio 0.2; the held-out part
  # only gives a logged validation loss).
  fraction: 0.8
seed: 1
reward_model: null
policy:
  type: bc
  # The architecture table lists BC on FetchPush as "3 layers, hidden 256", counting the Linear layers
  # of the tanh MLP (see configs/maze/bc.yaml), so 2 hidden layers of 256.
  hidden_dims: [256, 256]
  activation: tanh
  # States as recorded, not normalised: bc-state-norm is off in the original run config
  # (push/1.50/20311/bc.yaml; rlf/algos/il/bc.py `_norm_state`).
  normalization_mapping: {STATE: IDENTITY, ENV: MEAN_STD, VISUAL: IDENTITY, ACTION: IDENTITY}
  optimizer_lr: 0.0002      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 1000                # passes over the dataset (as recorded, not trimmed at success)
batch_size: 128
eval_every_epochs: 100
save_every_epochs: 100
eval:
  n_episodes: 100
  n_envs: 10
  seed: 1000
