# GAIL on gymnasium's HalfCheetah-v5 from recorded expert demonstrations, for the worked example
# (docs/your-own-task.md, scripts/worked_example.py), 1M env steps. The reward model keeps the
# paper's Walker settings (the nearest task the paper tunes), except as noted; the policy learns
# with the expert's PPO settings (gym/half_cheetah/expert_ppo, CleanRL's for MuJoCo locomotion at 1M
# steps). Neither is tuned for HalfCheetah.
#   lerobot-drail-train --config=gym/half_cheetah/gail --dataset.root=outputs/worked_example/demos/half_cheetah
task: gym:HalfCheetah-v5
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
  type: gail
  hidden_dims: [64, 64, 64, 64]   # Walker's (configs/walker/gail.yaml)
  learning_rate: 0.0001     # constant; Walker's GAIL has 5e-7 over 25M steps, this is DRAIL's Walker rate
  batch_size: 128
  state_only: false         # states and actions, as the GAIL it is compared with (Walker's sees states only)
  normalize_reward: true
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
