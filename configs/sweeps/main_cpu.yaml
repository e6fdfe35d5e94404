# CPU-sized main results: Maze only, six methods (the diffusion policy's 1000-step sampler
# and 20000 epochs take hours per run on a CPU), 3 seeds, 2M env steps per online run and 500
# BC epochs. 18 runs; about 2 h on an idle 2-core machine (2 runs at once).
# Dataset: lerobot-drail-convert --task=maze (coverage 0.5, as the paper's main Maze results).
output_dir: outputs/sweeps/main_cpu
online_overrides: [--total_env_steps=2000000, --eval.every_env_steps=500000, --save_every_env_steps=250000]
offline_overrides: [--epochs=500, --eval_every_epochs=100, --save_every_epochs=100]
grids:
  - tasks: [maze]
    methods: [bc, gail, gail_gp, wail, diffail, drail]
    seeds: [1, 2, 3]
