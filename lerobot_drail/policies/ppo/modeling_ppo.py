"""PPO Gaussian actor-critic as a LeRobot policy."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import nn

from lerobot_drail.blocks.nn import ACTIVATIONS, make_obs_normalizer
from lerobot_drail.blocks.vision import CNNEncoder, orthogonal_conv_init_
from lerobot_drail.policies.ppo.configuration_ppo import PPOConfig

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


class TwinMLP(nn.Module):
    """Two MLP trunks of the same shape over the same input (actor and critic), computed as
    one batched matmul per layer. Mathematically two independent networks; fusing them halves
    the number of operations in the PPO update, where per-op overhead dominates."""

    def __init__(
        self, in_dim: int, hidden_dims: list[int], activation: str = "tanh", gain: float = math.sqrt(2)
    ):
        super().__init__()
        dims = [in_dim, *hidden_dims]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(dims[:-1], dims[1:], strict=True):
            w = torch.empty(2, fan_out, fan_in)
            for k in range(2):
                nn.init.orthogonal_(w[k], gain=gain)
            self.weights.append(nn.Parameter(w.transpose(1, 2).contiguous()))
            self.biases.append(nn.Parameter(torch.zeros(2, 1, fan_out)))
        self.act = ACTIVATIONS[activation]()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = x.unsqueeze(0).expand(2, *x.shape)
        for w, b in zip(self.weights, self.biases, strict=True):
            h = self.act(torch.baddbmm(b, h, w))
        return h[0], h[1]


_FUNCTIONAL_ACTIVATIONS = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}


class RolloutSampler:
    """`PPOPolicy.sample_normalized` and the values of `forward_normalized` for a loop that calls
    them many times with unchanged weights (the rollout), without the modules' per-call
    overhead: the same operations in the same order on the same parameter tensors, so bit for
    bit the same actions, log-probs and values, and the same draws from torch's generator.
    exp(+-log_std) are computed once, when it is built: build a new one after the weights change.
    No gradients (call it under `torch.no_grad` or `torch.inference_mode`)."""

    def __init__(self, policy: PPOPolicy):
        trunks = policy.trunks
        self.encoder = policy.encoder
        self.layers = list(zip(trunks.weights, trunks.biases, strict=True))
        self.act = _FUNCTIONAL_ACTIVATIONS[type(trunks.act)]
        self.action_weight, self.action_bias = policy.action_head.weight, policy.action_head.bias
        self.value_weight, self.value_bias = policy.value_head.weight, policy.value_head.bias
        self.log_std = policy.log_std.detach()
        self.std = torch.exp(self.log_std)
        self.inv_std = torch.exp(-self.log_std)

    def _trunks(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.encoder is not None:
            obs_n = self.encoder(obs_n)
        h = obs_n.unsqueeze(0).expand(2, *obs_n.shape)
        for w, b in self.layers:
            h = self.act(torch.baddbmm(b, h, w))
        return h.unbind(0)

    def value(self, obs_n: torch.Tensor) -> torch.Tensor:
        """V(obs_n), shape (B,)."""
        return F.linear(self._trunks(obs_n)[1], self.value_weight, self.value_bias).squeeze(-1)

    def sample(
        self,
        obs_n: torch.Tensor,
        action_out: torch.Tensor | None = None,
        log_prob_out: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(action, log-prob, value) as `sample_normalized`; the action and log-prob are written
        into `action_out` / `log_prob_out` (contiguous) when given."""
        actor_h, critic_h = self._trunks(obs_n)
        mean = F.linear(actor_h, self.action_weight, self.action_bias)
        value = F.linear(critic_h, self.value_weight, self.value_bias).squeeze(-1)
        action = torch.add(mean, torch.randn_like(mean).mul_(self.std), out=action_out)
        z = torch.sub(action, mean).mul_(self.inv_std)
        terms = z.square_().mul_(-0.5).sub_(self.log_std).sub_(LOG_SQRT_2PI)
        return action, torch.sum(terms, -1, out=log_prob_out), value


class PPOPolicy(PreTrainedPolicy):
    """Diagonal Gaussian policy with a state-independent log-std and a separate value trunk.

    All public methods take raw (unnormalised) observations, except the `*_normalized`
    helpers used inside the training loop. With an `observation.image` input, one
    `vision.CNNEncoder` (orthogonal init) feeds both MLP trunks and the observation
    normaliser is the identity (frames stay uint8 until the encoder scales them to [0, 1]).
    """

    config_class = PPOConfig
    name = "ppo"

    def __init__(self, config: PPOConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        action_dim = config.output_features[ACTION].shape[0]
        image_shape = config.image_shape
        self.encoder: CNNEncoder | None = None
        self.obs_normalizer = make_obs_normalizer(
            image_shape or config.input_features[OBS_STATE].shape, clip=config.obs_clip
        )
        if image_shape is None:
            obs_dim = config.input_features[OBS_STATE].shape[0]
        else:
            # Actor and critic share the CNN (the usual pixel PPO); their MLPs stay separate.
            self.encoder = CNNEncoder(image_shape, config.cnn_feature_dim)
            orthogonal_conv_init_(self.encoder)
            obs_dim = config.cnn_feature_dim
        self.trunks = TwinMLP(obs_dim, config.hidden_dims, config.activation)
        self.action_head = nn.Linear(config.hidden_dims[-1], action_dim)
        self.value_head = nn.Linear(config.hidden_dims[-1], 1)
        nn.init.orthogonal_(self.action_head.weight, gain=1.0)
        nn.init.zeros_(self.action_head.bias)
        nn.init.orthogonal_(self.value_head.weight, gain=math.sqrt(2))
        nn.init.zeros_(self.value_head.bias)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(config.init_log_std)))

    # --- training-loop API (normalised observations) ---------------------------------------
    def forward_normalized(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(action mean, value) for normalised observations (uint8 or [0, 1] frames for images)."""
        if self.encoder is not None:
            obs_n = self.encoder(obs_n)
        actor_h, critic_h = self.trunks(obs_n)
        return self.action_head(actor_h), self.value_head(critic_h).squeeze(-1)

    def log_prob(self, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        z = (actions - mean) * torch.exp(-self.log_std)
        return (-0.5 * z.square() - self.log_std - LOG_SQRT_2PI).sum(-1)

    def entropy(self) -> torch.Tensor:
        return (self.log_std + 0.5 + LOG_SQRT_2PI).sum()

    def sample_normalized(self, obs_n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample actions; returns (action, log-prob, value)."""
        mean, value = self.forward_normalized(obs_n)
        action = mean + torch.randn_like(mean) * torch.exp(self.log_std)
        return action, self.log_prob(mean, action), value

    def sampler(self) -> RolloutSampler:
        """A `RolloutSampler` of the current weights (build a new one after they change)."""
        return RolloutSampler(self)

    # --- LeRobot policy API (raw observations) ---------------------------------------------
    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        pass

    def forward(self, batch: dict[str, torch.Tensor], reduction: str = "mean"):
        raise NotImplementedError(
            "ppo is trained online by lerobot-drail-train (rollouts + adversarial rewards), "
            "not from a fixed dataset with lerobot-train"
        )

    @torch.no_grad()
    def select_action(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        obs = batch[self.config.obs_key]
        if self.encoder is None:
            obs = obs.to(torch.float32)
        obs_n = self.obs_normalizer.normalize(obs)
        mean, _ = self.forward_normalized(obs_n)
        if self.config.stochastic_eval:
            return mean + torch.randn_like(mean) * torch.exp(self.log_std)
        return mean

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        return self.select_action(batch).unsqueeze(1)
