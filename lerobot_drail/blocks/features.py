"""Observation features: which LeRobot input feature a task's observations are.

A (C, H, W) observation is the VISUAL feature `observation.image` (the pixel networks of
`lerobot_drail.blocks.vision`), a (dim,) observation the STATE feature `observation.state` (the MLPs).
Configs read their inputs through these helpers without importing any network code.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import OBS_IMAGE, OBS_STATE


def task_obs_shape(task: Any) -> tuple[int, ...]:
    """(C, H, W) for a pixel task, (obs_dim,) for a vector task."""
    return tuple(task.image_shape) if task.image_shape is not None else (task.obs_dim,)


def observation_features(obs_shape: Sequence[int]) -> dict[str, PolicyFeature]:
    """The LeRobot input feature of an observation shape: a (C, H, W) shape is the VISUAL
    feature `observation.image`, a 1-D shape the STATE feature `observation.state`."""
    shape = tuple(int(s) for s in obs_shape)
    if len(shape) == 3:
        return {OBS_IMAGE: PolicyFeature(type=FeatureType.VISUAL, shape=shape)}
    if len(shape) == 1:
        return {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=shape)}
    raise ValueError(f"observations must be (dim,) vectors or (C, H, W) images, got shape {shape}")


def observation_key(input_features: dict[str, PolicyFeature]) -> str:
    """`observation.image` when the model has that (C, H, W) input, else `observation.state`."""
    feature = input_features.get(OBS_IMAGE)
    if feature is not None:
        if len(feature.shape) != 3:
            raise ValueError(f"'{OBS_IMAGE}' must have a (C, H, W) shape, got {tuple(feature.shape)}")
        return OBS_IMAGE
    return OBS_STATE


class ReadsObservation:
    """For configs with `input_features` (policies and reward models alike): the observation
    they read and its shape."""

    @property
    def obs_key(self) -> str:
        """`observation.image` if the model has that input, else `observation.state`."""
        return observation_key(self.input_features)

    @property
    def image_shape(self) -> tuple[int, int, int] | None:
        """(C, H, W) of the image input, None for a state model."""
        return image_shape_of(self.input_features)

    @property
    def obs_shape(self) -> tuple[int, ...]:
        return tuple(self.input_features[self.obs_key].shape)


def image_shape_of(input_features: dict[str, PolicyFeature]) -> tuple[int, int, int] | None:
    """The (C, H, W) of the `observation.image` input, or None for a vector model."""
    if observation_key(input_features) != OBS_IMAGE:
        return None
    c, h, w = input_features[OBS_IMAGE].shape
    return int(c), int(h), int(w)
