"""Where FetchPick episodes fail, and what the run's own reward model pays for them.

Over 100 episodes (reset seeds 1000 to 1099, the evaluation's seeds) per source at the training
options (noise 1.50), each failed episode is put in one class by the block's height above its
start:
  never lifted    the block never rose 2 cm;
  dropped         it rose 2 cm, and is below that at the episode's end;
  held, short     it is 2 cm up or more at the end, the goal not reached (the time limit).
For "never lifted" it gives where the gripper spent the episode's last 20 steps: its median
distance to the point 3 cm above the block (the end of the expert's first phase) and its median
finger opening. Each episode is also placed by whether its block, and its goal, lie in the boxes
of the demonstrations' noise level (1.00) or only in those of the training level (1.50), and by
the goal's y offset from the initial gripper position (the boxes: -0.14 to -0.10 m at 1.00,
-0.16 to -0.10 at 1.50).

For a checkpoint of an adversarial run, its reward model (the same checkpoint's) scores every
episode's (observation, action) pairs as PPO saw them (`predict_reward` through
`make_adversarial_frame_scorer`, 8 draws per pair for the diffusion models, before any return
normalisation): the mean reward per step and per episode of successes and of failures.

python results/paper_budget/fetch_pick_failures.py expert <run>/checkpoints/<step> [...] \
    [--mean_actions]

`expert` is the recording expert acting at the training options (its episodes end on success,
as the learners' do). Policies act as in evaluation (`stochastic_eval` as trained: sampled
actions), or with their mean actions under `--mean_actions`.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lerobot_drail.rewards.scoring import make_adversarial_frame_scorer
from lerobot_drail.runs.checkpoint import find_checkpoint, load_policy, read_training_summary
from lerobot_drail.runs.evaluation import policy_actions
from lerobot_drail.scripts.score import load_reward_model, resolve_reward_dir
from lerobot_drail.tasks import get_task
from lerobot_drail.tasks.fetch import goal_box, object_box

LIFTED = 0.02
ABOVE = 0.03
SEEDS = range(1000, 1100)
OUTCOMES = ("success", "never lifted", "dropped", "held, short")
GOAL_Y_BINS = ((-0.16, -0.14), (-0.14, -0.12), (-0.12, -0.10))


def inside(offset: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.all(offset >= box[0] - 1e-9) and np.all(offset <= box[1] + 1e-9))


def episodes_of(ref: str, mean_actions: bool) -> list[dict]:
    task = get_task("fetch_pick")
    options = dict(task.train_options)
    policy, expert, pre, post = None, None, None, None
    if ref == "expert":
        expert = task.make_expert(seed=0)
    else:
        checkpoint = find_checkpoint(ref)
        options = read_training_summary(checkpoint.pretrained_dir).get("env_options") or options
        policy, pre, post, _ = load_policy(checkpoint)
        policy.eval()
        if mean_actions:
            policy.config.stochastic_eval = False
    env = task.make_env(**task.env_options(options))
    origin = env.fetch.unwrapped.initial_gripper_xpos[:2]
    torch.manual_seed(0)
    episodes = []
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        if expert is not None:
            expert.reset(env, obs)
        start_z, success = obs[5], False
        object_offset, goal_offset = obs[3:5] - origin, obs[13:15] - origin
        observations, actions = [], []
        with torch.inference_mode():
            while True:
                if expert is not None:
                    action = np.clip(expert.act(obs.astype(np.float32)), -1, 1)
                else:
                    batch = obs[None].astype(np.float32)
                    action = policy_actions(policy, batch, task, torch.device("cpu"), pre, post)[0]
                observations.append(obs.astype(np.float32))
                actions.append(np.asarray(action, dtype=np.float32))
                obs, _, terminated, truncated, info = env.step(action)
                success |= bool(info.get("is_success", False))
                if terminated or truncated:
                    break
        observations.append(obs.astype(np.float32))
        heights = np.array([o[5] for o in observations]) - start_z
        if success:
            outcome = "success"
        elif heights.max() < LIFTED:
            outcome = "never lifted"
        elif heights[-1] < LIFTED:
            outcome = "dropped"
        else:
            outcome = "held, short"
        last = np.stack(observations[-20:])
        above_block = np.linalg.norm(last[:, 6:9] + [0.0, 0.0, ABOVE], axis=1)
        episodes.append(
            {
                "outcome": outcome,
                "steps": len(actions),
                "object_in_box": inside(object_offset, object_box(1.0)),
                "goal_in_box": inside(goal_offset, goal_box(1.0)),
                "goal_y": float(goal_offset[1]),
                "hover_distance": float(np.median(above_block)),
                "fingers": float(np.median(last[:, 9:11].sum(axis=1))),
                "obs": np.stack(observations[:-1]),
                "actions": np.stack(actions),
            }
        )
    return episodes


def report(episodes: list[dict]) -> None:
    splits = (
        ("all", lambda e: True),
        ("block in the 1.00 box", lambda e: e["object_in_box"]),
        ("block outside it", lambda e: not e["object_in_box"]),
        ("goal in the 1.00 box", lambda e: e["goal_in_box"]),
        ("goal outside it", lambda e: not e["goal_in_box"]),
    ) + tuple(
        (f"goal y offset in [{lo:.2f}, {hi:.2f})", lambda e, lo=lo, hi=hi: lo <= e["goal_y"] < hi)
        for lo, hi in GOAL_Y_BINS
    )
    for where, keep in splits:
        chosen = [e for e in episodes if keep(e)]
        counts = {o: sum(e["outcome"] == o for e in chosen) for o in OUTCOMES}
        line = ", ".join(f"{o} {n}" for o, n in counts.items())
        print(f"  {where} ({len(chosen)}): {line}; success {counts['success'] / max(len(chosen), 1):.0%}")
    unlifted = [e for e in episodes if e["outcome"] == "never lifted"]
    if unlifted:
        hover = np.array([e["hover_distance"] for e in unlifted])
        fingers = np.array([e["fingers"] for e in unlifted])
        print(
            f"  never lifted, last 20 steps: median distance to 3 cm above the block per episode "
            f"{np.round(np.sort(hover), 3).tolist()} m; finger opening (sum) median {np.median(fingers):.3f} m"
        )
    done = [e["steps"] for e in episodes if e["outcome"] == "success"]
    if done:
        print(f"  successes: steps to success mean {np.mean(done):.1f}, max {max(done)}")


def report_rewards(ref: str, episodes: list[dict]) -> None:
    model = load_reward_model(resolve_reward_dir(ref, None), "cpu")
    scorer = make_adversarial_frame_scorer(model)
    for e, seed in zip(episodes, SEEDS, strict=True):
        e["rewards"] = np.asarray(
            scorer.score(torch.from_numpy(e["obs"]), torch.from_numpy(e["actions"]), seed=seed)
        )
    for name, chosen in (
        ("successes", [e for e in episodes if e["outcome"] == "success"]),
        ("failures", [e for e in episodes if e["outcome"] != "success"]),
    ):
        if chosen:
            per_step = np.mean([e["rewards"].mean() for e in chosen])
            per_episode = np.mean([e["rewards"].sum() for e in chosen])
            print(
                f"  {model.config.type} reward ({model.config.reward_type}), {name} ({len(chosen)}): "
                f"mean per step {per_step:+.3f}, per episode {per_episode:+.2f} over {np.mean([e['steps'] for e in chosen]):.1f} steps"
            )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("sources", nargs="+")
    parser.add_argument("--mean_actions", action="store_true")
    args = parser.parse_args()
    for ref in args.sources:
        episodes = episodes_of(ref, args.mean_actions)
        actions = "mean actions" if args.mean_actions and ref != "expert" else "actions as in evaluation"
        print(f"{ref}: {len(episodes)} episodes at noise 1.50, {actions}", flush=True)
        report(episodes)
        if ref != "expert":
            report_rewards(ref, episodes)


if __name__ == "__main__":
    main()
