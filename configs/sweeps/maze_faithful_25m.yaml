# Maze on the original's protocol at the paper's budget: DRAIL and GAIL, 25M env steps (their
# configs' total_env_steps), seed 1, coverage-0.5 demonstrations (lerobot-drail-convert
# --task=maze), an evaluation every 1M env steps, a checkpoint every 500k, the compiled steps.
# The 5M-step grid with all four methods and 3 seeds is configs/sweeps/maze_faithful.yaml.
#   lerobot-drail-convert --task=maze
#   lerobot-drail-sweep --config_path=configs/sweeps/maze_faithful_25m.yaml
#   lerobot-drail-report outputs/sweeps/maze_faithful_25m --out=results/maze_paper_budget/report
output_dir: outputs/sweeps/maze_faithful_25m
max_concurrent: 2
online_overrides: [--eval.every_env_steps=1000000, --save_every_env_steps=500000, --compile=true]
grids:
  - tasks: [maze]
    methods: [drail, gail]
    seeds: [1]
