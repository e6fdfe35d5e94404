# DRAIL on a gym: task from a converted dataset (lerobot_drail.tasks.gym_task), with Maze's
# paper settings as a starting point, e.g.
#   lerobot-drail-convert --task=gym:PointMaze_UMaze-v3 --source=minari:<dataset> --root=<data>
#   lerobot-drail-train --config=gym/drail --task=gym:PointMaze_UMaze-v3 --dataset.root=<data>
# The env reward is only reported; the learner sees the diffusion discriminator's reward.
task: gym:PointMaze_UMaze-v3
total_env_steps: 5000000
seed: 1
policy:
  type: ppo
  hidden_dims: [64, 64]
  optimizer_lr: 0.0001      # decayed linearly to 0
  optimizer_eps: 1.0e-12
  grad_clip_norm: 0.5
reward_model:
  type: drail
  hidden_dims: [128, 128, 128]
  label_dim: 10
  learning_rate: 0.001      # constant
  batch_size: 128
  normalize_reward: true    # divided by the running return std: rewards of unknown scale
  reward_offset: 0.0        # +20 (as Walker) for envs that end an episode when the agent fails: docs/your-own-task.md
ppo:
  n_envs: 32
  n_steps: 128
  n_epochs: 5
  n_minibatches: 32
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  value_coef: 0.5
  entropy_coef: 0.0001
eval:
  n_episodes: 20
  n_envs: 10
  seed: 1000
  every_env_steps: 500000
save_every_env_steps: 500000
