"""ResNet-18 (BasicBlock [2, 2, 2, 2]) for time x channel signals, e.g. (T, 7) joint torques.

The signal is read as a 1-channel image ``(B, 1, T, C)``. Parameter names follow torchvision's
``resnet18`` (``conv1``, ``bn1``, ``layer1.0.conv1``, ..., ``fc``), so an ImageNet state dict in
torchvision format loads directly: conv1's RGB filters are averaged into one channel and ``fc``
(1000 classes) is skipped. """

from __future__ import annotations

import logging
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from mosaic.encoders.weights import load_weights_file

log = logging.getLogger(__name__)

NO_PRETRAINED_MESSAGE = "resnet18: no pretrained weights given, starting from random initialisation"


def _out_size(n: int, k: int, stride: int, pad: int) -> int:
    return (n + 2 * pad - k) // stride + 1


def _used_taps(n_in: int, k: int, stride: int, pad: int) -> tuple[int, int, int, int]:
    """Along one axis: the kernel taps ``lo..hi`` that meet the input (not only padding) for some
    output, and the zero padding (before, after) the trimmed kernel then needs for the same
    outputs."""
    n_out = _out_size(n_in, k, stride, pad)
    used = [j for j in range(k) if any(0 <= o * stride - pad + j < n_in for o in range(n_out))]
    lo, hi = used[0], used[-1]
    before = max(0, pad - lo)
    after = max(0, (n_out - 1) * stride - pad + hi - (n_in - 1))
    return lo, hi, before, after


def _column_conv(x: torch.Tensor, matrix: torch.Tensor, bias: torch.Tensor | None, k: int, stride: int, top: int,
                 bottom: int, n_cols: int = 1) -> torch.Tensor:
    """The convolution of thin maps ``(B, C, H, W)`` whose every output column reads all ``W`` input
    columns, as one matrix product: the ``k`` shifted views of the rows side by side (each row's ``W
    x C`` values), times ``matrix`` ``(n_cols * O, k * W * C)``, each output column's kernel taps in
    tap-major order (``_matrix``), over every (sample, output row) at once. The output ``(B, O, H',
    n_cols)`` is channels-last, from which the next such convolution reads its rows without a copy.
    oneDNN's convolutions of such thin maps run well below a core's matrix-product speed, and
    compute the taps that meet padding (``benchmarks/bench_haptic.py`` compares a training step with
    plain and with sliced-tap 2-d convolutions). The same sums, rounded in another order (about 1e-7
    apart)."""
    rows = x.permute(0, 2, 3, 1).flatten(2)  # (B, H, W * C)
    if top or bottom:
        rows = F.pad(rows, (0, 0, top, bottom))
    n = _out_size(rows.shape[1], k, stride, 0)
    views = [rows[:, j:j + (n - 1) * stride + 1:stride] for j in range(k)]
    cols = views[0] if k == 1 else torch.cat(views, dim=2)  # (B, n, k * W * C), tap-major
    out = F.linear(cols, matrix, bias)  # (B, n, n_cols * O)
    b = out.shape[0]
    return out.view(b, n, n_cols, -1).permute(0, 3, 1, 2)


def _tap_major(kernel: torch.Tensor) -> torch.Tensor:
    """``(O, C, k, W)`` -> ``(O, k, W * C)``, the order in which ``_column_conv`` lays out a row's
    taps."""
    return kernel.permute(0, 2, 3, 1).flatten(2)


