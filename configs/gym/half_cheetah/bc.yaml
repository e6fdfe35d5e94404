# Behavioural cloning on gymnasium's HalfCheetah-v5 from recorded expert demonstrations, for the worked
# example (docs/your-own-task.md, scripts/worked_example.py): Walker's BC settings
# (configs/walker/bc.yaml), no env steps.
#   lerobot-drail-train --config=gym/half_cheetah/bc --dataset.root=outputs/worked_example/demos/half_cheetah
task: gym:HalfCheetah-v5
seed: 1
reward_model: null
policy:
  type: bc
  hidden_dims: [256, 256]
  activation: tanh
  optimizer_lr: 0.0001      # decayed linearly to 0 over all steps
  grad_clip_norm: 0.5
epochs: 1000
batch_size: 128
eval_every_epochs: 100
save_every_epochs: 100
eval:
  n_episodes: 20
  n_envs: 10
  seed: 1000
