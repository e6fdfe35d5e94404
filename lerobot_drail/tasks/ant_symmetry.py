"""The ant's eight symmetries (the dihedral group D4) as maps of AntReach observations and actions.

gymnasium's ant is unchanged by a quarter turn about the vertical axis (each leg takes the place
of the next one) and by the mirror x -> -x (front left and front right legs swap, and so do the
back legs), and so is the physics on a flat floor. Each of the eight compositions maps the
observation of one situation to the observation of its rotated or mirrored copy, and maps an
action chosen for the copy back to the motor commands that do the same thing in the original.
Every such map is a signed permutation of the entries (the quaternion, velocities, contact
forces and the goal are rotated or mirrored as polar or axial vectors; the joints are relabelled,
hips changing sign under the mirror and each ankle's sign following its axis in ant.xml).

AntReach draws goals on the upper half circle, and a trained policy reaches some directions far
more reliably than others. The group maps any goal direction into a 45-degree sector, so an
expert can always act in the sector where its policy is best: `element_for_goal` picks the
element at the start of an episode (it must then stay fixed: switching elements mid-episode
relabels the legs mid-stride), `observation` and `action_back` apply it.
"""

from __future__ import annotations

import numpy as np

from lerobot_drail.tasks.ant_layout import ACTION_NAMES, OBS_NAMES

# Legs 1..4 sit at 45, 135, 225 and 315 degrees around the torso (ant.xml), with their bodies:
LEG_BODIES = {
    1: ("front_left_leg", "aux_1", "ankle_1_link"),
    2: ("front_right_leg", "aux_2", "ankle_2_link"),
    3: ("back_leg", "aux_3", "ankle_3_link"),
    4: ("right_back_leg", "aux_4", "ankle_4_link"),
}
# Each ankle's hinge axis is +-(the leg's direction turned by +90 degrees); ankle angle times this
# sign is the angle about that common axis, in [30, 70] degrees for every leg.
ANKLE_SIGN = {1: 1.0, 2: -1.0, 3: -1.0, 4: 1.0}
QUARTER_TURN_LEGS = {1: 2, 2: 3, 3: 4, 4: 1}  # leg i moves to where leg QUARTER_TURN_LEGS[i] was
MIRROR_LEGS = {1: 2, 2: 1, 3: 4, 4: 3}
# Where a shipped policy is best (measured: goals at 150-180 degrees succeed most); any goal
# direction maps into this 45-degree sector (the group's fundamental domain).
CANONICAL_SECTOR_DEG = (135.0, 180.0)

_OBS = {name: i for i, name in enumerate(OBS_NAMES)}
_ACT = {name: i for i, name in enumerate(ACTION_NAMES)}
SignedPermutation = tuple[np.ndarray, np.ndarray]  # out = sign * x[index]


def _vector_map(generator: str, axial: bool) -> dict[str, tuple[str, float]]:
    """Component c' <- (component, sign) of a 3-vector under the generator."""
    if generator == "quarter_turn":  # (x, y, z) -> (-y, x, z), polar and axial alike
        return {"x": ("y", -1.0), "y": ("x", 1.0), "z": ("z", 1.0)}
    if axial:  # mirror x -> -x: an axial vector keeps x and flips y, z
        return {"x": ("x", 1.0), "y": ("y", -1.0), "z": ("z", -1.0)}
    return {"x": ("x", -1.0), "y": ("y", 1.0), "z": ("z", 1.0)}


