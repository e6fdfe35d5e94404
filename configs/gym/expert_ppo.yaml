# PPO on a gym: task's own reward (reward_model: null), no demonstrations: the generic RL config
# for any registered gymnasium env with Box actions (lerobot_drail.tasks.gym_task), e.g.
#   lerobot-drail-train --config=gym/expert_ppo --task=gym:Pendulum-v1 --total_env_steps=500000
# Standard continuous-control PPO settings (CleanRL's: lr 3e-4 decayed to 0, GAE 0.95, clip 0.2,
# 10 epochs, observation and return-std reward normalisation) on 8 envs x 256 steps.
task: gym:InvertedPendulum-v5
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
  stochastic_eval: false    # evaluated (and later demonstrating) with its mean action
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
  n_episodes: 10
  n_envs: 10
  seed: 1000
  every_env_steps: 100000
save_every_env_steps: 100000
