"""The run configs carry the values of the authors' run configs (docs/protocol-audit.md).

Each row is (config file, dotted field, value as the original ran it); the audit table cites the
original file each value was read from.
"""

from __future__ import annotations

import operator

import pytest
from factories import parse_train_config

AUDITED = [
    # Maze BC (configs/maze/50/bc.yaml): depth 3 = 3 tanh hidden layers of 256; actions scaled by
    # their std, the output clipped before it is scaled back (--il-*-action-norm, --clip-actions).
    ("maze/bc", "policy.hidden_dims", [256, 256, 256]),
    ("maze/bc", "policy.action_std_scaling", True),
    # AntReach (NVlabs/DRAIL configs/ant/0.03/*.yaml): DRAIL disc-lr 2e-4, entropy 0.003 and
    # traj-frac 0.5 for every method (BC / DP: 0.5 x the 0.8 training split).
    ("ant_reach/drail", "reward_model.learning_rate", 2e-4),
    ("ant_reach/drail", "ppo.entropy_coef", 3e-3),
    ("ant_reach/drail", "dataset.fraction", 0.5),
    ("ant_reach/diffail", "dataset.fraction", 0.5),
    ("ant_reach/gail", "dataset.fraction", 0.5),
    ("ant_reach/gail_gp", "dataset.fraction", 0.5),
    ("ant_reach/wail", "dataset.fraction", 0.5),
    ("ant_reach/bc", "dataset.fraction", 0.4),
    ("ant_reach/diffusion_mlp", "dataset.fraction", 0.4),
    # FetchPush (configs/push/1.50/20311): GAIL / GAIL-GP policy lr 1e-4; BC on 80 %; DP 15000 epochs.
    ("fetch_push/gail", "policy.optimizer_lr", 1e-4),
    ("fetch_push/gail_gp", "policy.optimizer_lr", 1e-4),
    ("fetch_push/bc", "dataset.fraction", 0.8),
    ("fetch_push/diffusion_mlp", "epochs", 15000),
    # FetchPick (configs/pick/1.50): 10 PPO epochs for DiffAIL, GAIL, GAIL-GP, WAIL; 5 for DRAIL.
    ("fetch_pick/drail", "ppo.n_epochs", 5),
    ("fetch_pick/diffail", "ppo.n_epochs", 10),
    ("fetch_pick/gail", "ppo.n_epochs", 10),
    ("fetch_pick/gail_gp", "ppo.n_epochs", 10),
    ("fetch_pick/wail", "ppo.n_epochs", 10),
    # Discriminator passes over the expert set (n-drail-epochs / n-gail-epochs / n-wail-epochs).
    ("fetch_pick/drail", "reward_model.disc_epochs", 5),
    ("fetch_pick/diffail", "reward_model.disc_epochs", 10),
    ("fetch_pick/gail", "reward_model.disc_epochs", 10),
    ("fetch_pick/gail_gp", "reward_model.disc_epochs", 10),
    ("fetch_pick/wail", "reward_model.disc_epochs", 1),
    ("hand_rotate/drail", "reward_model.disc_epochs", 1),
    ("hand_rotate/diffail", "reward_model.disc_epochs", 5),
    ("hand_rotate/gail", "reward_model.disc_epochs", 5),
    ("hand_rotate/gail_gp", "reward_model.disc_epochs", 5),
    ("hand_rotate/wail", "reward_model.disc_epochs", 5),
    ("fetch_push/drail", "reward_model.disc_epochs", 1),
    # HandRotate (configs/hand/1.50): WAIL 10 PPO epochs.
    ("hand_rotate/wail", "ppo.n_epochs", 10),
    ("hand_rotate/drail", "ppo.n_epochs", 5),
    # Walker (configs/walker/5traj): DRAIL disc-lr 1e-4; WAIL disc-lr 5e-7, state only; DP 10000 epochs.
    ("walker/drail", "reward_model.learning_rate", 1e-4),
    ("walker/wail", "reward_model.learning_rate", 5e-7),
    ("walker/wail", "reward_model.state_only", True),
    ("walker/gail", "reward_model.state_only", True),
    ("walker/diffusion_mlp", "epochs", 10000),
    # Sine (configs/sine): policy lr 1e-6, 10 PPO epochs, entropy 1e-3; GAIL depth-4 default.
    ("sine/drail", "policy.optimizer_lr", 1e-6),
    ("sine/drail", "ppo.n_epochs", 10),
    ("sine/drail", "ppo.entropy_coef", 1e-3),
    ("sine/gail", "policy.optimizer_lr", 1e-6),
    ("sine/gail", "ppo.n_epochs", 10),
    ("sine/gail", "ppo.entropy_coef", 1e-3),
    ("sine/gail", "reward_model.hidden_dims", [64] * 5),
    # GAIL / GAIL-GP / WAIL discriminators (rlf InjectNet): a tanh input layer, then discrim-depth
    # tanh layers (default 4; 3 on FetchPick and HandRotate, 128 wide there), a linear output.
    *[
        (f"{t}/{m}", "reward_model.hidden_dims", [width] * layers)
        for t, width, layers in (
            ("maze", 64, 5),
            ("fetch_push", 64, 5),
            ("fetch_pick", 64, 4),
            ("hand_rotate", 128, 4),
            ("ant_reach", 64, 5),
            ("walker", 64, 5),
        )
        for m in ("gail", "gail_gp", "wail")
    ],
    # Which action PPO and the discriminator see (--clip-actions): clipped on Walker only.
    *[(f"walker/{m}", "ppo.clip_actions", True) for m in ("drail", "diffail", "gail", "gail_gp", "wail")],
    # Time-limit truncations: bootstrapped (--use-proper-time-limits) everywhere but Walker.
    *[
        (f"walker/{m}", "ppo.bootstrap_truncations", False)
        for m in ("drail", "diffail", "gail", "gail_gp", "wail")
    ],
    *[
        (f"{t}/drail", "ppo.bootstrap_truncations", True)
        for t in ("maze", "fetch_push", "fetch_pick", "hand_rotate", "ant_reach")
    ],
    *[
        (f"{t}/drail", "ppo.clip_actions", False)
        for t in ("maze", "fetch_push", "fetch_pick", "hand_rotate", "ant_reach", "car_racing", "sine")
    ],
    # Diffusion Policy (rlf/algos/il/dp.py, drail/ddpm/policy_model.py): no clamp in the chain,
    # beta_k noise at every step; actions in std units on FetchPick and HandRotate only
    # (--il-in-action-norm --il-out-action-norm in configs/pick/*/ and configs/hand/*/).
    *[
        row
        for t in ("maze", "fetch_push", "fetch_pick", "hand_rotate", "ant_reach", "walker")
        for row in (
            (f"{t}/diffusion_mlp", "policy.clip_sample", None),
            (f"{t}/diffusion_mlp", "policy.sampling_variance", "beta"),
            (f"{t}/diffusion_mlp", "policy.action_std_scaling", t in ("fetch_pick", "hand_rotate")),
        )
    ],
    # CarRacing: GAIL's reward log D (--reward-type gail) for DRAIL, DiffAIL and GAIL.
    *[
        (f"car_racing/{m}", "reward_model.reward_type", "gail")
        for m in ("drail", "diffail", "gail", "gail_gp")
    ],
]


