# DRAIL on gymnasium's Hopper-v5 from recorded expert demonstrations, for the worked example
# (docs/your-own-task.md, scripts/worked_example.py), 1M env steps. The reward model keeps the
# paper's Walker settings (the nearest task the paper tunes); the policy learns
# with the expert's PPO settings (gym/hopper/expert_ppo, CleanRL's for MuJoCo locomotion at 1M
# steps). Neither is tuned for Hopper.
#   lerobot-drail-train --config=gym/hopper/drail --dataset.root=outputs/worked_example/demos/hopper
task: gym:Hopper-v5
total_env_steps: 1000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  activation: tanh
  optimizer_lr: 0.0003      # decayed linearly to 0
  optimizer_eps: 1.0e-05
  grad_clip_norm: 0.5
  stochastic_eval: false
reward_model:
  type: drail
  hidden_dims: [1024, 1024, 1024]   # Walker's (configs/walker/drail.yaml)
  label_dim: 10
  learning_rate: 0.0001      # constant
  batch_size: 128
  normalize_reward: true    # divided by the running return std
  reward_offset: 20.0       # Walker's +20 on every reward
ppo:
  n_envs: 8
  n_steps: 256
  n_epochs: 10
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_actions: true        # PPO and the discriminator see the clipped action, as the demonstrations hold it
  value_coef: 0.5
  entropy_coef: 0.0
eval:
  n_episodes: 20
  n_envs: 10
  seed: 1000
  every_env_steps: 100000
save_every_env_steps: 100000
