"""Training-step time of the haptic ResNet-18 on ``(T, 7)`` torques, on one thread: mosaic's (used
taps only, every thin-map convolution one matrix product on a tap-major kernel), the same network as
plain ``nn.Conv2d`` layers, and as it was before (the used taps sliced out of the full kernels at
every step, 2-d convolutions).

    python benchmarks/bench_haptic.py [--shapes 29x100,75x100,215x10] [--steps 20] [--width 64]

``TxB``: T time steps, batch B (binary reproduce: 29-75 x 100; paper scale: 215 x 10). Each step is
a forward, a backward and a fused Adam step, as in training. Also prints how far the two networks'
outputs are apart. """

from __future__ import annotations

import argparse
import json
import time

import torch
from torch import nn

from mosaic.encoders.trainable import resnet


def _step_ms(model: nn.Module, x: torch.Tensor, steps: int) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=1e-4, fused=True)

    def step() -> None:
        loss = model(x).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(3):  # oneDNN builds its kernels per shape
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t0) / steps * 1000


def _plain(width: int, seed: int) -> nn.Module:
    """The same network with every convolution a plain ``nn.Conv2d`` over the full kernel."""
    torch.manual_seed(seed)
    model = resnet.SignalResNet18(128, width=width)
    for m in model.modules():
        if isinstance(m, resnet.SignalConv2d):
            m.forward = nn.Conv2d.forward.__get__(m)
    return model


def _sliced(width: int, seed: int) -> nn.Module:
    """The network as it was: full kernels as parameters, the used taps sliced out at every step,
    2-d convolutions."""
    torch.manual_seed(seed)
    model = resnet.SignalResNet18(128, width=width)
    for m in model.modules():
        if isinstance(m, resnet.SignalConv2d):
            m._conv = m._conv2d
    return model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", default="29x100,75x100,215x10")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--width", type=int, default=64)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for spec in args.shapes.split(","):
        t, b = (int(v) for v in spec.split("x"))
        x = torch.randn(b, t, 7)
        plain = _plain(args.width, 0)
        torch.manual_seed(0)
        ours = resnet.resnet18_encoder((t, 7), 128, width=args.width)
        with torch.no_grad():
            gap = float((plain.eval()(x) - ours.eval()(x)).abs().max())
        plain.train(), ours.train()
        before = _sliced(args.width, 0).train()
        row = {"T": t, "batch": b, "plain_conv2d_ms": round(_step_ms(plain, x, args.steps), 1),
               "sliced_taps_conv2d_ms": round(_step_ms(before, x, args.steps), 1),
               "mosaic_ms": round(_step_ms(ours, x, args.steps), 1), "max_output_difference": gap}
        row["speedup"] = round(row["plain_conv2d_ms"] / row["mosaic_ms"], 2)
        print(json.dumps(row))
        rows.append(row)


if __name__ == "__main__":
    main()