def _generator(generator: str) -> tuple[SignedPermutation, SignedPermutation]:
    """(observation map, action-back map) of one generator as signed permutations."""
    legs = QUARTER_TURN_LEGS if generator == "quarter_turn" else MIRROR_LEGS
    hip_sign = 1.0 if generator == "quarter_turn" else -1.0
    source: dict[str, tuple[str, float]] = {"torso_z": ("torso_z", 1.0), "torso_qw": ("torso_qw", 1.0)}
    for dest_c, (src_c, sign) in _vector_map(generator, axial=True).items():
        source[f"torso_q{dest_c}"] = (f"torso_q{src_c}", sign)
        source[f"torso_w{dest_c}"] = (f"torso_w{src_c}", sign)
    for dest_c, (src_c, sign) in _vector_map(generator, axial=False).items():
        source[f"torso_v{dest_c}"] = (f"torso_v{src_c}", sign)
        if dest_c != "z":
            source[f"goal_rel_{dest_c}"] = (f"goal_rel_{src_c}", sign)
    bodies = {"torso": "torso"}
    joint_sources: dict[str, tuple[str, float]] = {}
    for leg, dest_leg in legs.items():
        bodies.update(zip(LEG_BODIES[dest_leg], LEG_BODIES[leg], strict=True))
        joint_sources[f"hip_{dest_leg}"] = (f"hip_{leg}", hip_sign)
        joint_sources[f"ankle_{dest_leg}"] = (f"ankle_{leg}", ANKLE_SIGN[leg] * ANKLE_SIGN[dest_leg])
    for dest_joint, (src_joint, sign) in joint_sources.items():
        source[f"{dest_joint}_angle"] = (f"{src_joint}_angle", sign)
        source[f"{dest_joint}_velocity"] = (f"{src_joint}_velocity", sign)
    for dest_body, src_body in bodies.items():
        for part, axial in (("t", True), ("f", False)):
            for dest_c, (src_c, sign) in _vector_map(generator, axial).items():
                source[f"contact_{dest_body}_{part}{dest_c}"] = (f"contact_{src_body}_{part}{src_c}", sign)
    if set(source) != set(OBS_NAMES):
        raise AssertionError("the symmetry does not cover the AntReach observation")
    obs_map = (
        np.array([_OBS[source[name][0]] for name in OBS_NAMES]),
        np.array([source[name][1] for name in OBS_NAMES]),
    )
    # The copy's joint `dest` is the original's joint `src` (times sign), so the original's
    # motor on `src` applies sign times the copy's command on `dest`.
    back = {src: (dest, sign) for dest, (src, sign) in joint_sources.items()}
    joints = [name.removesuffix("_torque") for name in ACTION_NAMES]
    action_map = (
        np.array([_ACT[f"{back[j][0]}_torque"] for j in joints]),
        np.array([back[j][1] for j in joints]),
    )
    return obs_map, action_map


def _compose(outer: SignedPermutation, inner: SignedPermutation) -> SignedPermutation:
    """The map x -> outer(inner(x))."""
    (outer_index, outer_sign), (inner_index, inner_sign) = outer, inner
    return inner_index[outer_index], outer_sign * inner_sign[outer_index]


def _identity(n: int) -> SignedPermutation:
    return np.arange(n), np.ones(n)


_QUARTER_OBS, _QUARTER_ACT = _generator("quarter_turn")
_MIRROR_OBS, _MIRROR_ACT = _generator("mirror")


class Element:
    """Mirror `mirror` times (x -> -x), then turn `quarter_turns` times by +90 degrees."""

    def __init__(self, quarter_turns: int, mirror: bool):
        self.quarter_turns, self.mirror = quarter_turns % 4, bool(mirror)
        obs_map, act_map = _identity(len(OBS_NAMES)), _identity(len(ACTION_NAMES))
        if self.mirror:
            obs_map, act_map = _MIRROR_OBS, _MIRROR_ACT
        for _ in range(self.quarter_turns):
            obs_map = _compose(_QUARTER_OBS, obs_map)
            act_map = _compose(act_map, _QUARTER_ACT)  # undo the last turn first
        self._obs_map, self._act_map = obs_map, act_map

    def __repr__(self) -> str:
        return f"Element(quarter_turns={self.quarter_turns}, mirror={self.mirror})"

    def angle(self, degrees: float) -> float:
        """Where a direction at `degrees` points in the copy, in [0, 360)."""
        return ((180.0 - degrees if self.mirror else degrees) + 90.0 * self.quarter_turns) % 360.0

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The copy's observation(s), shape (..., 107)."""
        index, sign = self._obs_map
        return (obs[..., index] * sign).astype(obs.dtype, copy=False)

    def action_back(self, action: np.ndarray) -> np.ndarray:
        """The original's motor commands for the copy's action(s), shape (..., 8)."""
        index, sign = self._act_map
        return (action[..., index] * sign).astype(action.dtype, copy=False)


ELEMENTS = tuple(Element(k, m) for m in (False, True) for k in range(4))


def element_for_goal(obs: np.ndarray, sector: tuple[float, float] = CANONICAL_SECTOR_DEG) -> Element:
    """The element that turns the goal direction of observation `obs` (its goal_rel entries)
    into `sector` (degrees, 45 wide)."""
    degrees = float(np.degrees(np.arctan2(obs[_OBS["goal_rel_y"]], obs[_OBS["goal_rel_x"]])))
    low, high = sector

    def outside(element: Element) -> float:  # how far the copy's direction lies outside the sector
        angle = element.angle(degrees)
        return min(max(low - a, a - high, 0.0) for a in (angle, angle - 360.0, angle + 360.0))

    return min(ELEMENTS, key=outside)
