"""Where one DRAIL discriminator minibatch on CarRacing spends its time, and what the U-Net's
CPU fast path (channels-last memory + the NHWC GroupNorm kernel) saves, in the same run.

The reward model is `configs/car_racing/drail.yaml`'s (U-Net 4/8/16, GroupNorm(4), 2 ResNet
layers per level, T = 1000), built as `scripts/bench/vision_models.py` builds it, on 2 x 64 x 64
uint8 frames and 3-D actions. One minibatch = 128 expert + 128 agent samples, both labels, i.e.
one U-Net forward + backward over 512 inputs, then the Adam step. Every variant starts from the
same weights and inputs; its first loss and gradients are compared with the baseline's. Then
`torch.profiler` records one minibatch of the baseline and of the default: the top ops by self
CPU time, and the time per U-Net resolution (each op is charged to the largest spatial size among
its 4-D inputs; ops without one, e.g. the embedding MLPs and Adam, are "other"). One torch
thread; the background jobs (`outputs/bench_bg.pgid`, `outputs/experts/*.pgid`) are paused while
each variant is timed and resumed in between, also on failure.

    python scripts/bench/unet_profile.py --out results/unet_profile/report
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import signal
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path

import torch
import yaml
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vision_models import IMAGE, MINIBATCH, median_ms, observations, signal_group  # noqa: E402

import lerobot_drail.blocks.vision as vision  # noqa: E402
from lerobot_drail.blocks.group_norm import available as kernel_available  # noqa: E402
from lerobot_drail.blocks.group_norm import group_norm_nhwc  # noqa: E402
from lerobot_drail.rewards.drail.configuration_drail import DrailConfig  # noqa: E402
from lerobot_drail.rewards.drail.modeling_drail import DrailRewardModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "car_racing" / "drail.yaml"


def drail_config() -> DrailConfig:
    """`configs/car_racing/drail.yaml`'s reward model, with the CarRacing image input."""
    fields = yaml.safe_load(CONFIG.read_text())["reward_model"]
    kind = fields.pop("type")
    if kind != "drail":
        raise ValueError(f"{CONFIG} has reward_model.type={kind!r}, expected 'drail'")
    config = DrailConfig(**fields)
    config.set_dims(IMAGE["obs"], IMAGE["action_dim"])
    return config


@contextlib.contextmanager
def patched_norm(group_norm: Callable, force_channels_last: bool = False) -> Iterator[None]:
    """The U-Net with another GroupNorm + SiLU implementation."""
    saved = vision.group_norm_nhwc, vision.nhwc_group_norm_available
    vision.group_norm_nhwc = group_norm
    if force_channels_last:
        vision.nhwc_group_norm_available = lambda: True
    try:
        yield
    finally:
        vision.group_norm_nhwc, vision.nhwc_group_norm_available = saved


def torch_group_norm_silu(x, groups, weight, bias, eps, silu):
    y = torch.nn.functional.group_norm(x, groups, weight, bias, eps)
    return torch.nn.functional.silu(y) if silu else y


def kernel_then_torch_silu(x, groups, weight, bias, eps, silu):
    y = group_norm_nhwc(x, groups, weight, bias, eps)
    return torch.nn.functional.silu(y) if silu else y


# name -> (channels_last, context, reps override or None)
VARIANTS: dict[str, tuple[bool, Callable[[], contextlib.AbstractContextManager], int | None]] = {
    "baseline: NCHW, PyTorch GroupNorm": (False, contextlib.nullcontext, None),
    "NCHW, oneDNN off (torch.backends.mkldnn)": (
        False,
        lambda: torch.backends.mkldnn.flags(enabled=False),
        1,
    ),
    "channels-last, PyTorch GroupNorm": (
        True,
        lambda: patched_norm(torch_group_norm_silu, force_channels_last=True),
        None,
    ),
    "channels-last + NHWC GroupNorm kernel, PyTorch SiLU": (
        True,
        lambda: patched_norm(kernel_then_torch_silu),
        None,
    ),
    "channels-last + NHWC GroupNorm+SiLU kernel (default)": (True, contextlib.nullcontext, None),
}
BASELINE, DEFAULT = (
    "baseline: NCHW, PyTorch GroupNorm",
    "channels-last + NHWC GroupNorm+SiLU kernel (default)",
)


class Minibatch:
    """One discriminator minibatch of a freshly seeded DRAIL model."""

    def __init__(self, channels_last: bool, inputs: tuple[torch.Tensor, ...]):
        torch.manual_seed(0)
        self.model = DrailRewardModel(drail_config())
        self.model.denoiser.channels_last = channels_last
        self.optimizer = self.model.make_optimizer()
        self.inputs = inputs

    def loss(self) -> torch.Tensor:
        return self.model.discriminator_loss_normalized(*self.inputs)[0]

    def first_loss_and_grads(self) -> tuple[float, list[torch.Tensor]]:
        torch.manual_seed(1)  # same timesteps and noise in every variant
        loss = self.loss()
        self.optimizer.zero_grad()
        loss.backward()
        return loss.item(), [p.grad.clone() for p in self.model.parameters() if p.grad is not None]

    def __call__(self) -> None:
        loss = self.loss()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()


