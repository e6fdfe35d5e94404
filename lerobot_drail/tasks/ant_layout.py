"""The AntReach model's layout: the ant.xml file, the observation and action names in their
order, and the observation slices; `tasks/ant.py` (the env) and `tasks/ant_symmetry.py` (its
symmetry group) both read it."""

from __future__ import annotations

import os

import gymnasium
import mujoco

ANT_XML = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "ant.xml")


def _names(model: mujoco.MjModel) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(observation names, action names) from the ant model."""
    joints = [model.joint(i).name for i in range(1, model.njnt)]  # the hinges after the free root
    # Each unnamed body is a lower leg carrying one ankle joint: name it after that joint.
    bodies = [
        model.body(b).name or f"{model.joint(model.body_jntadr[b]).name}_link" for b in range(1, model.nbody)
    ]
    obs = (
        "torso_z",
        *(f"torso_q{c}" for c in "wxyz"),
        *(f"{j}_angle" for j in joints),
        *(f"torso_v{c}" for c in "xyz"),
        *(f"torso_w{c}" for c in "xyz"),
        *(f"{j}_velocity" for j in joints),
        *(f"contact_{b}_{c}" for b in bodies for c in ("tx", "ty", "tz", "fx", "fy", "fz")),
        "goal_rel_x",
        "goal_rel_y",
    )
    actions = tuple(f"{model.joint(model.actuator_trnid[i, 0]).name}_torque" for i in range(model.nu))
    return obs, actions


OBS_NAMES, ACTION_NAMES = _names(mujoco.MjModel.from_xml_path(ANT_XML))
OBS_DIM = len(OBS_NAMES)
GOAL_SLICE = slice(OBS_DIM - 2, OBS_DIM)
CONTACT_SLICE = slice(27, OBS_DIM - 2)
