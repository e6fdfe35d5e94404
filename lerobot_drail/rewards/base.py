"""Adversarial reward models: the shared base of DRAIL, DiffAIL, GAIL and WAIL.

A reward model is a LeRobot `PreTrainedRewardModel` (config.json + model.safetensors). Its
discriminator sees running-normalised states (the same running statistics as the policy,
stored in the model as `obs_normalizer`) and raw actions. The public API follows LeRobot 0.7's
reward models: `predict_reward` (inference) and `forward` (the discriminator loss on an expert and
an agent batch) take raw observations; the `*_normalized` methods are what the training loop
calls on rollout tensors that are already normalised. `lerobot-train` cannot train these models
(they need the agent's samples), so `is_trainable` is False; `lerobot-drail-train` does.

Pixel tasks: with an `observation.image` input feature (set by `set_dims` from a (C, H, W)
shape) each model switches to its image network (`lerobot_drail.blocks.vision`), and
`obs_normalizer` is the identity: frames travel as uint8 (or float in [0, 1]) and are scaled
inside the networks.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from lerobot.rewards.pretrained import PreTrainedRewardModel
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE
from torch import Tensor

from lerobot_drail.blocks.nn import RunningMeanStd, make_obs_normalizer, mlp
from lerobot_drail.blocks.optim import build_optimizer
from lerobot_drail.blocks.vision import ConvMLP, to_unit_frames
from lerobot_drail.rewards.configuration_base import AdversarialRewardConfig

# log(1e-20): the lowest `reward_type="gail"` reward, as the original's log(D + 1e-20).
GAIL_REWARD_FLOOR = math.log(1e-20)


class AdversarialRewardModel(PreTrainedRewardModel):
    """Base of the discriminators. Subclasses implement `logits_normalized` (the classifier
    logit log D - log(1 - D)); GAIL-style losses and rewards follow from it, WAIL overrides
    `discriminator_loss_normalized` and `reward_normalized`."""

    config_class = AdversarialRewardConfig
    name = "adversarial"

    def __init__(self, config: AdversarialRewardConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        if not config.input_features and dataset_meta is not None:
            config.set_dims(
                _dataset_obs_shape(dataset_meta.features), dataset_meta.features[ACTION]["shape"][0]
            )
        config.validate_features()
        self.config = config
        self.is_image = config.image_shape is not None
        self.obs_normalizer = make_obs_normalizer(config.obs_shape, clip=config.obs_clip)
        # Running statistics of the discounted reward return (used when normalize_reward).
        self.return_normalizer = RunningMeanStd((), clip=None)

    def share_obs_normalizer(self, normalizer: torch.nn.Module) -> None:
        """Normalise observations with `normalizer`, the policy's (which the rollouts update), so
        that the discriminator judges states exactly as the policy saw them; its buffers are then
        saved with both models."""
        self.obs_normalizer = normalizer

    # --- inputs -------------------------------------------------------------------------------
    def model_input(self, obs_n: Tensor, actions: Tensor) -> Tensor:
        return obs_n if self.config.state_only else torch.cat([obs_n, actions], dim=-1)

    def image_inputs(self, obs_n: Tensor, actions: Tensor) -> list[Tensor]:
        """Inputs of an image discriminator network: [frames in [0, 1], actions] (frames only
        with `state_only`)."""
        frames = to_unit_frames(obs_n)
        return [frames] if self.config.state_only else [frames, actions.to(frames.dtype)]

    def scalar_network(self) -> torch.nn.Module:
        """A tanh network with one output over the model's inputs (GAIL's logit, WAIL's critic):
        for frames the CNN trunk plus MLP over `image_inputs` (`vision.ConvMLP`), for vectors an
        MLP over `model_input`."""
        config = self.config
        if self.is_image:
            extra = 0 if config.state_only else config.action_dim
            return ConvMLP(config.image_shape, extra, config.hidden_dims, 1, "tanh", config.cnn_feature_dim)
        return mlp(config.input_dim, config.hidden_dims, 1, activation="tanh")

    # --- to implement -------------------------------------------------------------------------
    def logits_normalized(self, obs_n: Tensor, actions: Tensor, n_evaluations: int = 1) -> Tensor:
        """log D(s, a) - log(1 - D(s, a)), shape (B,).

        `n_evaluations` > 1 says the batch is that many equal, independent evaluations
        stacked together (diffusion discriminators draw their timesteps per evaluation)."""
        raise NotImplementedError

    def discriminator_loss_normalized(
        self, expert_obs: Tensor, expert_actions: Tensor, agent_obs: Tensor, agent_actions: Tensor
    ) -> tuple[Tensor, dict[str, float]]:
        """BCE(D(expert), 1) + BCE(D(agent), 0), each averaged over its batch."""
        n_expert = expert_obs.shape[0]
        logits = self.logits_normalized(
            torch.cat([expert_obs, agent_obs]),
            torch.cat([expert_actions, agent_actions]),
            n_evaluations=2 if agent_obs.shape[0] == n_expert else 1,
        )
        loss, stats = bce_loss(logits, n_expert)
        return loss, {key: value.item() for key, value in stats.items()}

    def reward_normalized(self, obs_n: Tensor, actions: Tensor) -> Tensor:
        """The policy's reward before return normalisation: log D - log(1 - D) + offset, or
        with `reward_type="gail"` log D + offset = -softplus(-logit) + offset."""
        return self.reward_from_logits(self.logits_normalized(obs_n, actions))

    def reward_from_logits(self, logits: Tensor) -> Tensor:
        """`reward_normalized` from the logits."""
        if self.config.reward_type == "gail":
            # log(D + 1e-20) in the original: log D, floored where D < 1e-20.
            logits = F.softplus(-logits).neg_().clamp_min_(GAIL_REWARD_FLOOR)
        return logits + self.config.reward_offset

    # --- LeRobot API (raw observations) -------------------------------------------------------
    def normalize_obs(self, obs: Tensor) -> Tensor:
        if self.is_image:
            return obs  # uint8 or [0, 1] frames; the image networks scale them
        return self.obs_normalizer.normalize(obs.to(torch.float32))

    @property
    def is_trainable(self) -> bool:
        """False: adversarial training needs the policy's rollouts (`lerobot-drail-train`), not a
        dataset alone as `lerobot-train` has."""
        return False

    @torch.no_grad()
    def predict_reward(self, batch: dict[str, Tensor]) -> Tensor:
        """Reward of each (observation.state or observation.image, action) pair of a LeRobot
        batch, shape (B,)."""
        key = self.config.obs_key
        return self.reward_normalized(self.normalize_obs(batch[key]), batch[ACTION].to(torch.float32))

    def forward(self, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """Discriminator loss on `{"expert": lerobot_batch, "agent": lerobot_batch}` (raw observations)."""
        expert, agent, key = batch["expert"], batch["agent"], self.config.obs_key
        return self.discriminator_loss_normalized(
            self.normalize_obs(expert[key]),
            expert[ACTION].to(torch.float32),
            self.normalize_obs(agent[key]),
            agent[ACTION].to(torch.float32),
        )

    def make_optimizer(self) -> torch.optim.Optimizer:
        """The config's optimizer preset over the trainable parameters, flushing denormals."""
        params = [p for p in self.parameters() if p.requires_grad]
        return build_optimizer(params, self.config.get_optimizer_preset(), flush_denormals=True)

    def push_model_to_hub(self, cfg, *args: Any, **kwargs: Any) -> None:  # noqa: D401
        """Not supported: publish reward models with `lerobot-drail-push`."""
        raise NotImplementedError("publish reward models with lerobot-drail-push")


