# CPU-sized learning-rate sensitivity: DRAIL on Maze, policy and discriminator learning rates
# at 0.2x-5x, 2 seeds (20 runs; the 1x runs of the two grids are the same setting, trained
# twice under two folders), 1M env steps each. About 2 h on an idle 2-core machine.
output_dir: outputs/sweeps/lr_sensitivity_cpu
max_concurrent: 2
online_overrides: [--total_env_steps=1000000, --eval.every_env_steps=250000, --save_every_env_steps=250000]
grids:
  - tasks: [maze]
    methods: [drail]
    seeds: [1, 2]
    axis: {field: policy.optimizer_lr, name: policy_lr_multiple, scale: true, values: [0.2, 0.5, 1, 2, 5]}
  - tasks: [maze]
    methods: [drail]
    seeds: [1, 2]
    axis: {field: reward_model.learning_rate, name: disc_lr_multiple, scale: true, values: [0.2, 0.5, 1, 2, 5]}
