"""`lerobot-drail-train`: adversarial imitation learning (DRAIL and baselines) with PPO,
offline training (bc, diffusion_mlp) when the config's reward_model is null, or PPO on the
task's own reward (expert training) when reward_model is null and policy.type is ppo.

    lerobot-drail-train --config=maze/drail [--total_env_steps=...] [--seed=...]
    lerobot-drail-train --config_path=configs/maze/drail.yaml [--total_env_steps=...] [--seed=...]
    lerobot-drail-train --config_path=configs/maze/bc.yaml [--epochs=...]
    lerobot-drail-train --config_path=configs/walker/expert_ppo.yaml
    lerobot-drail-train --config_path=configs/maze/drail.yaml --output_dir=<run> --resume=true
    lerobot-drail-train --config=gym/expert_ppo --task=gym:Pendulum-v1

`--config=<name>` names a config shipped with the package (`maze/drail` is its
`configs/maze/drail.yaml`; an unknown name lists the available ones); `--config_path` takes a file.
`--task=gym:<env id>` trains on any registered gymnasium env with Box actions
(`lerobot_drail.tasks.gym_task`; its options go in `--env_options`).
"""

# No `from __future__ import annotations`: LeRobot's parser.wrap reads the config class from the
# real annotation of the wrapped function's first argument.
import logging

from lerobot.configs import parser

from lerobot_drail.runs.eval_schema import result_line
from lerobot_drail.scripts._cli import RUN_CONFIGS, cli_entry
from lerobot_drail.training.config import TrainConfig


@parser.wrap()
def _train(cfg: TrainConfig) -> None:
    if cfg.reward_model is None and cfg.policy.type != "ppo":
        from lerobot_drail.training.offline import train_offline as train
    else:
        from lerobot_drail.training.online import train

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    result = train(cfg)
    print(f"run folder:  {result.run_dir}")
    print(f"checkpoint:  {result.checkpoint}")
    print(f"metrics:     {result.run_dir / 'metrics.jsonl'}")
    if result.final_eval:
        print(f"final evaluation: {result_line(result.final_eval)} -> {result.checkpoint / 'eval_info.json'}")


main = cli_entry(_train, named_configs=RUN_CONFIGS)

if __name__ == "__main__":
    main()
