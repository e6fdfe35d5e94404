# The paper's main results: 7 methods x 7 tasks x 5 seeds, each at its config's budget
# (configs/<task>/<method>.yaml: the paper's hyperparameters and env steps / epochs).
# Record each task's expert dataset first: lerobot-drail-convert --task=<task>.
#   lerobot-drail-sweep --config_path=configs/sweeps/main.yaml [--address=...] [--max_concurrent=N]
#   lerobot-drail-report outputs/sweeps/main
output_dir: outputs/sweeps/main
grids:
  - tasks: [maze, fetch_push, fetch_pick, hand_rotate, ant_reach, walker, car_racing]
    methods: [bc, diffusion_mlp, gail, gail_gp, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
