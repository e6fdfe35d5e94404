"""LeRobot 0.7's frame-scorer hook for `wail` (found by `lerobot.rewards.make_frame_scorer`)."""

from __future__ import annotations

from lerobot_drail.rewards.base import AdversarialRewardModel
from lerobot_drail.rewards.scoring import AdversarialFrameScorer, make_adversarial_frame_scorer


def make_wail_frame_scorer(model: AdversarialRewardModel, *, batch_size: int = 32) -> AdversarialFrameScorer:
    """The scorer of a `wail` model (see `lerobot_drail.rewards.scoring`)."""
    return make_adversarial_frame_scorer(model, batch_size=batch_size)