def bce_loss(logits: Tensor, n_expert: int) -> tuple[Tensor, dict[str, Tensor]]:
    """BCE(D(expert), 1) + BCE(D(agent), 0) of logits ordered [expert, agent], each averaged over
    its part, and its statistics as detached 0-d tensors (disc_loss, d_expert, d_agent)."""
    expert_logits, agent_logits = logits[:n_expert], logits[n_expert:]
    expert_loss = F.softplus(-expert_logits).mean()
    agent_loss = F.softplus(agent_logits).mean()
    with torch.no_grad():
        stats = {
            "disc_loss": expert_loss + agent_loss,
            "d_expert": torch.sigmoid(expert_logits).mean(),
            "d_agent": torch.sigmoid(agent_logits).mean(),
        }
    return expert_loss + agent_loss, stats


def bce_loss_grad(logits: Tensor, n_expert: int) -> tuple[dict[str, Tensor], Tensor]:
    """`bce_loss`'s statistics and its gradient with respect to the logits, without autograd."""
    expert_logits, agent_logits = logits[:n_expert], logits[n_expert:]
    sigmoid_neg_expert = torch.sigmoid(-expert_logits)
    sigmoid_agent = torch.sigmoid(agent_logits)
    stats = {
        "disc_loss": F.softplus(-expert_logits).mean() + F.softplus(agent_logits).mean(),
        "d_expert": torch.sigmoid(expert_logits).mean(),
        "d_agent": sigmoid_agent.mean(),
    }
    # d softplus(-x) / dx = -sigmoid(-x), d softplus(x) / dx = sigmoid(x)
    grad = torch.cat([sigmoid_neg_expert / -n_expert, sigmoid_agent / agent_logits.shape[0]])
    return stats, grad


def _dataset_obs_shape(features: dict[str, Any]) -> tuple[int, ...]:
    """Observation shape from LeRobot dataset features: an `observation.image` stored HWC
    (channels last, as the image writer stores it) becomes (C, H, W)."""
    if OBS_IMAGE in features:
        shape = tuple(features[OBS_IMAGE]["shape"])
        names = features[OBS_IMAGE].get("names") or []
        if len(shape) == 3 and len(names) == 3 and names[2] in ("channel", "channels"):
            return shape[2], shape[0], shape[1]
        return shape
    return (features[OBS_STATE]["shape"][0],)
