#!/usr/bin/env bash
# Hopper-v5 ablations of the worked example, one change at a time against runs/hopper/<method>/seed1.
# Run from the repository root after scripts/worked_example.py; resumable (each train resumes
# from its last checkpoint). Each final policy is then evaluated on the standard Hopper-v5
# (terminating, as the expert and every other row), 20 episodes from seed 1000.
set -euo pipefail
OUT=outputs/worked_example
DEMOS=$OUT/demos/hopper
A=$OUT/ablations/hopper
train() {  # name, config, extra args...
  local name=$1 config=$2; shift 2
  local run=$A/$name/seed1
  local resume=()
  [[ -d $run/checkpoints ]] && resume=(--resume=true)
  if [[ ! -f $run/done ]]; then
    lerobot-drail-train --config="$config" --output_dir="$run" --seed=1 --dataset.root="$DEMOS" \
      --progress=false "${resume[@]}" "$@"
    touch "$run/done"
  fi
  lerobot-drail-eval --policy.path="$run/checkpoints/last" --options='{terminate_when_unhealthy: true}' \
    --n_episodes=20 --seed=1000 --output_dir="$run/eval_standard"
}
# 1. episodes never end early (as seals' Hopper), Walker's +20 offset kept
train drail_no_termination gym/hopper/drail --env_options='{terminate_when_unhealthy: false}'
# 2. as 1, offset 0
train drail_no_termination_offset0 gym/hopper/drail --env_options='{terminate_when_unhealthy: false}' \
  --reward_model.reward_offset=0
# 3, 4. the same two for GAIL
train gail_no_termination gym/hopper/gail --env_options='{terminate_when_unhealthy: false}'
train gail_no_termination_offset0 gym/hopper/gail --env_options='{terminate_when_unhealthy: false}' \
  --reward_model.reward_offset=0
# 5. the terminating env (as the baseline) with a smaller offset, +5
train drail_offset5 gym/hopper/drail --reward_model.reward_offset=5
