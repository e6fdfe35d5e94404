"""Offline scoring of dataset frames with a trained adversarial reward model.

`AdversarialFrameScorer` follows LeRobot 0.7's `FrameScorer` protocol (`lerobot.rewards.scoring`):
`lerobot.rewards.make_frame_scorer(model)` finds it through the `scoring_<type>` module beside each
reward model's configuration, so LeRobot's `lerobot-score` can use it, and `lerobot-drail-score`
uses it to write a scored copy of a dataset.

The signal is the model's `predict_reward` of each frame's (observation, action): the reward the
policy is trained on (offset and `reward_type` included; greater means more expert-like). The
diffusion discriminators (DRAIL, DiffAIL) draw timesteps and noise on every call, so their
scores are the mean of `n_samples` draws; every episode is scored under its own seed
(`seed + episode_index`), so a score does not depend on which other episodes are scored.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.rewards.scoring import FrameSignals, SignalDescriptor, scoring_options
from lerobot.utils.constants import ACTION

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_drail.rewards.base import AdversarialRewardModel

SIGNAL = "reward"
# Draws averaged per frame by default: the diffusion discriminators' rewards are stochastic.
STOCHASTIC_SAMPLES = 8


class AdversarialFrameScorer:
    """Scores every frame of an episode with `model.predict_reward` (signal `reward`)."""

    def __init__(
        self, model: AdversarialRewardModel, batch_size: int = 256, n_samples: int = 1, seed: int = 0
    ) -> None:
        if batch_size < 1 or n_samples < 1:
            raise ValueError(f"batch_size and n_samples must be >= 1, got {batch_size} and {n_samples}")
        self.model = model
        self.batch_size = batch_size
        self.n_samples = n_samples
        self.seed = seed
        self.name = model.config.type

    @property
    def descriptors(self) -> dict[str, SignalDescriptor]:
        """One signal: the reward of each frame."""
        return {
            SIGNAL: SignalDescriptor(
                description=f"{self.name} reward of the frame's (observation, action): higher is more expert-like",
                greater_is_better=True,
            )
        }

    @property
    def provenance(self) -> dict[str, Any]:
        """The model and the settings that change the scores."""
        config = self.model.config
        return {
            "model": {
                "type": config.type,
                "id": config.pretrained_path,
                "revision": config.pretrained_revision,
            },
            "scorer": {
                "name": "lerobot_drail.AdversarialFrameScorer",
                "version": 1,
                "n_samples": self.n_samples,
                "seed": self.seed,
                "options": scoring_options(config),
            },
        }

    @torch.no_grad()
    def score(self, obs: torch.Tensor, actions: torch.Tensor, seed: int) -> np.ndarray:
        """Rewards of (obs, actions) pairs, float32 (N,), the mean of `n_samples` draws under `seed`."""
        model, key = self.model, self.model.config.obs_key
        device = next(model.parameters()).device
        model.eval()
        total = torch.zeros(len(obs), dtype=torch.float64)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for _ in range(self.n_samples):
                for start, stop in _chunks(len(obs), self.batch_size):
                    batch = {key: obs[start:stop].to(device), ACTION: actions[start:stop].to(device)}
                    total[start:stop] += model.predict_reward(batch).double().cpu()
        return (total / self.n_samples).to(torch.float32).numpy()

    def score_episode(self, dataset: LeRobotDataset, episode_index: int) -> FrameSignals:
        """Scores of every frame of one episode (frame indices 0 .. length - 1)."""
        obs, actions = episode_tensors(dataset, episode_index, self.model.config.obs_key)
        values = self.score(obs, actions, self.seed + episode_index)
        return FrameSignals(frame_indices=np.arange(len(values), dtype=np.int64), signals={SIGNAL: values})


def _chunks(n: int, size: int) -> Iterator[tuple[int, int]]:
    for start in range(0, n, size):
        yield start, min(start + size, n)


def episode_tensors(
    dataset: LeRobotDataset, episode_index: int, obs_key: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """One episode's observations (`obs_key`) and actions, stacked in frame order, (N, ...)
    each: LeRobot gives a feature of shape (1,) as a scalar per frame, made (N, 1) here."""
    episode = dataset.meta.episodes[episode_index]
    start, stop = int(episode["dataset_from_index"]), int(episode["dataset_to_index"])
    mapping = dataset.absolute_to_relative_idx
    items = [dataset[i if mapping is None else mapping[i]] for i in range(start, stop)]
    obs = torch.stack([item[obs_key] for item in items])
    actions = torch.stack([item[ACTION] for item in items]).to(torch.float32)
    return (obs.unsqueeze(-1) if obs.ndim == 1 else obs), (
        actions.unsqueeze(-1) if actions.ndim == 1 else actions
    )


def make_adversarial_frame_scorer(
    model: AdversarialRewardModel, *, batch_size: int = 256, n_samples: int | None = None, seed: int = 0
) -> AdversarialFrameScorer:
    """The scorer of any of our reward models; `n_samples` defaults to 8 for the stochastic
    diffusion discriminators (drail, diffail) and 1 otherwise."""
    if n_samples is None:
        n_samples = STOCHASTIC_SAMPLES if model.config.type in ("drail", "diffail") else 1
    return AdversarialFrameScorer(model, batch_size=batch_size, n_samples=n_samples, seed=seed)
