"""GroupNorm (optionally fused with the SiLU after it) over channels-last (NHWC) float32 CPU
tensors, as a small C++ kernel.

It lets the U-Net denoiser stay in channels-last memory on CPU, where oneDNN's convolutions
skip the reorders to its blocked 8-channel format (which pads 4-channel maps to 8), without
PyTorch's own channels-last GroupNorm, which is slow for 4-16 channels. The kernel makes one
pass over the input for the statistics (float partial sums over short chunks, added in
float64) and one for the output (with the SiLU applied in the same pass), two passes backward. The math is
`torch.nn.functional.group_norm`'s (biased variance, `eps` inside the square root) and
`torch.nn.functional.silu`'s; results agree to float32 rounding (the SiLU's exp is a Cephes-style
polynomial, about 1 ulp).

The kernel (`lerobot_drail/blocks/kernels/group_norm_nhwc.cpp`) is compiled on first use with
`torch.utils.cpp_extension.load_inline` (needs a C++ compiler and ninja, as `torch.compile` on CPU
does; set LEROBOT_DRAIL_NO_CPP_KERNELS=1 to skip it). Where that fails, `available()` is False and callers keep PyTorch's ops in NCHW.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from importlib import resources
from pathlib import Path

import torch
from torch import Tensor

log = logging.getLogger(__name__)

_CPP_SOURCE = "group_norm_nhwc.cpp"  # in lerobot_drail/blocks/kernels/, shipped as package data
_EXTENSION = "lerobot_drail_group_norm_nhwc_v7"
# torch before its advisory build lock marked a build in progress with a plain `lock` file
# (`FileBaton`); a process killed while compiling left it behind and every later build waited on
# it forever. A build takes under 3 minutes here. Later torch (2.14) holds an OS-level lock on
# that file instead, which the kernel releases with its holder; the file stays after every build
# and must not be removed (a process may hold the lock on it).
STALE_LOCK_S = 600

_lock = threading.Lock()
_module = None
_failed = False


def _load():
    global _module, _failed
    if _module is not None or _failed:
        return _module
    with _lock:
        if _module is None and not _failed:
            if os.environ.get("LEROBOT_DRAIL_NO_CPP_KERNELS"):
                _failed = True
                return None
            ext_log = logging.getLogger("torch.utils.cpp_extension")
            level = ext_log.level
            ext_log.setLevel(logging.ERROR)  # its "no CUDA runtime" warning on CPU-only torch
            try:
                from torch.utils.cpp_extension import load_inline

                source = resources.files("lerobot_drail.blocks.kernels").joinpath(_CPP_SOURCE).read_text()
                _module = load_inline(
                    name=_EXTENSION,
                    build_directory=str(_build_directory()),
                    cpp_sources=source,
                    functions=["gn_forward", "gn_backward"],
                    # as PyTorch is built: lets the clamps and the exp vectorise (no reassociation)
                    extra_cflags=["-O3", "-fno-trapping-math", "-fno-math-errno", *_isa_flags()],
                    verbose=False,
                )
            except Exception as exc:  # no compiler / ninja: keep PyTorch's GroupNorm
                log.warning("channels-last GroupNorm kernel unavailable (%s); using PyTorch's", exc)
                _failed = True
            finally:
                ext_log.setLevel(level)
    return _module


def _build_directory() -> Path:
    """The kernel's build folder under torch's extension root, freed of a stale build lock."""
    from torch.utils import cpp_extension

    folder = Path(cpp_extension.get_default_build_root()) / "lerobot_drail" / _EXTENSION
    folder.mkdir(parents=True, exist_ok=True)
    if not hasattr(cpp_extension, "FileBaton"):  # an advisory lock: nothing goes stale
        return folder
    lock = folder / "lock"
    try:
        age = time.time() - lock.stat().st_mtime
    except FileNotFoundError:
        return folder
    if age > STALE_LOCK_S:
        log.warning("removing %s, left %.0f s ago by an interrupted build", lock, age)
        lock.unlink(missing_ok=True)
    return folder


def _isa_flags() -> list[str]:
    # Compiled for this machine: 8-wide float loops where the CPU has AVX2 / FMA.
    capability = torch.backends.cpu.get_cpu_capability()
    return ["-mavx2", "-mfma"] if capability in ("AVX2", "AVX512") else []


def available() -> bool:
    """Whether the C++ kernel compiled (it is compiled on the first call)."""
    return _load() is not None


class _GroupNormNHWC(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: Tensor, weight: Tensor, bias: Tensor, groups: int, eps: float, silu: bool) -> Tensor:
        weight, bias = weight.contiguous(), bias.contiguous()
        y, mean, rstd = _load().gn_forward(x, weight, bias, groups, eps, silu)
        ctx.save_for_backward(x, weight, bias, mean, rstd)
        ctx.groups, ctx.silu = groups, silu
        return y

    @staticmethod
    def backward(ctx, grad_y: Tensor):
        x, weight, bias, mean, rstd = ctx.saved_tensors
        grad_y = grad_y.contiguous(memory_format=torch.channels_last)
        gx, gw, gb = _load().gn_backward(grad_y, x, weight, bias, mean, rstd, ctx.groups, ctx.silu)
        return gx, gw, gb, None, None, None


def supports(x: Tensor) -> bool:
    """True when `group_norm_nhwc` takes the kernel path for x."""
    return (
        x.device.type == "cpu"
        and x.dtype == torch.float32
        and x.dim() == 4
        and x.is_contiguous(memory_format=torch.channels_last)
        and available()
    )


def group_norm_nhwc(
    x: Tensor, groups: int, weight: Tensor, bias: Tensor, eps: float = 1e-5, silu: bool = False
) -> Tensor:
    """`F.group_norm(x, groups, weight, bias, eps)`, followed by SiLU with `silu`; the C++
    kernel (one fused pass) for channels-last float32 CPU tensors (output channels-last),
    PyTorch's ops otherwise."""
    if x.shape[1] % groups:
        raise ValueError(f"{x.shape[1]} channels do not split into {groups} groups")
    if supports(x) and weight.dtype == torch.float32 and bias.dtype == torch.float32:
        return _GroupNormNHWC.apply(x, weight, bias, groups, eps, silu)
    y = torch.nn.functional.group_norm(x, groups, weight, bias, eps)
    return torch.nn.functional.silu(y) if silu else y
