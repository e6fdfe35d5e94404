# The RL expert of the worked example (docs/your-own-task.md, scripts/worked_example.py): PPO on
# gymnasium's Hopper-v5 reward for 1M env steps, no demonstrations. The settings of gym/expert_ppo
# (CleanRL's continuous-control PPO: lr 3e-4 decayed to 0, 2048 steps per update, 10 epochs of 32
# minibatches, GAE 0.95, clip 0.2, observation and return-std reward normalisation).
#   lerobot-drail-train --config=gym/hopper/expert_ppo --output_dir=outputs/worked_example/experts/hopper
task: gym:Hopper-v5
total_env_steps: 1000000
seed: 1
reward_model: null
policy:
  type: ppo
  hidden_dims: [64, 64]
  activation: tanh
  optimizer_lr: 0.0003
  optimizer_eps: 1.0e-05
  grad_clip_norm: 0.5
  stochastic_eval: false    # evaluated, and demonstrating, with its mean action
ppo:
  n_envs: 8
  n_steps: 256
  n_epochs: 10
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0
  normalize_env_reward: true
  env_reward_clip: 10.0
eval:
  n_episodes: 20
  n_envs: 10
  seed: 1000
  every_env_steps: 100000
save_every_env_steps: 100000
