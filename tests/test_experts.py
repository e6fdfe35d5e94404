"""The shipped RL experts load and reproduce the evaluation recorded in their expert_info.json."""

import pytest

from lerobot_drail.data.expert_eval import evaluate_expert
from lerobot_drail.experts import EXPERT_INFO, EXPERTS_DIR
from lerobot_drail.runs.evaluation import evaluate_policy
from lerobot_drail.tasks import get_task

SHIPPED = sorted(p.parent.name for p in EXPERTS_DIR.glob(f"*/{EXPERT_INFO}"))


def test_walker_expert_is_shipped():
    assert "walker" in SHIPPED


@pytest.mark.parametrize("task_name", SHIPPED)
def test_shipped_expert_reproduces_its_recorded_evaluation(task_name):
    """The first batch of the recorded episodes, batched as recorded, scores as recorded.

    Episode by episode the numbers agree only on the recording machine: MuJoCo's floating-point
    results differ across CPUs, and a 1000-step Walker episode diverges from them (one episode
    of the shipped expert stumbles to 3940 on another machine). So the batch's mean is compared,
    with a margin of 10 % of the return (20 points of success rate)."""
    task = get_task(task_name)
    expert = task.make_expert()
    evaluation = expert.info["evaluation"]
    recorded = evaluation["expert"]
    seed = int(evaluation["seeds"].split("..")[0])
    if evaluation.get("runner") == "expert":  # recorded through the expert, as convert acts
        n = min(evaluation["replay_episodes"], recorded["n_episodes"])
        info = evaluate_expert(expert, task, n, seed, options=evaluation["options"])
    else:  # older records: the policy alone, batched
        n = min(evaluation["n_envs"], recorded["n_episodes"])
        policy = expert.policy
        policy.config.stochastic_eval = False
        info = evaluate_policy(
            policy, task, n, seed, n_envs=evaluation["n_envs"], options=evaluation["options"]
        )
    mean_return = sum(e["sum_reward"] for e in info["per_episode"]) / n
    recorded_return = sum(recorded["returns"][:n]) / n
    assert mean_return == pytest.approx(recorded_return, rel=0.1, abs=5.0)
    success_rate = sum(e["success"] for e in info["per_episode"]) / n
    recorded_rate = sum(recorded["successes"][:n]) / n
    assert success_rate >= recorded_rate - 0.2
    # ... and that measurement is far above uniform random actions on the same episodes.
    random = evaluation["random"]
    if task.success_metric:
        assert success_rate > random["pc_success"] / 100 + 0.3
    else:
        assert mean_return > random["return_mean"] + 500
