# The paper's main table at the paper's budgets (each config's total_env_steps), seed 1 first, in
# order of cost: DRAIL beside its closest rival (DiffAIL; WAIL on AntReach, the best online
# baseline there) and BC, per task; then Maze at 25M (DRAIL and GAIL seeds 1-3, DiffAIL seed 1);
# then seeds 2 and 3 of DRAIL and DiffAIL on the two 5M tasks, for their order over three seeds.
# Two runs at once (one core each), a checkpoint every 250k env steps, the compiled steps.
#   for t in hand_rotate fetch_push ant_reach fetch_pick walker maze; do lerobot-drail-convert --task=$t; done
#   lerobot-drail-sweep --config_path=configs/sweeps/paper_budget.yaml
#   lerobot-drail-report outputs/sweeps/paper_budget --untrained=true
output_dir: outputs/sweeps/paper_budget
max_concurrent: 2
online_overrides: [--save_every_env_steps=250000, --compile=true]
grids:
  - tasks: [hand_rotate, fetch_push]
    methods: [drail, diffail, bc]
    seeds: [1]
  # AntReach on the expert shipped on 2026-12-24 (78 % at the training noise 0.03; the one
  # before had 0 % there, and its runs were stopped: results/paper_budget/README.md).
  - tasks: [ant_reach]
    methods: [drail, wail, bc]
    seeds: [1]
  - tasks: [fetch_pick, walker]
    methods: [drail, diffail, bc]
    seeds: [1]
  - tasks: [maze]
    methods: [drail, gail]
    seeds: [1, 2, 3]
  - tasks: [maze]
    methods: [diffail]
    seeds: [1]
  - tasks: [hand_rotate, fetch_push]
    methods: [drail, diffail]
    seeds: [2, 3]
