"""The run configs carry the values of the authors' run configs (docs/protocol-audit.md).

Each row is (config file, dotted field, value as the original ran it); the audit table cites the
original file each value was read from.
"""

from __future__ import annotations

import operator

import pytest
from factories import parse_train_config

AUDITED = [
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
    ("sine/gail", "reward_model.hidden_dims", [64, 64, 64, 64]),
]


@pytest.mark.parametrize(("config", "field", "value"), AUDITED, ids=[f"{c}:{f}" for c, f, _ in AUDITED])
def test_config_matches_the_original_run(config, field, value):
    cfg = parse_train_config(f"configs/{config}.yaml", {})
    got = operator.attrgetter(field)(cfg)
    assert got == (pytest.approx(value) if isinstance(value, float) else value)
