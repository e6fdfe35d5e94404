# Maze on the original's protocol at 5M env steps: DRAIL, DiffAIL, GAIL and BC (its config's
# epochs), 3 seeds, coverage-0.5 demonstrations (lerobot-drail-convert --task=maze), training
# and evaluation on all 26 cells, an evaluation every 500k env steps, the compiled PPO and discriminator steps.
# 12 runs, 2 at once (their times: results/maze_5m/README.md).
#   lerobot-drail-convert --task=maze
#   lerobot-drail-sweep --config_path=configs/sweeps/maze_faithful.yaml
#   lerobot-drail-report outputs/sweeps/maze_faithful --out=results/maze_5m/report
# The paper's budget (25M) for DRAIL and GAIL, seed 1: configs/sweeps/maze_faithful_25m.yaml.
output_dir: outputs/sweeps/maze_faithful
max_concurrent: 2
online_overrides: [--total_env_steps=5000000, --eval.every_env_steps=500000, --save_every_env_steps=250000, --compile=true]
grids:
  - tasks: [maze]
    methods: [drail, diffail, gail, bc]
    seeds: [1, 2, 3]
