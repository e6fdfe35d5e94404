#!/usr/bin/env bash
# The main job, from a fresh clone: Maze expert dataset -> DRAIL + PPO training -> 100-episode
# evaluation -> publish to the local hub. About 15 minutes on 2 CPU cores. Re-running it
# continues an interrupted training run and reuses an existing dataset.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=${HF_HUB_OFFLINE:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
BIN=.venv/bin
STEPS=${STEPS:-2396160}  # 585 whole PPO iterations of 32 x 128 (about 2.4M)
RUN=${RUN:-outputs/main/maze_drail}
DATASET=${DATASET:-outputs/datasets/maze_expert}
REPO_ID=${REPO_ID:-local/maze_drail}  # its own name: lerobot_drail/<task>_drail are the zoo's

echo "== 1/4 expert dataset: $DATASET"
if [ -f "$DATASET/meta/info.json" ]; then
  echo "exists, reusing it"
else
  $BIN/lerobot-drail-convert --task=maze --root="$DATASET" --repo_id=lerobot_drail/maze_expert
fi

echo "== 2/4 training DRAIL on Maze for $STEPS env steps: $RUN"
# An existing run folder is continued: from its last checkpoint, or from the start when it was
# interrupted before its first one (lerobot-drail-train --resume=true handles both).
resume=false
[ -d "$RUN" ] && resume=true
$BIN/lerobot-drail-train --config_path=configs/maze/drail.yaml --dataset.root="$DATASET" \
  --dataset.repo_id=lerobot_drail/maze_expert --total_env_steps="$STEPS" \
  --eval.every_env_steps=400000 --save_every_env_steps=400000 --compile=true --output_dir="$RUN" --resume=$resume

echo "== 3/4 evaluating 100 episodes"
$BIN/lerobot-drail-eval --policy.path="$RUN/checkpoints/last" --n_episodes=100 --output_dir="$RUN/eval"

echo "== 4/4 publishing to the local hub"
$BIN/lerobot-drail-push --checkpoint="$RUN/checkpoints/last" --repo_id="$REPO_ID"

echo "== done"
.venv/bin/python - "$DATASET" "$RUN" "$REPO_ID" <<'PY'
import json, sys
from lerobot_drail.io.repos import local_repo_dir
dataset, run, repo_id = sys.argv[1:]
overall = json.load(open(f"{run}/eval/eval_info.json"))["overall"]
print(f"success rate: {overall['pc_success']:.1f}% over {overall['n_episodes']} episodes")
print(f"dataset:      {dataset}")
print(f"run:          {run} (metrics.jsonl, checkpoints/last)")
print(f"evaluation:   {run}/eval/eval_info.json")
print(f"published:    {local_repo_dir(repo_id)}")
PY
