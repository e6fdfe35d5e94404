# The paper's data-efficiency study at its budgets, 5 seeds: FetchPush with the first
# 2000/5000/10000/20311 expert transitions, Walker with 1/2/3/5 trajectories of 1000
# transitions (dataset.max_transitions keeps the first N). Record the datasets first:
# lerobot-drail-convert --task=fetch_push; lerobot-drail-convert --task=walker.
output_dir: outputs/sweeps/data_efficiency
grids:
  - tasks: [fetch_push]
    methods: [bc, diffusion_mlp, gail, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: dataset.max_transitions, values: [2000, 5000, 10000, 20311]}
  - tasks: [walker]
    methods: [bc, diffusion_mlp, gail, wail, diffail, drail]
    seeds: [1, 2, 3, 4, 5]
    axis: {field: dataset.max_transitions, values: [1000, 2000, 3000, 5000]}
