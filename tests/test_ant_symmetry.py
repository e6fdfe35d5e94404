"""The ant's symmetries map observations and actions exactly as the simulation does."""

import mujoco
import numpy as np
import pytest

from lerobot_drail.tasks.ant import AntReachEnv
from lerobot_drail.tasks.ant_symmetry import ELEMENTS, element_for_goal


def _xy(element, xy: np.ndarray) -> np.ndarray:
    """A horizontal position or direction under the element (mirror x -> -x, then quarter turns)."""
    x, y = (-xy[0], xy[1]) if element.mirror else (xy[0], xy[1])
    for _ in range(element.quarter_turns):
        x, y = -y, x
    return np.array([x, y])


@pytest.mark.parametrize("element", ELEMENTS, ids=repr)
def test_the_copy_moves_like_the_original(element):
    rng = np.random.default_rng(0)
    original = AntReachEnv(noise=0.05)
    original.reset(seed=3)
    for _ in range(15):
        original.step(rng.uniform(-1, 1, 8))
    obs = original._observe().copy()
    # The copy: the same situation rotated / mirrored, built from the mapped observation.
    mapped = element.observation(obs.astype(np.float64))
    copy = AntReachEnv(noise=0.0)
    copy.reset(seed=0)
    copy.ant.set_state(np.concatenate([_xy(element, original.data.qpos[:2]), mapped[0:13]]), mapped[13:27])
    copy.goal = _xy(element, original.goal)
    mujoco.mj_forward(copy.model, copy.data)
    np.testing.assert_allclose(copy._observe()[:27], mapped[:27], atol=1e-6)
    for _ in range(5):
        action = rng.uniform(-1, 1, 8)
        real_next, real_reward, *_ = original.step(element.action_back(action))
        copy_next, copy_reward, *_ = copy.step(action)
        np.testing.assert_allclose(element.observation(real_next), copy_next, atol=2e-5)
        assert real_reward == pytest.approx(copy_reward, abs=1e-5)


def test_the_eight_elements_are_distinct_and_cover_every_direction():
    obs = np.random.default_rng(1).normal(size=107)
    images = {tuple(np.round(e.observation(obs), 9)) for e in ELEMENTS}
    assert len(images) == 8
    for degrees in np.linspace(0.0, 359.0, 73):
        goal = np.zeros(107)
        goal[105:107] = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
        element = element_for_goal(goal)
        angle = element.angle(degrees)
        assert 135.0 - 1e-9 <= angle <= 180.0 + 1e-9
        mapped = element.observation(goal)[105:107]
        assert np.degrees(np.arctan2(mapped[1], mapped[0])) % 360.0 == pytest.approx(angle, abs=1e-6)


def test_the_shipped_expert_acts_through_the_element_of_its_episode():
    from lerobot_drail.experts import PolicyExpert
    from lerobot_drail.tasks import get_task

    task = get_task("ant_reach")
    expert = task.make_expert()
    env = AntReachEnv()
    obs, _ = env.reset(seed=7)
    with pytest.raises(RuntimeError, match="reset"):
        expert.act(obs)
    expert.reset(env, obs)
    element = element_for_goal(obs)
    plain = PolicyExpert("ant_reach")  # the same policy without the symmetry
    np.testing.assert_allclose(expert.act(obs), element.action_back(plain.act(element.observation(obs))))
    assert "symmetries" in expert.summary


def test_convert_records_ant_reach_demonstrations_with_the_shipped_expert(tmp_path):
    from lerobot_drail.data.load import load_expert_transitions
    from lerobot_drail.scripts import convert
    from lerobot_drail.tasks import get_task

    root = tmp_path / "ant_reach"
    convert.main([f"--root={root}", "--task=ant_reach", "--n_episodes=2"])
    data = load_expert_transitions(root, task=get_task("ant_reach"))
    assert data.n_episodes == 2 and data.obs.shape[1] == 107
    # the expert acts on live contact forces; the demonstrations hold the learners' view: none
    assert bool((data.obs[:, 27:105] == 0).all()) and bool((data.obs[:, 13:27] != 0).any())
    card = (root / "README.md").read_text()
    assert "eight symmetries" in card and "{" not in card.split("---", 2)[2].split("## Regenerate")[0]
