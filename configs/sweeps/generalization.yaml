# The paper's generalisation study at its budgets (configs/<task>/<method>.yaml), 5 seeds:
# Maze demonstrations at 25/50/75/100 % coverage of the start and goal cells (one dataset per
# coverage, recorded by the sweep when missing; training and evaluation on all cells);
# FetchPick, FetchPush, HandRotate trained and evaluated at noise 1.00-2.00 (demonstrations at
# 1.00); AntReach at noise 0-0.05 (demonstrations at 0). Record the other datasets first:
# lerobot-drail-convert --task=<task>.
output_dir: outputs/sweeps/generalization
grids:
  - tasks: [maze]
    methods: [bc, diffusion_mlp, gail, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
    axis:
      name: coverage
      values: [0.25, 0.5, 0.75, 1.0]
      also: {dataset.root: "outputs/datasets/maze_expert_cov{value}", dataset.repo_id: "lerobot_drail/maze_expert_cov{value}"}
      convert: ["--coverage={value}", "--repo_id=lerobot_drail/maze_expert_cov{value}"]
  - tasks: [fetch_pick, fetch_push, hand_rotate]
    methods: [bc, diffusion_mlp, gail, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: env_options.noise, values: [1.0, 1.25, 1.5, 1.75, 2.0]}
  - tasks: [ant_reach]
    methods: [bc, diffusion_mlp, gail, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: env_options.noise, values: [0.0, 0.01, 0.03, 0.05]}
