#!/usr/bin/env bash
# The main job's Maze DRAIL run (scripts/main.sh's training and evaluation) for seeds 2 and 3, and
# for seed 1 on the dataset recorded by the code before the Maze expert rules (dc0dc7c^):
#   git worktree add ../before dc0dc7c^ && PYTHONPATH=../before lerobot-drail-convert --task=maze \
#     --root=outputs/datasets/maze_expert_before_dc0dc7c --repo_id=lerobot_drail/maze_expert
# Run from the root of a clone at f5f5021 after `bash scripts/main.sh` (which wrote outputs/datasets/maze_expert).
set -euo pipefail
export HF_HUB_OFFLINE=1 MUJOCO_GL=egl
for s in 2 3; do
  RUN=outputs/main_seeds/maze_drail_seed$s
  resume=false; [ -d "$RUN" ] && resume=true
  .venv/bin/lerobot-drail-train --config_path=configs/maze/drail.yaml --dataset.root=outputs/datasets/maze_expert \
    --dataset.repo_id=lerobot_drail/maze_expert --total_env_steps=2396160 --seed=$s \
    --eval.every_env_steps=400000 --save_every_env_steps=400000 --compile=true --output_dir="$RUN" --resume=$resume --progress=false
  .venv/bin/lerobot-drail-eval --policy.path="$RUN/checkpoints/last" --n_episodes=100 --output_dir="$RUN/eval"
done
# the dataset recorded before the Maze expert rules (dc0dc7c^), current code, seed 1
RUN=outputs/main_seeds/maze_drail_seed1_data_before_dc0dc7c
resume=false; [ -d "$RUN" ] && resume=true
.venv/bin/lerobot-drail-train --config_path=configs/maze/drail.yaml --dataset.root=outputs/datasets/maze_expert_before_dc0dc7c \
  --dataset.repo_id=lerobot_drail/maze_expert --total_env_steps=2396160 --seed=1 \
  --eval.every_env_steps=400000 --save_every_env_steps=400000 --compile=true --output_dir="$RUN" --resume=$resume --progress=false
.venv/bin/lerobot-drail-eval --policy.path="$RUN/checkpoints/last" --n_episodes=100 --output_dir="$RUN/eval"
