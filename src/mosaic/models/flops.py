"""The arithmetic of a model's forward pass: its matrix products and convolutions, counted as they
run.

Used to schedule work (largest first) where only the relative cost matters.
``torch.utils.flop_counter`` counts more operators, but its first use imports ``torch._dynamo``
(about 2.5 s of a 2-core CPU, measured), as does a forward on the meta device (its decompositions
do): more than the scheduling they would serve gains. A forward of one sample on the CPU costs
milliseconds, and the products and convolutions counted here are where a MOSAIC model's arithmetic
is (for CY101's models the counts equal ``flop_counter``'s). """

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode

from mosaic.config import ModelConfig


def _linear(args, kwargs, out) -> float:
    weight = args[1] if len(args) > 1 else kwargs["weight"]
    return 2.0 * out.numel() * weight.shape[-1]


def _matmul(args, kwargs, out) -> float:
    return 2.0 * out.numel() * args[0].shape[-1]  # each output: a row of the first operand times a column


def _conv(args, kwargs, out) -> float:
    weight = args[1] if len(args) > 1 else kwargs["weight"]
    return 2.0 * out.numel() * math.prod(weight.shape[1:])  # each output: in_channels / groups x kernel taps


_COUNTED = {F.linear: _linear, torch.matmul: _matmul, torch.Tensor.matmul: _matmul, torch.Tensor.__matmul__: _matmul,
            torch.bmm: _matmul, torch.Tensor.bmm: _matmul, F.conv1d: _conv, F.conv2d: _conv, F.conv3d: _conv}


class _Counter(TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.flops = 0.0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        rule = _COUNTED.get(func)
        if rule is not None:
            self.flops += rule(args, kwargs, out)
        return out


def forward_flops(model: torch.nn.Module, inputs: dict[str, torch.Tensor]) -> float:
    """FLOPs (a multiply-add counts 2) of the matrix products and convolutions of
    ``model(inputs)``."""
    with _Counter() as counter:
        model(inputs)
    return counter.flops


@contextmanager
def _quiet() -> Iterator[None]:
    """mosaic's warnings held back: a model built only to be counted (e.g. "no pretrained weights")
    says again what the model trained from the same config says where it is built."""
    logger = logging.getLogger("mosaic")
    before = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(before)


def sample_flops(input_shapes: dict[str, tuple[int, ...]], text_dim: int, config: ModelConfig) -> float:
    """FLOPs of one sample's forward through the MOSAIC model ``config`` builds for these input
    shapes (built on the CPU, in eval mode, its initialisation drawn from a generator of its own:
    the caller's stream is left as it was; its warnings are not logged)."""
    from mosaic.models.mosaic import MosaicModel

    with torch.random.fork_rng(devices=[]), torch.no_grad(), _quiet():
        model = MosaicModel(input_shapes, text_dim, config).eval()
        return forward_flops(model, {m: torch.zeros((1, *s)) for m, s in input_shapes.items()})
