# The paper's learning-rate sensitivity of DRAIL on Maze at its budget (25M env steps), 5 seeds:
# the policy's and (separately) the discriminator's learning rate at 5x, 2x, 1x, 0.5x, 0.2x
# of configs/maze/drail.yaml's value. The paper shows it as a figure only (no table).
output_dir: outputs/sweeps/lr_sensitivity
grids:
  - tasks: [maze]
    methods: [drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: policy.optimizer_lr, name: policy_lr_multiple, scale: true, values: [0.2, 0.5, 1, 2, 5]}
  - tasks: [maze]
    methods: [drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: reward_model.learning_rate, name: disc_lr_multiple, scale: true, values: [0.2, 0.5, 1, 2, 5]}
