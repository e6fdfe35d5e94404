# CPU-sized generalisation study: Maze at 25/50/75/100 % demonstration coverage, DRAIL, GAIL and
# BC, 3 seeds (36 runs). Online runs: 1M env steps (learning rate decayed over them), an
# evaluation every 500k; BC: 500 epochs. Each coverage's 100 demonstrations are recorded by the
# sweep when missing (outputs/datasets/maze_expert_cov<c>). Training and evaluation on all 26
# cells (the task's train_options), 100 evaluation episodes, as the paper.
# Measured on a 2-core machine, 2 runs at once, with nothing else running: about 4.5 min per BC
# run, 8 min per GAIL run and 6 min per DRAIL run, so about 40 min per seed and 2 h for all 36
# (seed 1's 12 runs took 1 h 25 min beside the test suite and other training):
#   lerobot-drail-sweep --config_path=configs/sweeps/generalization_cpu.yaml
#   lerobot-drail-report outputs/sweeps/generalization_cpu --out=results/maze_generalization/report --untrained=true
output_dir: outputs/sweeps/generalization_cpu
max_concurrent: 2
online_overrides: [--total_env_steps=1000000, --eval.every_env_steps=500000, --save_every_env_steps=250000]
offline_overrides: [--epochs=500, --eval_every_epochs=100, --save_every_epochs=100]
grids:
  - tasks: [maze]
    methods: [bc, gail, drail]
    seeds: [1, 2, 3]
    axis:
      name: coverage
      values: [0.25, 0.5, 0.75, 1.0]
      also: {dataset.root: "outputs/datasets/maze_expert_cov{value}", dataset.repo_id: "lerobot_drail/maze_expert_cov{value}"}
      convert: ["--coverage={value}", "--repo_id=lerobot_drail/maze_expert_cov{value}"]
