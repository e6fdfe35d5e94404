"""The training configuration (draccus): task, dataset, policy, reward model, PPO, run."""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import RewardModelConfig
from lerobot.configs.policies import PreTrainedConfig

from lerobot_drail.io.repos import default_dataset_root
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig

# Values of `TrainConfig.discriminator_step`.
DISCRIMINATOR_STEPS = ("auto", "autograd", "fused", "compiled")


@dataclass
class PPOHyperparameters:
    """The PPO settings of the paper (method-facts section 3); the learning rate, Adam eps and
    gradient-norm clip are the policy config's `optimizer_lr`, `optimizer_eps`, `grad_clip_norm`."""

    n_envs: int = 32
    n_steps: int = 128
    n_epochs: int = 5
    n_minibatches: int = 32
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    clip_value_loss: bool = True
    value_coef: float = 0.5
    entropy_coef: float = 1e-4
    normalize_advantages: bool = True
    linear_lr_decay: bool = True
    # Which action the rollout stores, i.e. what PPO's update and the discriminator see (the
    # original code's --clip-actions). False: the sampled Gaussian action, unclipped; the env
    # executes it clipped to the action space. True: the sample clipped to the action space is
    # stored and executed; its old log-probability stays that of the unclipped sample, as in
    # the original (clipping happens after the log-probability is taken).
    clip_actions: bool = False
    # What the discriminator's update and the reward relabel see. False: the stored action (the
    # original). True: the executed action, clipped to the action space, while PPO's ratio keeps
    # the stored one; with clip_actions off that is the rollout of SB3 and CleanRL (PPO on the
    # raw sample, the reward on what the env did). No effect with clip_actions on.
    reward_on_executed_action: bool = False
    # A step cut by the time limit: True bootstraps its return from V(final observation) (the
    # original's --use-proper-time-limits, in every run config but Walker's); False treats it as
    # the episode's end, with no bootstrap (the original without that flag: its Walker configs).
    bootstrap_truncations: bool = True
    # RL on the environment's reward (no reward model): divide each reward by the running std
    # of the discounted return, then clip to +-env_reward_clip (CleanRL's NormalizeReward).
    normalize_env_reward: bool = True
    env_reward_clip: float | None = 10.0
    # Stop an update's remaining epochs once the mean minibatch KL to the rollout policy of an
    # epoch exceeds this (CleanRL's target_kl); None runs every epoch.
    target_kl: float | None = None
    # State policies with a tanh or relu trunk and an Adam / AdamW optimiser: run each minibatch
    # step as one hand-written forward, backward, gradient clip and fused Adam step on flat
    # buffers (`training.fused_ppo`; the same numbers as autograd's step up to float rounding).
    # Pixel policies, other optimisers and `false` use autograd's step. A resumed run may
    # change it.
    fused_update: bool = True

    def __post_init__(self) -> None:
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(f"ppo.target_kl must be positive or null, got {self.target_kl}")
        for name in ("n_envs", "n_steps", "n_epochs", "n_minibatches"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ppo.{name} must be positive, got {getattr(self, name)}")
        if (self.n_envs * self.n_steps) % self.n_minibatches:
            raise ValueError(
                f"ppo.n_minibatches ({self.n_minibatches}) must divide n_envs * n_steps ({self.n_envs * self.n_steps})"
            )


def task_slug(task: str) -> str:
    """A task name as a folder or repo-id part: `gym:Pendulum-v1` -> `gym_Pendulum-v1`."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", task).strip("._-") or "task"


def default_dataset_repo_id(task: str) -> str:
    return f"lerobot_drail/{task_slug(task)}_expert"


@dataclass
class DatasetSettings:
    """The expert demonstrations: a LeRobotDataset folder (written by lerobot-drail-convert)."""

    root: str | None = None  # default: $HF_LEROBOT_HOME/<repo_id>
    repo_id: str | None = None  # default: lerobot_drail/<task>_expert
    max_transitions: int | None = None  # keep only the first N transitions (data-efficiency runs)
    # Keep a random int(N * fraction) of the (trimmed) transitions, drawn with the run's seed:
    # the original code's trajectory fraction (--traj-frac; AntReach runs use 0.5).
    fraction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.fraction <= 1.0:
            raise ValueError(f"dataset.fraction must be in (0, 1], got {self.fraction}")


@dataclass
class EvalSettings:
    """Periodic evaluation during training (stochastic policy, frozen statistics, all cells)."""

    n_episodes: int = 100
    n_envs: int = 10
    seed: int = 1000
    every_env_steps: int = 1_000_000  # 0 disables periodic evaluation (a final one still runs)


@dataclass
class TrainConfig:
    """`lerobot-drail-train`: adversarial imitation (reward_model set) with PPO as the learner,
    offline training of a bc / diffusion_mlp policy from the dataset alone (`reward_model: null`),
    or PPO on the task's own reward (`reward_model: null` with `policy.type: ppo`)."""

    task: str = "maze"  # a registered task, or gym:<env id> (any registered gymnasium env)
    dataset: DatasetSettings = field(default_factory=DatasetSettings)
    policy: PreTrainedConfig = field(default_factory=PPOConfig)
    reward_model: RewardModelConfig | None = field(
        default_factory=DrailConfig
    )  # None: offline (bc, diffusion_mlp), or RL on the env reward (ppo)
    ppo: PPOHyperparameters = field(default_factory=PPOHyperparameters)
    eval: EvalSettings = field(default_factory=EvalSettings)
    # Task options for training and evaluation, overriding the task's `train_options`,
    # e.g. --env_options='{noise: 2.0}' (Fetch) or '{coverage: 0.5}' (Maze); for a gym:<env id>
    # task its time limit, frame skip, success key and env kwargs (lerobot_drail.tasks.gym_task).
    env_options: dict[str, Any] = field(default_factory=dict)
    total_env_steps: int = 25_000_000
    seed: int = 1
    output_dir: str | None = None  # default: outputs/train/<date>/<time>_<task>_<method>
    job_name: str | None = None
    resume: bool = False
    # Fine-tuning (PPO runs): a checkpoint folder (<run>/checkpoints/<steps>) or its
    # pretrained_model folder whose policy, observation statistics and, for RL on the env
    # reward, env-return statistics start this run; optimiser, schedule and counters start fresh.
    init_from: str | None = None
    save_every_env_steps: int = 1_000_000
    torch_threads: int = 1
    # Threads stepping the training envs (contiguous groups of envs in parallel; MuJoCo releases
    # the GIL while it steps). The same results for any value; pays on the MuJoCo tasks.
    env_threads: int = 1
    # torch.compile the PPO minibatch step (the fused step where `ppo.fused_update` applies,
    # i.e. state policies, else the loss) and, with discriminator_step "auto", the fused
    # discriminator step. The updates run compiled after a compilation at the start (shorter
    # with torch.compile's on-disk cache); needs a C++ compiler. Off by default.
    compile: bool = False
    # How the discriminator of DRAIL and DiffAIL on vector observations is updated (and its
    # rewards relabelled): "fused" (a hand-written backward of the denoiser instead of autograd;
    # the same random draws, the same results to float rounding), "compiled" (that step
    # torch.compiled), "autograd" (the plain autograd step), or "auto" = "compiled" with
    # `compile`, else "fused". Other reward models (GAIL, WAIL, images) and other devices than
    # the CPU always use autograd.
    discriminator_step: str = "auto"
    progress: bool = True
    tensorboard: bool = False
    # Offline training only (reward_model: null): passes over the dataset, minibatch size,
    # and evaluation / checkpoint periods in epochs (0: only at the end).
    epochs: int | None = None
    batch_size: int = 128
    eval_every_epochs: int = 0
    save_every_epochs: int = 0

    def __post_init__(self) -> None:
        if self.total_env_steps <= 0:
            raise ValueError(f"total_env_steps must be positive, got {self.total_env_steps}")
        if self.save_every_env_steps <= 0:
            raise ValueError(f"save_every_env_steps must be positive, got {self.save_every_env_steps}")
        if self.discriminator_step not in DISCRIMINATOR_STEPS:
            raise ValueError(
                f"discriminator_step must be one of {', '.join(DISCRIMINATOR_STEPS)}, got {self.discriminator_step!r}"
            )
        if self.torch_threads <= 0:
            raise ValueError(f"torch_threads must be positive, got {self.torch_threads}")
        if self.env_threads <= 0:
            raise ValueError(f"env_threads must be positive, got {self.env_threads}")
        if self.epochs is not None and self.epochs <= 0:
            raise ValueError(f"epochs must be positive, got {self.epochs}")
        if self.batch_size <= 0:
            raise ValueError(f"batch_size must be positive, got {self.batch_size}")
        if self.eval_every_epochs < 0 or self.save_every_epochs < 0:
            raise ValueError("eval_every_epochs and save_every_epochs must be >= 0")

    @property
    def method(self) -> str:
        return self.reward_model.type if self.reward_model is not None else self.policy.type

    def resolve_paths(self) -> None:
        """Fill the defaults that depend on other fields."""
        if self.job_name is None:
            self.job_name = f"{task_slug(self.task)}_{self.method}"
        if self.output_dir is None:
            now = dt.datetime.now()
            self.output_dir = f"outputs/train/{now:%Y-%m-%d}/{now:%H-%M-%S}_{self.job_name}"
        if self.dataset.repo_id is None:
            self.dataset.repo_id = default_dataset_repo_id(self.task)
        if self.dataset.root is None:
            self.dataset.root = str(default_dataset_root(self.dataset.repo_id))