class SignalConv2d(nn.Conv2d):
    """``nn.Conv2d`` that skips the kernel taps which only ever meet zero padding: a signal of 7
    channels is 1 column wide from ``layer2`` on, where a 3x3 convolution is really 3x1 (and 1x1 at
    ``layer4``). The sums left out are exactly zero, so the output is the full convolution's; the
    compute drops about 3x for (T, 7) torques. Same parameters as ``nn.Conv2d``.

    ``trim(h, w)``, for a network whose input size is fixed (a behavior's torques always are), keeps
    only the used taps as the ``weight`` parameter: slicing them out of a full weight at every step
    gives a full-size gradient of zeros that the backward fills, copies and adds, and that the
    optimizer then steps through (a fifth of a vectorised training step for 29 x 7 torques). Its
    state dict still holds the full torchvision-shaped kernel (zeros where the taps were dropped),
    and a full kernel loads into it. A kernel that ``_column_conv`` applies (every convolution from
    ``layer1`` on, for 7 channels, but ``layer2``'s strided projection) is kept tap-major, ``(O, k,
    kw * C)``, the layout of the matrix it multiplies by: permuting ``(O, C, k, 1)`` into it at
    every step, and the gradient back, took a sixth of a paper-scale step (512 x 512 x 3 kernels,
    batch 10). ``kernel()`` is the weight in ``nn.Conv2d``'s layout either way."""

    taps: tuple[int, int, int, int, int, int, int, int] | None = None  # h0, h1, w0, w1, pads (l, r, t, b)
    col_offsets: tuple[int, ...] | None = None  # trimmed for ``_column_conv``: per output column, the tap meeting
    # input column 0
    trimmed_for: tuple[int, int] | None = None  # the input size (H, W) that ``trim`` was given

    def _plan(self, h: int, w: int) -> tuple[int, int, int, int, int, int, int, int]:
        (kh, kw), (sh, sw), (ph, pw) = self.kernel_size, self.stride, self.padding
        h0, h1, top, bottom = _used_taps(h, kh, sh, ph)
        w0, w1, left, right = _used_taps(w, kw, sw, pw)
        return h0, h1, w0, w1, left, right, top, bottom

    def _plain(self) -> bool:
        return self.dilation != (1, 1) or self.padding_mode != "zeros" or isinstance(self.padding, str)

    def trim(self, h: int, w: int) -> tuple[int, int]:
        """Keep only the taps an ``(h, w)`` input uses; the output size ``(h', w')``."""
        out = tuple(_out_size(n, k, s, p) for n, k, s, p in zip((h, w), self.kernel_size, self.stride, self.padding,
                                                                strict=True))
        if self._plain() or self.taps is not None:
            return out
        taps = self._plan(h, w)
        h0, h1, w0, w1 = taps[:4]
        self.full_shape = tuple(self.weight.shape)
        kept = self.weight.detach()[:, :, h0:h1 + 1, w0:w1 + 1]
        self.col_offsets = self._column_offsets(w, kept.shape[-1], *taps[4:6])
        self.weight = nn.Parameter(self._stored(kept).clone())
        self.taps, self.trimmed_for = taps, (h, w)
        return out

    def _column_offsets(self, w: int, kernel_w: int, left: int, right: int) -> tuple[int, ...] | None:
        """For ``w``-wide inputs and a (trimmed) kernel ``kernel_w`` wide with that padding: per
        output column, the kernel tap that meets input column 0, if every output column reads all
        ``w`` columns (``_column_conv`` then applies), else None."""
        if self.groups != 1:
            return None
        n_cols = _out_size(w + left + right, kernel_w, self.stride[1], 0)
        offsets = tuple(left - c * self.stride[1] for c in range(n_cols))
        return offsets if all(0 <= j and j + w <= kernel_w for j in offsets) else None

    @property
    def tap_major(self) -> bool:
        """Whether ``weight`` is ``(O, k, kw * C)``: trimmed for ``_column_conv``."""
        return self.col_offsets is not None

    def _stored(self, kernel: torch.Tensor) -> torch.Tensor:
        """A trimmed kernel ``(O, C, k, kw)`` as the ``weight`` parameter holds it (tap-major or as
        it is)."""
        return _tap_major(kernel).contiguous() if self.tap_major else kernel

    def kernel(self) -> torch.Tensor:
        """The weight as ``(O, C, kh, kw)`` (a view of a tap-major parameter)."""
        if not self.tap_major:
            return self.weight
        o, k, _ = self.weight.shape
        return self.weight.view(o, k, -1, self.in_channels).permute(0, 3, 1, 2)

    def _matrix(self, kernel: torch.Tensor, w: int, offsets: tuple[int, ...]) -> torch.Tensor:
        """``_column_conv``'s matrix: each output column's ``w`` taps of ``kernel`` (``(O, C, k,
        kw)``, or the tap-major parameter), tap-major, the columns' kernels one above the other. A
        view of a tap-major kernel whose output is one column (no copy at each step; the gradient
        lands in place)."""
        tap_major = kernel.dim() == 3
        if tap_major and offsets == (0,) and kernel.shape[-1] == w * self.in_channels:
            return kernel.flatten(1)
        k4 = kernel.view(kernel.shape[0], kernel.shape[1], -1, self.in_channels) if tap_major else \
            kernel.permute(0, 2, 3, 1)  # (O, k, kw, C)
        return torch.cat([k4[:, :, j:j + w] for j in offsets]).flatten(1)

    def _conv(self, x: torch.Tensor, weight: torch.Tensor, left: int, right: int, top: int,
              bottom: int) -> torch.Tensor:
        w, tap_major = x.shape[-1], weight.dim() == 3
        offsets = self.col_offsets if tap_major else self._column_offsets(w, weight.shape[-1], left, right)
        if offsets is None:
            return self._conv2d(x, weight, left, right, top, bottom)
        k = weight.shape[1] if tap_major else weight.shape[2]
        return _column_conv(x, self._matrix(weight, w, offsets), self.bias, k, self.stride[0], top, bottom,
                            len(offsets))

    def _conv2d(self, x: torch.Tensor, weight: torch.Tensor, left: int, right: int, top: int,
                bottom: int) -> torch.Tensor:
        if top == bottom and left == right:
            return F.conv2d(x, weight, self.bias, self.stride, (top, left), groups=self.groups)
        return F.conv2d(F.pad(x, (left, right, top, bottom)), weight, self.bias, self.stride, 0, groups=self.groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.taps is not None:
            if tuple(x.shape[-2:]) != self.trimmed_for:
                raise ValueError(f"this convolution was trimmed for {self.trimmed_for} inputs, got "
                                 f"{tuple(x.shape[-2:])}")
            return self._conv(x, self.weight, *self.taps[4:])
        if self._plain():
            return super().forward(x)
        kh, kw = self.kernel_size
        h0, h1, w0, w1, *pads = self._plan(x.shape[-2], x.shape[-1])
        if (h0, h1, w0, w1) == (0, kh - 1, 0, kw - 1):
            return super().forward(x)
        return self._conv(x, self.weight[:, :, h0:h1 + 1, w0:w1 + 1], *pads)

    def _save_to_state_dict(self, destination, prefix, keep_vars):
        super()._save_to_state_dict(destination, prefix, keep_vars)
        if self.taps is not None:  # back to the full kernel, the dropped taps as zeros
            h0, h1, w0, w1 = self.taps[:4]
            full = self.weight.detach().new_zeros(self.full_shape)
            full[:, :, h0:h1 + 1, w0:w1 + 1] = self.kernel().detach()
            destination[prefix + "weight"] = full

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        key = prefix + "weight"
        if self.taps is not None and key in state_dict and tuple(state_dict[key].shape) == self.full_shape:
            h0, h1, w0, w1 = self.taps[:4]
            # load_state_dict passes its own copy of the dict
            state_dict[key] = self._stored(state_dict[key][:, :, h0:h1 + 1, w0:w1 + 1])
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection (1x1 projection when the shape changes)."""

    def __init__(self, inplanes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = SignalConv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = SignalConv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample: nn.Module | None = None
        if stride != 1 or inplanes != planes:
            # a SignalConv2d too, so that on one-column maps it is a matrix product like the others
            self.downsample = nn.Sequential(SignalConv2d(inplanes, planes, 1, stride, 0, bias=False),
                                            nn.BatchNorm2d(planes))

    def trim(self, h: int, w: int) -> tuple[int, int]:
        if self.downsample is not None:
            self.downsample[0].trim(h, w)
        return self.conv2.trim(*self.conv1.trim(h, w))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet18Trunk(nn.Module):
    """Stem and the four stages of ResNet-18; ``features`` maps ``(B, in_channels, H, W)`` to ``(B,
    8 * width)``."""

    def __init__(self, in_channels: int = 1, width: int = 64) -> None:
        super().__init__()
        self.width = width
        self.conv1 = nn.Conv2d(in_channels, width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        chans = [width, 2 * width, 4 * width, 8 * width]
        self.layer1 = nn.Sequential(BasicBlock(width, chans[0]), BasicBlock(chans[0], chans[0]))
        self.layer2 = nn.Sequential(BasicBlock(chans[0], chans[1], 2), BasicBlock(chans[1], chans[1]))
        self.layer3 = nn.Sequential(BasicBlock(chans[1], chans[2], 2), BasicBlock(chans[2], chans[2]))
        self.layer4 = nn.Sequential(BasicBlock(chans[2], chans[3], 2), BasicBlock(chans[3], chans[3]))
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.out_features = chans[3]
        for m in self.modules():  # torchvision's initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def trim(self, h: int, w: int) -> None:
        """Trim every block's convolutions for ``(B, C, h, w)`` inputs (see
        ``SignalConv2d.trim``)."""
        c, p = self.conv1, self.maxpool
        h, w = (_out_size(n, k, st, pd) for n, k, st, pd in zip((h, w), c.kernel_size, c.stride, c.padding,
                                                                strict=True))
        h, w = (_out_size(n, p.kernel_size, p.stride, p.padding) for n in (h, w))
        for layer in (self.layer1, self.layer2, self.layer3, self.layer4):
            for block in layer:
                h, w = block.trim(h, w)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(self.avgpool(x), 1)


class SignalResNet18(ResNet18Trunk):
    """``(B, T, C)`` signal -> 1-channel image -> ResNet-18 -> global average pool -> ``fc`` ->
    ``(B, dim)``."""

    def __init__(self, dim: int, width: int = 64) -> None:
        super().__init__(in_channels=1, width=width)
        self.fc = nn.Linear(self.out_features, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 3:
            raise ValueError(f"resnet18 expects (B, T, C) signals, got shape {tuple(x.shape)}")
        return self.fc(self.features(x.unsqueeze(1)))


def load_torchvision_resnet18(model: ResNet18Trunk, path: str | Path) -> None:
    """Load a torchvision-format ResNet-18 state dict (``.pth``/``.pt`` or ``.safetensors``) into
    ``model``.

    RGB ``conv1`` filters are averaged to the model's input channels (1); ``fc.*`` is skipped.
    Raises ``ValueError`` naming the file when keys or shapes do not match (e.g. another ``width``
    or architecture). """
    state = load_weights_file(path)
    state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    conv1 = state.get("conv1.weight")
    want_in = model.conv1.weight.shape[1]
    if conv1 is not None and conv1.dim() == 4 and conv1.shape[1] != want_in and want_in == 1:
        state["conv1.weight"] = conv1.mean(dim=1, keepdim=True)
    own = {k: v for k, v in model.state_dict().items() if not k.startswith("fc.")}
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise ValueError(
            f"{path}: not a torchvision-format resnet18 state dict "
            f"(missing keys: {missing[:5]}{'...' if len(missing) > 5 else ''}; "
            f"unexpected keys: {unexpected[:5]}{'...' if len(unexpected) > 5 else ''})"
        )
    bad = [(k, tuple(state[k].shape), tuple(v.shape)) for k, v in own.items() if state[k].shape != v.shape]
    if bad:
        k, got, want = bad[0]
        raise ValueError(f"{path}: shape of {k} is {got}, the model (width={model.width}) needs {want}")
    model.load_state_dict(state, strict=False)


_warned_no_pretrained = False


def _warn_no_pretrained() -> None:
    """:data:`NO_PRETRAINED_MESSAGE` once per process (a run builds one ResNet per fold, behavior
    and fusion: it printed 8 times); a model built while mosaic's warnings are held back (counted
    for FLOPs) does not use it up."""
    global _warned_no_pretrained
    if not _warned_no_pretrained and log.isEnabledFor(logging.WARNING):
        log.warning(NO_PRETRAINED_MESSAGE)
        _warned_no_pretrained = True


def resnet18_encoder(input_shape: tuple[int, ...], dim: int, pretrained: str | Path | None = None,
              width: int = 64) -> nn.Module:
    """Trainable ResNet-18 for ``(T, C)`` inputs; ``pretrained`` = local torchvision ImageNet
    weights file."""
    if len(input_shape) != 2:
        raise ValueError(f"resnet18 encoder takes (time, channel) signals, got input shape {input_shape}")
    model = SignalResNet18(dim, width=width)
    if pretrained:
        load_torchvision_resnet18(model, pretrained)
    else:
        _warn_no_pretrained()
    model.trim(*input_shape)  # after the initialisation and loading: the kept taps hold the same values
    return model
