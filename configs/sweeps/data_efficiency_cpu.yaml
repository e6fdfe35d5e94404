# CPU-sized data-efficiency study: FetchPush with 2000/5000/10000/20311 expert transitions,
# DRAIL and BC, 2 seeds (16 runs); 200k env steps per DRAIL run (FetchPush DRAIL reached 13-21 %
# at 200-300k in results/fetch_push_drail/report.md; the paper trains 5M), 200 BC epochs.
# About 3 h on a 2-core machine. Dataset first: lerobot-drail-convert --task=fetch_push.
output_dir: outputs/sweeps/data_efficiency_cpu
max_concurrent: 2
online_overrides: [--total_env_steps=200000, --eval.every_env_steps=50000, --save_every_env_steps=50000]
offline_overrides: [--epochs=200, --eval_every_epochs=50, --save_every_epochs=50]
grids:
  - tasks: [fetch_push]
    methods: [bc, drail]
    seeds: [1, 2]
    axis: {field: dataset.max_transitions, values: [2000, 5000, 10000, 20311]}
