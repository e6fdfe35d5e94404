"""Networks for pixel observations (the paper's image-based architectures, appendix).

- `to_unit_frames`: uint8 frames -> float in [0, 1] (float input is taken as already in [0, 1]);
  every image model calls it first, so rollouts and expert data stay uint8 until a minibatch
  reaches a model, and LeRobot batches (float [0, 1]) give the same result.
- `CNNEncoder`: 32/64/64 channels, kernels 8/4/3, strides 4/2/1, ReLU, flatten, Linear -> 512,
  ReLU. The trunk of the PPO and BC policies and of the GAIL / WAIL discriminators
  (`ConvMLP` adds the 3 x 256 MLP head).
- `UNetDenoiser`: the DRAIL / DiffAIL denoiser, a small U-Net with 3 down and 3 up blocks of 2
  ResNet layers each (GroupNorm with 4 groups, channels 4/8/16), a sinusoidal timestep
  embedding and an optional class embedding (the real / fake label). It has the call signature
  of `diffusion.TimeEmbeddedMLP`, so `diffusion.denoising_loss` trains it unchanged.
- `UNetEncoder`: the U-Net's down path alone, the state encoder of the diffusion policy.

On CPU both U-Nets run in channels-last memory with `group_norm.group_norm_nhwc` (same math,
float32 rounding);
`channels_last=False`, other devices, or a missing C++ compiler keep the NCHW layout.

Which trunk a model uses follows from its observation feature (`lerobot_drail.blocks.features`):
`observation.image` with a (C, H, W) shape selects these networks, `observation.state` the MLPs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from lerobot_drail.blocks.group_norm import available as nhwc_group_norm_available
from lerobot_drail.blocks.group_norm import group_norm_nhwc
from lerobot_drail.blocks.nn import mlp

# --- frames -------------------------------------------------------------------------------------


def to_unit_frames(frames: Tensor) -> Tensor:
    """uint8 frames -> float32 in [0, 1]; float frames are assumed in [0, 1] already."""
    if frames.dtype == torch.uint8:
        return frames.to(torch.float32) / 255.0
    return frames.to(torch.float32)


def stack_action_channels(frames: Tensor, actions: Tensor | None) -> Tensor:
    """(B, C, H, W) frames and (B, A) actions -> (B, C + A, H, W): each action dimension
    becomes one constant image channel (the paper's "action flattened into an image")."""
    frames = to_unit_frames(frames)
    if actions is None:
        return frames
    b, _, h, w = frames.shape
    planes = actions.to(frames.dtype)[:, :, None, None].expand(b, actions.shape[1], h, w)
    return torch.cat([frames, planes], dim=1)


# --- CNN trunk ------------------------------------------------------------------------------------


class CNNEncoder(nn.Module):
    """Frames (B, C, H, W) -> (B, feature_dim): three ReLU convolutions (32/64/64 channels,
    kernels 8/4/3, strides 4/2/1), flattened, then Linear -> feature_dim and ReLU."""

    def __init__(self, image_shape: Sequence[int], feature_dim: int = 512):
        super().__init__()
        c, h, w = image_shape
        self.convs = nn.Sequential(
            nn.Conv2d(c, 32, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flat = self.convs(torch.zeros(1, c, h, w)).shape[1]
        if n_flat == 0:
            raise ValueError(f"images of shape {tuple(image_shape)} are too small for the CNN")
        self.fc = nn.Linear(n_flat, feature_dim)
        self.feature_dim = feature_dim

    def forward(self, frames: Tensor) -> Tensor:
        return torch.relu(self.fc(self.convs(to_unit_frames(frames))))


class ConvMLP(nn.Module):
    """`CNNEncoder` features, optionally concatenated with a vector (the action), then an MLP:
    the image policy of BC (out = action) and the GAIL / WAIL discriminator (out = 1)."""

    def __init__(
        self,
        image_shape: Sequence[int],
        extra_dim: int,
        hidden_dims: Sequence[int],
        out_dim: int,
        activation: str = "tanh",
        feature_dim: int = 512,
    ):
        super().__init__()
        self.encoder = CNNEncoder(image_shape, feature_dim)
        self.head = mlp(feature_dim + extra_dim, hidden_dims, out_dim, activation=activation)
        self.extra_dim = extra_dim

    def forward(self, frames: Tensor, extra: Tensor | None = None) -> Tensor:
        h = self.encoder(frames)
        if self.extra_dim:
            h = torch.cat([h, extra.to(h.dtype)], dim=-1)
        return self.head(h)


def orthogonal_conv_init_(module: nn.Module, gain: float = math.sqrt(2.0)) -> None:
    """Orthogonal weights and zero biases for every Conv2d / Linear inside `module`."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d | nn.Linear):
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)


# --- U-Net ----------------------------------------------------------------------------------------


def sinusoidal_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Transformer-style sinusoidal embedding of integer timesteps, (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = t.to(torch.float32)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    return emb if dim % 2 == 0 else torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)


def norm_silu(norm: nn.GroupNorm, x: Tensor) -> Tensor:
    """SiLU(GroupNorm(x)) with `norm`'s parameters, in x's memory layout."""
    return group_norm_nhwc(x, norm.num_groups, norm.weight, norm.bias, norm.eps, silu=True)


def use_channels_last(enabled: bool, x: Tensor) -> bool:
    """Whether a U-Net with `channels_last=enabled` runs x in channels-last memory: on CPU
    float32 only, and only with the NHWC GroupNorm kernel (PyTorch's own is slower there)."""
    return enabled and x.device.type == "cpu" and x.dtype == torch.float32 and nhwc_group_norm_available()


class ResBlock(nn.Module):
    """GroupNorm -> SiLU -> 3x3 conv (+ projected embedding) -> GroupNorm -> SiLU -> 3x3 conv,
    plus a (1x1-projected) skip. `emb_dim=None` drops the embedding input."""

    def __init__(self, in_ch: int, out_ch: int, emb_dim: int | None, groups: int = 4):
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, in_ch)
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, padding=1)
        self.emb = nn.Linear(emb_dim, out_ch) if emb_dim else None
        self.norm2 = nn.GroupNorm(groups, out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, padding=1)
        self.skip = nn.Conv2d(in_ch, out_ch, 1) if in_ch != out_ch else nn.Identity()

    def forward(self, x: Tensor, emb: Tensor | None = None) -> Tensor:
        h = self.conv1(norm_silu(self.norm1, x))
        if self.emb is not None:
            h = h + self.emb(torch.nn.functional.silu(emb))[:, :, None, None]
        h = self.conv2(norm_silu(self.norm2, h))
        return h + self.skip(x)


class DownPath(nn.Module):
    """conv_in, then per level `layers_per_block` ResBlocks and a stride-2 conv (the last
    level downsamples only when `downsample_last`). Returns the output and the ResBlock outputs
    (the U-Net's skips)."""

    def __init__(
        self,
        in_ch: int,
        channels: Sequence[int],
        emb_dim: int | None,
        layers_per_block: int = 2,
        groups: int = 4,
        downsample_last: bool = False,
    ):
        super().__init__()
        self.conv_in = nn.Conv2d(in_ch, channels[0], 3, padding=1)
        self.levels = nn.ModuleList()
        self.downsamples = nn.ModuleList()
        last = channels[0]
        for i, ch in enumerate(channels):
            blocks = nn.ModuleList()
            for _ in range(layers_per_block):
                blocks.append(ResBlock(last, ch, emb_dim, groups))
                last = ch
            self.levels.append(blocks)
            is_last = i == len(channels) - 1
            down = not is_last or downsample_last
            self.downsamples.append(nn.Conv2d(ch, ch, 3, stride=2, padding=1) if down else nn.Identity())
        self.out_channels = last

    def forward(self, x: Tensor, emb: Tensor | None = None) -> tuple[Tensor, list[Tensor]]:
        h = self.conv_in(x)
        skips = []
        for blocks, down in zip(self.levels, self.downsamples, strict=True):
            for block in blocks:
                h = block(h, emb)
                skips.append(h)
            h = down(h)
        return h, skips


# The U-Net runs its convolutions on at most this many inputs at a time, so that a chunk's
# 64 x 64 maps stay in cache. Each sample's output is the same (every layer is per sample).
UNET_BATCH_CHUNK = 64


class UNetDenoiser(nn.Module):
    """eps(x_t, t | class) over (B, C, H, W) inputs (H and W divisible by 2^(levels-1)).

    3 down and 3 up levels of `layers_per_block` ResBlocks (GroupNorm, `groups` groups);
    channels `channels` going down, reversed going up, each up ResBlock taking the matching
    down ResBlock's output as a concatenated skip. The timestep enters as a sinusoidal
    embedding of width channels[0] through a 2-layer SiLU MLP (width 4 * channels[0]); with
    `num_classes`, a learned class embedding of the same width is added to it (the label `cond`,
    a (B,) integer tensor). No attention and no middle block.

    `channels_last`: compute in channels-last memory on CPU (`use_channels_last`); the output
    is returned NCHW-contiguous either way and agrees to float32 rounding. Batches larger than
    `UNET_BATCH_CHUNK` run in chunks of that many inputs (the time and class embeddings over the
    whole batch).
    """

    def __init__(
        self,
        in_channels: int,
        channels: Sequence[int] = (4, 8, 16),
        num_classes: int | None = None,
        layers_per_block: int = 2,
        groups: int = 4,
        channels_last: bool = True,
    ):
        super().__init__()
        self.channels_last = channels_last
        channels = list(channels)
        emb_dim = 4 * channels[0]
        self.time_dim = channels[0]
        self.time_mlp = nn.Sequential(nn.Linear(channels[0], emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim))
        self.class_embedding = nn.Embedding(num_classes, emb_dim) if num_classes else None
        self.down = DownPath(in_channels, channels, emb_dim, layers_per_block, groups)
        self.up_levels = nn.ModuleList()
        self.upsamples = nn.ModuleList()
        last = channels[-1]
        for i, ch in enumerate(reversed(channels)):
            blocks = nn.ModuleList()
            for _ in range(layers_per_block):
                blocks.append(ResBlock(last + ch, ch, emb_dim, groups))
                last = ch
            self.up_levels.append(blocks)
            is_last = i == len(channels) - 1
            self.upsamples.append(
                nn.Identity()
                if is_last
                else nn.Sequential(
                    nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(ch, ch, 3, padding=1)
                )
            )
        self.norm_out = nn.GroupNorm(groups, last)
        self.conv_out = nn.Conv2d(last, in_channels, 3, padding=1)
        self.in_channels = in_channels
        self.num_classes = num_classes

    def forward(self, x_t: Tensor, t: Tensor, cond: Tensor | None = None) -> Tensor:
        emb = self.time_mlp(sinusoidal_embedding(t, self.time_dim))
        if self.class_embedding is not None:
            if cond is None:
                raise ValueError("this U-Net is class-conditional: pass the labels as cond")
            emb = emb + self.class_embedding(cond.long())
        if x_t.shape[0] <= UNET_BATCH_CHUNK:
            return self._denoise(x_t, emb)
        return torch.cat(
            [
                self._denoise(x, e)
                for x, e in zip(x_t.split(UNET_BATCH_CHUNK), emb.split(UNET_BATCH_CHUNK), strict=True)
            ]
        )

    def _denoise(self, x_t: Tensor, emb: Tensor) -> Tensor:
        if use_channels_last(self.channels_last, x_t):
            x_t = x_t.contiguous(memory_format=torch.channels_last)
        h, skips = self.down(x_t, emb)
        for blocks, up in zip(self.up_levels, self.upsamples, strict=True):
            for block in blocks:
                h = block(torch.cat([h, skips.pop()], dim=1), emb)
            h = up(h)
        return self.conv_out(norm_silu(self.norm_out, h)).contiguous()


class UNetEncoder(nn.Module):
    """The U-Net's down path as a state encoder (the diffusion policy's): frames -> ResBlock
    levels with a stride-2 conv after each -> flattened (B, channels[-1] * H/8 * W/8).
    `channels_last` as in `UNetDenoiser`."""

    def __init__(
        self,
        image_shape: Sequence[int],
        channels: Sequence[int] = (4, 8, 16),
        layers_per_block: int = 2,
        groups: int = 4,
        channels_last: bool = True,
    ):
        super().__init__()
        self.channels_last = channels_last
        c, h, w = image_shape
        self.down = DownPath(c, list(channels), None, layers_per_block, groups, downsample_last=True)
        with torch.no_grad():
            self.feature_dim = int(self.down(torch.zeros(1, c, h, w))[0].numel())

    def forward(self, frames: Tensor) -> Tensor:
        x = to_unit_frames(frames)
        if use_channels_last(self.channels_last, x):
            x = x.contiguous(memory_format=torch.channels_last)
        return self.down(x)[0].flatten(1)