@pytest.mark.parametrize(("config", "field", "value"), AUDITED, ids=[f"{c}:{f}" for c, f, _ in AUDITED])
def test_config_matches_the_original_run(config, field, value):
    cfg = parse_train_config(f"configs/{config}.yaml", {})
    got = operator.attrgetter(field)(cfg)
    assert got == (pytest.approx(value) if isinstance(value, float) else value)


# BC / Diffusion Policy state normalisation: the original's --bc-state-norm (default False), on in
# Maze BC and in the HandRotate and Walker BC and the FetchPick / HandRotate / Walker DP configs.
STATE_NORMALISATION = {
    **{
        f"{t}/bc": t in ("maze", "hand_rotate", "walker")
        for t in ("maze", "fetch_push", "fetch_pick", "hand_rotate", "ant_reach", "walker")
    },
    **{
        f"{t}/diffusion_mlp": t in ("fetch_pick", "hand_rotate", "walker")
        for t in ("maze", "fetch_push", "fetch_pick", "hand_rotate", "ant_reach", "walker")
    },
}


@pytest.mark.parametrize(("config", "normalised"), STATE_NORMALISATION.items())
def test_offline_state_normalisation_matches_the_original_run(config, normalised):
    from lerobot.configs.types import NormalizationMode

    cfg = parse_train_config(f"configs/{config}.yaml", {})
    expected = NormalizationMode.MEAN_STD if normalised else NormalizationMode.IDENTITY
    assert cfg.policy.normalization_mapping["STATE"] is expected