def pausing(pgid_files: list[Path]) -> contextlib.AbstractContextManager:
    @contextlib.contextmanager
    def paused() -> Iterator[None]:
        for f in pgid_files:
            signal_group(f, signal.SIGSTOP)
        try:
            time.sleep(1)
            yield
        finally:
            for f in reversed(pgid_files):
                signal_group(f, signal.SIGCONT)

    return paused()


CONV_OPS = ("aten::mkldnn_convolution", "aten::convolution_backward")


def conv_gflop(step: Minibatch) -> float:
    """The U-Net convolutions' GFLOP in one minibatch: 3 x the forward's multiply-adds x 2 (the
    forward, the input gradient and the weight gradient; the first convolution's input gradient,
    which autograd skips, is counted too)."""
    flops = 0

    def count(module: torch.nn.Conv2d, _inputs: tuple, out: torch.Tensor) -> None:
        nonlocal flops
        kernel = module.kernel_size[0] * module.kernel_size[1]
        flops += 2 * out.numel() * (module.in_channels // module.groups) * kernel

    convs = [m for m in step.model.modules() if isinstance(m, torch.nn.Conv2d)]
    handles = [m.register_forward_hook(count) for m in convs]
    try:
        with torch.no_grad():
            step.loss()
    finally:
        for h in handles:
            h.remove()
    return 3 * flops / 1e9


def resolution_of(shapes: list) -> int | None:
    sizes = [s[2] for s in shapes if isinstance(s, list | tuple) and len(s) == 4]
    return max(sizes) if sizes else None


def profile_step(step: Callable[[], None]) -> dict:
    """Top ops by self CPU time and self CPU time per input resolution of one call."""
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        step()
    events = [e for e in prof.events() if e.device_type.name == "CPU"]
    total_us = sum(e.self_cpu_time_total for e in events)
    by_res: dict[str, float] = defaultdict(float)
    for e in events:
        res = resolution_of(e.input_shapes or [])
        by_res[f"{res}x{res}" if res else "other"] += e.self_cpu_time_total
    ops = sorted(prof.key_averages(), key=lambda a: a.self_cpu_time_total, reverse=True)
    conv_us = sum(a.self_cpu_time_total for a in ops if a.key in CONV_OPS)
    return {
        "total_self_cpu_ms": total_us / 1000,
        "conv_self_cpu_ms": conv_us / 1000,
        "top_ops": [
            {
                "op": a.key,
                "self_cpu_ms": a.self_cpu_time_total / 1000,
                "share": a.self_cpu_time_total / total_us,
                "calls": a.count,
            }
            for a in ops[:12]
        ],
        "by_resolution": {
            k: {"self_cpu_ms": v / 1000, "share": v / total_us}
            for k, v in sorted(by_res.items(), key=lambda kv: -kv[1])
        },
    }


def max_rel_diff(a: list[torch.Tensor], b: list[torch.Tensor]) -> float:
    """Largest |a - b| over all gradients, relative to the largest |b| (biases right before a
    one-channel-per-group GroupNorm have zero gradient up to rounding)."""
    scale = max(y.abs().max().item() for y in b)
    return max((x - y).abs().max().item() for x, y in zip(a, b, strict=True)) / scale


def write_report(out: Path, data: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(data, indent=2))
    base_ms = data["variants"][BASELINE]["minibatch_ms"]
    lines = [
        "# DRAIL U-Net discriminator on CarRacing: profile of one training minibatch",
        "",
        f"Command: `{data['command']}`",
        "",
        f"Machine: {data['machine']}; torch {data['torch']}, 1 thread; load average before timing "
        f"{data['load_before']} (other jobs share the 2 cores, so absolute times are noisy; ratios are "
        "from the same run). Model: `configs/car_racing/drail.yaml` (U-Net 4/8/16 channels, "
        "GroupNorm(4), 2 ResNet layers per level, 3 down / 3 up levels, T = 1000) on 2 x 64 x 64 uint8 "
        f"frames + 3 action channels. One minibatch = {MINIBATCH} expert + {MINIBATCH} agent samples "
        f"under both labels = one U-Net forward + backward over {4 * MINIBATCH} inputs, then Adam. "
        f"Median of {data['reps']} timed minibatches after one warm-up (oneDNN off: 1).",
        "",
        "## Variants (same weights, inputs, timesteps and noise)",
        "",
        "| variant | minibatch (ms) | speed-up vs baseline | first loss, rel. diff | gradients, max diff / max gradient |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, v in data["variants"].items():
        lines.append(
            f"| {name} | {v['minibatch_ms']:.0f} | {base_ms / v['minibatch_ms']:.2f}x | "
            f"{v['loss_rel_diff']:.1e} | {v['grad_max_rel_diff']:.1e} |"
        )
    for name, prof in data["profiles"].items():
        lines += [
            "",
            f"## Profile: {name}",
            "",
            f"Total self CPU time {prof['total_self_cpu_ms']:.0f} ms (profiler overhead included).",
            "",
            "| op | self CPU (ms) | share | calls |",
            "|---|---:|---:|---:|",
        ]
        lines += [
            f"| `{o['op']}` | {o['self_cpu_ms']:.0f} | {100 * o['share']:.1f} % | {o['calls']} |"
            for o in prof["top_ops"]
        ]
        lines += ["", "| resolution of the op's input | self CPU (ms) | share |", "|---|---:|---:|"]
        lines += [
            f"| {k} | {v['self_cpu_ms']:.0f} | {100 * v['share']:.1f} % |"
            for k, v in prof["by_resolution"].items()
        ]
    gflop = data["conv_gflop"]
    lines += [
        "",
        "## Convolutions",
        "",
        f"{gflop:.1f} GFLOP per minibatch (3 x the forward's: the forward, the input and the weight "
        f"gradients), counted from the layers' shapes; their ops ({', '.join(f'`{o}`' for o in CONV_OPS)}) "
        "in each profile:",
        "",
        "| profile | convolutions, self CPU (ms) | share | GFLOP/s |",
        "|---|---:|---:|---:|",
    ]
    for name, prof in data["profiles"].items():
        conv_ms = prof["conv_self_cpu_ms"]
        lines.append(
            f"| {name} | {conv_ms:.0f} | {100 * conv_ms / prof['total_self_cpu_ms']:.1f} % | "
            f"{gflop / (conv_ms / 1000):.1f} |"
        )
    lines += ["", data["notes"]]
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.json')}")


NOTES = (
    "Notes. The NHWC GroupNorm(+SiLU) kernel (`lerobot_drail/blocks/group_norm.py`) is compiled with "
    "`torch.utils.cpp_extension.load_inline` on first use; the U-Nets use channels-last memory on "
    "CPU only when it is available. Channels-last pays off in the convolutions (oneDNN's NCHW path "
    "reorders every 4-channel map to a blocked 8-channel layout and back, in the forward and both "
    "backward passes), but PyTorch's channels-last GroupNorm is slow for 4-16 channels, which is why "
    "plain channels-last alone does not help. Checked and not wasteful: the L+ and L- evaluations "
    "are already one batched U-Net pass over 4 x 128 inputs, Adam is fused, the U-Net's timestep "
    "embedding is sinusoidal (no 1000-row table), nothing runs in float64 and the noise is drawn "
    "once per call."
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/unet_profile/report")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    if args.reps < 1:
        ap.error("--reps must be at least 1")
    torch.set_num_threads(1)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # run the `finally`s: resume the jobs
    if not kernel_available():
        raise SystemExit("error: the NHWC GroupNorm kernel did not compile (needs a C++ compiler and ninja)")
    pgid_files = [ROOT / "outputs" / "bench_bg.pgid", *sorted((ROOT / "outputs" / "experts").glob("*.pgid"))]
    load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
    expert, agent = observations(IMAGE, MINIBATCH, 2), observations(IMAGE, MINIBATCH, 3)
    actions = torch.rand(MINIBATCH, IMAGE["action_dim"], generator=torch.Generator().manual_seed(5))
    inputs = (expert, actions, agent, actions.flip(0))
    data: dict = {
        "command": "python " + " ".join(sys.argv),
        "reps": args.reps,
        "variants": {},
        "profiles": {},
    }
    reference = None
    steps = {}
    for name, (channels_last, context, reps) in VARIANTS.items():
        step = Minibatch(channels_last, inputs)
        with context():
            loss, grads = step.first_loss_and_grads()
            if reference is None:
                reference = loss, grads
            with pausing(pgid_files):
                ms = median_ms(step, reps or args.reps)
        data["variants"][name] = {
            "channels_last": channels_last,
            "minibatch_ms": ms,
            "loss_rel_diff": abs(loss - reference[0]) / abs(reference[0]),
            "grad_max_rel_diff": max_rel_diff(grads, reference[1]),
        }
        steps[name] = (step, context)
        print(f"{name}: {data['variants'][name]}", flush=True)
    data["conv_gflop"] = conv_gflop(steps[DEFAULT][0])
    for name in (BASELINE, DEFAULT):
        step, context = steps[name]
        with context(), pausing(pgid_files):
            data["profiles"][name] = profile_step(step)
    data["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    data["torch"] = torch.__version__
    data["load_before"] = load_before
    data["notes"] = NOTES
    write_report(Path(args.out), data)


if __name__ == "__main__":
    main()
