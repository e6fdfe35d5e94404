# DRAIL on the audited protocol (docs/protocol-audit.md) for the MuJoCo tasks beside Maze, at
# budgets a 2-core machine finishes in a few hours: Walker, HandRotate and FetchPick 1M env
# steps (an evaluation every 250k), AntReach 2M (every 500k), seed 1, the compiled steps, a
# checkpoint every 100k. Walker is judged by return, so 10 evaluation episodes; the others by success, 100.
#   lerobot-drail-convert --task=walker   # and hand_rotate, ant_reach, fetch_pick
#   lerobot-drail-sweep --config_path=configs/sweeps/faithful_tasks.yaml
#   python scripts/bench/run_learning.py --run outputs/sweeps/faithful_tasks/walker/drail/seed1 --out results/walker_drail/report
output_dir: outputs/sweeps/faithful_tasks
max_concurrent: 2
online_overrides: [--save_every_env_steps=100000, --compile=true]
grids:
  - tasks: [walker]
    methods: [drail]
    seeds: [1]
    overrides: [--total_env_steps=1000000, --eval.every_env_steps=250000, --eval.n_episodes=10]
  - tasks: [hand_rotate]
    methods: [drail]
    seeds: [1]
    overrides: [--total_env_steps=1000000, --eval.every_env_steps=250000, --eval.n_episodes=100]
  - tasks: [ant_reach]
    methods: [drail]
    seeds: [1]
    overrides: [--total_env_steps=2000000, --eval.every_env_steps=500000, --eval.n_episodes=100]
  - tasks: [fetch_pick]
    methods: [drail]
    seeds: [1]
    overrides: [--total_env_steps=1000000, --eval.every_env_steps=250000, --eval.n_episodes=100]