class _StubRewardModel:
    """Records which expert / agent samples each discriminator step sees."""

    def __init__(self, batch_size: int, disc_epochs: int):
        import types

        import torch

        self.config = types.SimpleNamespace(batch_size=batch_size, disc_epochs=disc_epochs)
        self.weight = torch.nn.Parameter(torch.zeros(1))
        self.calls: list[tuple[list[int], list[int]]] = []

    def discriminator_loss_normalized(self, expert_obs, expert_actions, agent_obs, agent_actions):
        self.calls.append((expert_obs[:, 0].long().tolist(), agent_obs[:, 0].long().tolist()))
        return (self.weight * 0).sum(), {"loss": 1.0}


class _StubRollout:
    def __init__(self, n: int):
        import torch

        self._obs = torch.arange(n, dtype=torch.float32).view(n, 1)

    def flat(self, name: str):
        return self._obs if name == "obs" else self._obs.clone()


@pytest.mark.parametrize(("epochs", "steps"), [(1, 2), (3, 6), (10, 8)])
def test_disc_epochs_repeat_the_expert_set_as_the_original_loop(epochs, steps):
    # 10 expert samples (2 full batches of 4), 32 agent samples (8 batches): the original takes
    # min(8, epochs x 2) steps, each agent sample at most once, the expert set reshuffled per pass.
    import torch

    from lerobot_drail.training.online import update_discriminator

    torch.manual_seed(0)
    model = _StubRewardModel(batch_size=4, disc_epochs=epochs)
    expert = torch.arange(100, 110, dtype=torch.float32).view(10, 1)
    update_discriminator(
        model, torch.optim.SGD([model.weight], lr=0.1), expert, expert.clone(), _StubRollout(32)
    )
    assert len(model.calls) == steps
    agent = [i for _, a in model.calls for i in a]
    assert len(agent) == len(set(agent)) == 4 * steps
    for p in range(0, steps, 2):  # each pass over the expert set: 8 distinct samples
        seen = model.calls[p][0] + model.calls[p + 1][0]
        assert len(set(seen)) == 8 and set(seen) <= set(range(100, 110))


