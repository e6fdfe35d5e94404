"""WAIL: a Wasserstein critic whose value is the reward."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_drail.rewards.base import AdversarialRewardModel
from lerobot_drail.rewards.wail.configuration_wail import WAILConfig


class WAILRewardModel(AdversarialRewardModel):
    """Critic D(x), x = concat(s, a) (s only with `state_only`); reward = D (+ offset).

    Loss = -mean D(x_E) + mean D(x_pi) + [epsilon > 0] mean((D(x_E) - D(x_pi) - ||x_E - x_pi||)^2) / (4 epsilon),
    the regulariser pairing the i-th expert and i-th agent sample of the minibatch. (Seguy et
    al.'s L2-regularised dual takes the positive part inside the square; method-facts specifies
    the plain square, which is what is implemented.) `logits_normalized` returns D itself:
    WAIL has no classifier, so D is not a logit.

    Images: D = MLP(concat(CNN(frames), a)) (`vision.ConvMLP`); the transport cost is the
    Euclidean distance between the flattened ([0, 1] frames, action) pairs.
    """

    config_class = WAILConfig
    name = "wail"

    def __init__(self, config: WAILConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_stats=dataset_stats, dataset_meta=dataset_meta, **kwargs)
        self.net = self.scalar_network()

    def critic(self, x: Tensor | list[Tensor]) -> Tensor:
        """D of one input tensor (vectors) or of the `image_inputs` list (images)."""
        return (self.net(*x) if isinstance(x, list) else self.net(x)).squeeze(-1)

    def inputs(self, obs_n: Tensor, actions: Tensor) -> Tensor | list[Tensor]:
        return self.image_inputs(obs_n, actions) if self.is_image else self.model_input(obs_n, actions)

    def logits_normalized(self, obs_n: Tensor, actions: Tensor, n_evaluations: int = 1) -> Tensor:
        return self.critic(self.inputs(obs_n, actions))

    def discriminator_loss_normalized(
        self, expert_obs: Tensor, expert_actions: Tensor, agent_obs: Tensor, agent_actions: Tensor
    ) -> tuple[Tensor, dict[str, float]]:
        x_e, x_a = self.inputs(expert_obs, expert_actions), self.inputs(agent_obs, agent_actions)
        d_e, d_a = self.critic(x_e), self.critic(x_a)
        loss = -d_e.mean() + d_a.mean()
        stats = {"wasserstein": -loss.item(), "d_expert": d_e.mean().item(), "d_agent": d_a.mean().item()}
        if self.config.epsilon > 0:
            if isinstance(x_e, list):  # images: one flat vector per sample
                x_e = torch.cat([x.flatten(1) for x in x_e], dim=1)
                x_a = torch.cat([x.flatten(1) for x in x_a], dim=1)
            n = min(x_e.shape[0], x_a.shape[0])
            cost = (x_e[:n] - x_a[:n]).norm(dim=-1)
            reg = (d_e[:n] - d_a[:n] - cost).square().mean() / (4 * self.config.epsilon)
            loss = loss + reg
            stats["transport_reg"] = reg.item()
        stats["disc_loss"] = loss.item()
        return loss, stats

    def reward_normalized(self, obs_n: Tensor, actions: Tensor) -> Tensor:
        """D(s, a) + offset."""
        return self.logits_normalized(obs_n, actions) + self.config.reward_offset
