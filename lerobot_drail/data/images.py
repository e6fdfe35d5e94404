"""Image observations in expert datasets: the LeRobot feature, writing and fast decoding.

A pixel task's observation (uint8, channels-first (C, H, W), e.g. CarRacing's two stacked gray
frames) is stored as one LeRobot `image` feature `observation.image` of shape (H, W, C), written
from a PIL image of mode "L" (1 channel), "LA" (2) or "RGB" (3): LeRobot's image writer
accepts 2-channel images only as PIL "LA", and PNG keeps them lossless. `save_episode` then
embeds the PNG bytes in the parquet files (`datasets`' `embed_table_storage`, one row at a time)
and deletes the temporary PNG folders, so the dataset is self-contained. `LeRobotDataset` items
come back as float (C, H, W) in [0, 1]; `decode_images` reads the parquet column back to the
exact uint8 observations.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pyarrow as pa
    from PIL import Image

    from lerobot_drail.tasks.registry import TaskSpec

IMAGE_KEY = "observation.image"
_MODES = {1: "L", 2: "LA", 3: "RGB"}


def image_feature(task: TaskSpec) -> dict[str, Any]:
    """The LeRobot feature of a pixel task's observation (channel-last shape)."""
    c, h, w = task.image_shape
    if c not in _MODES:
        raise ValueError(f"task {task.name}: image observations need 1, 2 or 3 channels, got {c}")
    return {"dtype": "image", "shape": (h, w, c), "names": ["height", "width", "channels"]}


def to_pil(obs: np.ndarray) -> Image.Image:
    """A uint8 (C, H, W) observation as the PIL image LeRobot's writer stores losslessly."""
    from PIL import Image

    obs = np.asarray(obs)
    if obs.dtype != np.uint8 or obs.ndim != 3 or obs.shape[0] not in _MODES:
        raise ValueError(f"expected a uint8 (C, H, W) image with C in 1..3, got {obs.dtype} {obs.shape}")
    hwc = np.ascontiguousarray(np.moveaxis(obs, 0, -1))
    return Image.fromarray(hwc[..., 0] if obs.shape[0] == 1 else hwc, mode=_MODES[obs.shape[0]])


def decode_images(column: pa.ChunkedArray | pa.Array, shape: tuple[int, int, int]) -> np.ndarray:
    """The PNG-encoded image column of a LeRobot parquet table -> uint8 [N, C, H, W].

    `shape` is the feature's (H, W, C). Raises ValueError for a missing or wrongly shaped image.
    """
    from PIL import Image

    h, w, c = shape
    rows = column.to_pylist()
    out = np.empty((len(rows), c, h, w), dtype=np.uint8)
    for i, row in enumerate(rows):
        data = row.get("bytes") if isinstance(row, dict) else None
        if not data:
            raise ValueError(f"frame {i} has no embedded image bytes")
        try:
            with Image.open(io.BytesIO(data)) as img:
                # The header, read first, says what decoding allocates: check it before decoding.
                if img.format != "PNG" or img.size != (w, h) or img.mode != _MODES.get(c):
                    raise ValueError(
                        f"frame {i} is a {img.format} {img.mode} image of {img.size[0]}x{img.size[1]}, "
                        f"expected a PNG {_MODES.get(c)} image of {w}x{h}"
                    )
                array = np.asarray(img)
        except (OSError, SyntaxError, Image.DecompressionBombError) as e:  # PIL's errors for bad image data
            raise ValueError(f"frame {i} is not a readable PNG image ({e})") from None
        if array.ndim == 2:
            array = array[..., None]
        if array.shape != (h, w, c) or array.dtype != np.uint8:
            raise ValueError(f"frame {i} decodes to {array.dtype} {array.shape}, expected uint8 {(h, w, c)}")
        out[i] = np.moveaxis(array, -1, 0)
    return out


def remove_empty_image_dirs(root: Path) -> None:
    """Removes the empty `images/` folders LeRobot's writer leaves once the PNGs are embedded."""
    images = Path(root) / "images"
    if not images.is_dir():
        return
    for folder in sorted(
        (p for p in images.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True
    ):
        if not any(folder.iterdir()):
            folder.rmdir()
    if not any(images.iterdir()):
        images.rmdir()
