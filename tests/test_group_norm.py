"""The channels-last GroupNorm(+SiLU) kernel agrees with torch.nn.functional.group_norm (+ silu)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from lerobot_drail.blocks import group_norm


def test_kernel_compiles_here():
    # The machine has a C++ compiler and ninja (torch.compile needs them too).
    assert group_norm.available()


@pytest.mark.parametrize("silu", [False, True], ids=["gn", "gn_silu"])
@pytest.mark.parametrize(
    "shape",
    [
        (3, 4, 16, 16),
        (2, 12, 8, 8),
        (2, 12, 32, 32),
        (2, 4, 24, 40),
        (2, 16, 5, 7),
        (1, 8, 1, 3),
        (4, 32, 4, 4),
    ],
    ids=lambda s: "x".join(map(str, s)),
)
def test_forward_and_backward_match_pytorch(shape, silu):
    g = torch.Generator().manual_seed(0)
    x = (3 * torch.randn(shape, generator=g) + 1).contiguous(memory_format=torch.channels_last)
    weight, bias = torch.randn(shape[1], generator=g), torch.randn(shape[1], generator=g)
    grad_y = torch.randn(shape, generator=g)
    results = []
    for use_kernel in (False, True):
        xi = (
            x.contiguous() if not use_kernel else x.clone(memory_format=torch.channels_last)
        ).requires_grad_()
        wi, bi = weight.clone().requires_grad_(), bias.clone().requires_grad_()
        if use_kernel:
            y = group_norm.group_norm_nhwc(xi, 4, wi, bi, silu=silu)
        else:
            y = F.group_norm(xi, 4, wi, bi)
            y = F.silu(y) if silu else y
        y.backward(grad_y)
        results.append((y, xi.grad, wi.grad, bi.grad))
    assert results[1][0].is_contiguous(memory_format=torch.channels_last)
    for ref, got in zip(results[0], results[1], strict=True):
        torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-4)


def test_kernel_path_is_taken_only_for_channels_last_float32_cpu(monkeypatch):
    calls = []
    apply = group_norm._GroupNormNHWC.apply
    monkeypatch.setattr(group_norm._GroupNormNHWC, "apply", lambda *a: calls.append(1) or apply(*a))
    w, b = torch.ones(8), torch.zeros(8)
    x = torch.randn(2, 8, 4, 4)
    assert torch.equal(group_norm.group_norm_nhwc(x, 4, w, b), F.group_norm(x, 4, w, b))
    group_norm.group_norm_nhwc(
        x.double().contiguous(memory_format=torch.channels_last), 4, w.double(), b.double()
    )
    assert not calls
    group_norm.group_norm_nhwc(x.contiguous(memory_format=torch.channels_last), 4, w, b)
    assert len(calls) == 1
    torch.testing.assert_close(
        group_norm.group_norm_nhwc(x, 4, w, b, silu=True), F.silu(F.group_norm(x, 4, w, b))
    )
    with pytest.raises(ValueError, match="groups"):
        group_norm.group_norm_nhwc(torch.randn(1, 6, 2, 2), 4, torch.ones(6), torch.zeros(6))


def test_fused_silu_is_accurate_over_a_wide_range():
    # Normalised values times 60: z spans about +-250, past the exp clamp at -87 / 88.
    x = torch.randn(2, 8, 16, 16, generator=torch.Generator().manual_seed(0))
    x = x.contiguous(memory_format=torch.channels_last)
    w, b = torch.full((8,), 60.0), torch.linspace(-5, 5, 8)
    got = group_norm.group_norm_nhwc(x, 4, w, b, silu=True)
    want = F.silu(F.group_norm(x.contiguous(), 4, w, b))
    assert want.min() < -0.2 and want.max() > 200 and torch.isfinite(got).all()
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("file_baton", [True, False], ids=["lock file (FileBaton)", "advisory lock"])
def test_stale_build_lock_is_removed_and_a_fresh_one_kept(tmp_path, monkeypatch, file_baton):
    """With torch's old `FileBaton` a `lock` file older than a build is left by a killed build and
    removed; with its advisory lock (torch 2.14) the file stays after every build and is kept."""
    import os
    import time

    import torch.utils.cpp_extension as cpp_extension

    monkeypatch.setattr(cpp_extension, "get_default_build_root", lambda: str(tmp_path))
    if file_baton:
        monkeypatch.setattr(cpp_extension, "FileBaton", object, raising=False)
    else:
        monkeypatch.delattr(cpp_extension, "FileBaton", raising=False)
    folder = tmp_path / "lerobot_drail" / group_norm._EXTENSION
    folder.mkdir(parents=True)
    lock = folder / "lock"
    lock.write_text("")
    assert group_norm._build_directory() == folder and lock.exists()  # a build may be running
    old = time.time() - group_norm.STALE_LOCK_S - 1
    os.utime(lock, (old, old))
    assert group_norm._build_directory() == folder
    assert lock.exists() != file_baton  # removed only where it means a killed build
