"""The shipped RL experts load and reproduce the evaluation recorded in their expert_info.json."""

import pytest

from lerobot_drail.evaluation import evaluate_policy
from lerobot_drail.experts import EXPERT_INFO, EXPERTS_DIR, PolicyExpert
from lerobot_drail.tasks import get_task

SHIPPED = sorted(p.parent.name for p in EXPERTS_DIR.glob(f"*/{EXPERT_INFO}"))


def test_walker_expert_is_shipped():
    assert "walker" in SHIPPED


@pytest.mark.parametrize("task_name", SHIPPED)
def test_shipped_expert_reproduces_its_recorded_evaluation(task_name):
    task = get_task(task_name)
    expert = PolicyExpert(task_name)
    evaluation = expert.info["evaluation"]
    recorded = evaluation["expert"]
    n = min(evaluation["n_envs"], recorded["n_episodes"])  # the first batch, batched as recorded
    policy = expert.policy
    policy.config.stochastic_eval = False
    seed = int(evaluation["seeds"].split("..")[0])
    info = evaluate_policy(policy, task, n, seed, n_envs=evaluation["n_envs"], options=evaluation["options"])
    returns = [e["sum_reward"] for e in info["per_episode"]]
    for got, want in zip(returns, recorded["returns"][:n], strict=True):
        assert got == pytest.approx(want, rel=0.01, abs=0.5)
    successes = [e["success"] for e in info["per_episode"]]
    assert successes == recorded["successes"][:n]
    # ... and that measurement is far above uniform random actions on the same episodes.
    random = evaluation["random"]
    if task.success_metric:
        assert sum(successes) / n > random["pc_success"] / 100 + 0.3
    else:
        assert sum(returns) / n > random["return_mean"] + 500