def test_one_disc_epoch_draws_as_before():
    # disc_epochs 1 keeps the earlier single-pass draws exactly (same RNG calls).
    import torch

    from lerobot_drail.training.online import update_discriminator

    torch.manual_seed(5)
    model = _StubRewardModel(batch_size=4, disc_epochs=1)
    expert = torch.arange(100, 140, dtype=torch.float32).view(40, 1)
    update_discriminator(
        model, torch.optim.SGD([model.weight], lr=0.1), expert, expert.clone(), _StubRollout(24)
    )
    torch.manual_seed(5)
    n = min(24 // 4, 40 // 4)
    agent_order = torch.randperm(24)[: n * 4].view(n, 4)
    expert_order = torch.randperm(40)[: n * 4].view(n, 4) + 100
    assert model.calls == [(e.tolist(), a.tolist()) for e, a in zip(expert_order, agent_order, strict=True)]


def test_disc_epochs_is_validated():
    from lerobot_drail.rewards.drail.configuration_drail import DrailConfig

    assert DrailConfig().disc_epochs == 1
    with pytest.raises(ValueError, match="disc_epochs"):
        DrailConfig(disc_epochs=0)


class _RecordingRollout:
    """A rollout whose stored actions (`actions`) and executed actions (`env_actions`) differ."""

    def __init__(self, n: int):
        import torch

        self.n_steps, self.n_envs = n, 1
        self._fields = {
            "obs": torch.arange(n, dtype=torch.float32).view(n, 1),
            "actions": torch.full((n, 1), 3.0),  # an unclipped sample
            "env_actions": torch.full((n, 1), 1.0),  # what the env executed
            "done": torch.zeros(n, 1),
        }
        self.rewards = torch.zeros(n, 1)

    def flat(self, name: str):
        return self._fields[name]

    @property
    def done(self):
        return self._fields["done"]


@pytest.mark.parametrize(("action_field", "expected"), [("actions", 3.0), ("env_actions", 1.0)])
def test_the_discriminator_and_the_relabel_see_the_stored_action(action_field, expected):
    """The original's discriminator scores and trains on the rollout storage's action (drail.py
    `_compute_discrim_reward`: `storage.actions`), the raw sample unless --clip-actions; with
    `ppo.reward_on_executed_action` both see the executed (clipped) action instead."""
    import types

    import torch

    from lerobot_drail.training.online import relabel_rewards, update_discriminator

    seen: list[float] = []

    class Model(_StubRewardModel):
        def discriminator_loss_normalized(self, expert_obs, expert_actions, agent_obs, agent_actions):
            seen.extend(agent_actions.flatten().tolist())
            return super().discriminator_loss_normalized(expert_obs, expert_actions, agent_obs, agent_actions)

    model = Model(batch_size=4, disc_epochs=1)
    expert = torch.zeros(8, 1)
    optimizer = torch.optim.SGD([model.weight], lr=0.1)
    update_discriminator(model, optimizer, expert, expert, _RecordingRollout(8), action_field=action_field)
    assert seen and set(seen) == {expected}

    scorer = types.SimpleNamespace(
        config=types.SimpleNamespace(normalize_reward=False),
        reward_normalized=lambda obs, actions: actions.sum(-1),
    )
    rollout = _RecordingRollout(8)
    relabel_rewards(scorer, rollout, torch.zeros(1), action_field=action_field)
    assert rollout.rewards.flatten().tolist() == [expected] * 8


@pytest.mark.parametrize("executed", [False, True])
def test_the_loop_scores_the_action_the_config_names(maze_dataset, tmp_path, executed):
    """An iteration of the online loop: with `ppo.reward_on_executed_action` the discriminator
    trains on and the relabel scores the executed (clipped) actions while PPO keeps the raw
    samples; without it both see the raw samples (Maze's PPO samples leave [-1, 1] at std 1)."""
    import torch
    from factories import parse_train_config
    from test_train import TINY_ARGS

    from lerobot_drail.tasks import get_task
    from lerobot_drail.training.online import OnlineLoop

    args = {**TINY_ARGS, "dataset.root": str(maze_dataset), "output_dir": str(tmp_path / "run")}
    args["ppo.reward_on_executed_action"] = str(executed).lower()
    loop = OnlineLoop(parse_train_config("configs/maze/drail.yaml", args), get_task("maze"))
    scored: list[torch.Tensor] = []
    trained: list[torch.Tensor] = []
    relabel, step = loop.reward_model.fused_reward_normalized, loop.disc_step
    loop.reward_model.fused_reward_normalized = lambda obs, actions: (
        scored.append(actions.clone()) or relabel(obs, actions)
    )
    loop.disc_step = lambda eo, ea, ao, aa: trained.append(aa.clone()) or step(eo, ea, ao, aa)
    try:
        loop.iteration()
        rollout = loop.collector.rollout
        assert not torch.equal(rollout.actions, rollout.env_actions)  # some samples were clipped
        expected = rollout.flat("env_actions" if executed else "actions")
        assert len(scored) == 1 and torch.equal(scored[0], expected)
        rows = {tuple(row) for row in expected.tolist()}
        assert trained and all(tuple(row) in rows for batch in trained for row in batch.tolist())
    finally:
        loop.close()


@pytest.mark.parametrize("reward_type", ["airl", "gail"])
def test_reward_types_are_the_originals(reward_type):
    """`airl`: log D - log(1 - D); `gail`: log(D + 1e-20) as the original's --reward-type gail
    (drail.py `_compute_discrim_reward`, gail.py), with D = sigmoid(logit)."""
    import math

    import torch

    from lerobot_drail.rewards.gail.configuration_gail import GAILConfig
    from lerobot_drail.rewards.gail.modeling_gail import GAILRewardModel

    config = GAILConfig(reward_type=reward_type, reward_offset=0.5)
    config.set_dims(3, 2)
    model = GAILRewardModel(config)
    logits = torch.tensor([-100.0, -30.0, -2.0, 0.0, 1.5, 30.0])
    d = [1 / (1 + math.exp(-x)) for x in logits.tolist()]
    expected = logits.tolist() if reward_type == "airl" else [math.log(v + 1e-20) for v in d]
    got = model.reward_from_logits(logits.clone())
    assert got.tolist() == pytest.approx([e + 0.5 for e in expected], rel=1e-5, abs=1e-5)
