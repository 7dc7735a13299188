"""The trainable ResNet-18 signal encoder: shapes, torchvision key layout, pretrained loading,
errors."""

from __future__ import annotations

import logging

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import save_file

from mosaic.encoders.trainable.mlp import default_encoder_for
from mosaic.encoders.trainable.resnet import (
    NO_PRETRAINED_MESSAGE,
    SignalConv2d,
    SignalResNet18,
    _used_taps,
)
from mosaic.encoders.weights import WeightsFileError
from mosaic.registry import MODALITY_ENCODERS

BN = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")


def torchvision_resnet18_shapes() -> dict[str, tuple[int, ...]]:
    """torchvision ``resnet18().state_dict()`` key -> shape, written out from its architecture."""
    shapes: dict[str, tuple[int, ...]] = {"conv1.weight": (64, 3, 7, 7)}
    shapes.update({f"bn1.{b}": (64,) if b != "num_batches_tracked" else () for b in BN})
    stages = [(1, 64, 64), (2, 64, 128), (3, 128, 256), (4, 256, 512)]  # (layer, in, out)
    for layer, cin, cout in stages:
        for block in (0, 1):
            p = f"layer{layer}.{block}"
            shapes[f"{p}.conv1.weight"] = (cout, cin if block == 0 else cout, 3, 3)
            shapes[f"{p}.conv2.weight"] = (cout, cout, 3, 3)
            for bn in ("bn1", "bn2"):
                shapes.update({f"{p}.{bn}.{b}": (cout,) if b != "num_batches_tracked" else () for b in BN})
            if block == 0 and layer > 1:
                shapes[f"{p}.downsample.0.weight"] = (cout, cin, 1, 1)
                shapes.update({f"{p}.downsample.1.{b}": (cout,) if b != "num_batches_tracked" else () for b in BN})
    shapes["fc.weight"] = (1000, 512)
    shapes["fc.bias"] = (1000,)
    return shapes


TV_SHAPES = torchvision_resnet18_shapes()


def test_expected_table_is_torchvision_resnet18() -> None:
    assert len(TV_SHAPES) == 122  # torchvision resnet18: 62 parameters + 60 BatchNorm buffers
    assert TV_SHAPES["layer2.0.downsample.0.weight"] == (128, 64, 1, 1)
    assert TV_SHAPES["layer4.1.conv2.weight"] == (512, 512, 3, 3)
    assert "layer1.0.downsample.0.weight" not in TV_SHAPES
    params = sum(torch.Size(s).numel() for k, s in TV_SHAPES.items() if not k.endswith(("running_mean",
                 "running_var", "num_batches_tracked")))
    assert params == 11_689_512  # the published parameter count of ResNet-18


def test_key_names_and_shapes_match_torchvision() -> None:
    model = SignalResNet18(dim=1000)
    own = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    assert set(own) == set(TV_SHAPES)
    diff = {k: (own[k], TV_SHAPES[k]) for k in own if own[k] != TV_SHAPES[k]}
    assert diff == {"conv1.weight": ((64, 1, 7, 7), (64, 3, 7, 7))}  # one input channel instead of RGB


@pytest.mark.parametrize("shape", [(50, 7), (8, 3), (1, 1)])
def test_output_shape(shape: tuple[int, int]) -> None:
    enc = MODALITY_ENCODERS.create("resnet18", shape, 16, width=8)
    out = enc(torch.randn(3, *shape))
    assert out.shape == (3, 16)
    assert torch.isfinite(out).all()


def test_registered_and_default_for_signals() -> None:
    assert "resnet18" in MODALITY_ENCODERS.names()
    assert default_encoder_for((100, 7)) == "resnet18"
    with pytest.raises(ValueError, match="time, channel"):
        MODALITY_ENCODERS.create("resnet18", (7,), 16)
    enc = MODALITY_ENCODERS.create("resnet18", (20, 7), 16, width=8)
    with pytest.raises(ValueError, match=r"\(B, T, C\)"):
        enc(torch.randn(2, 1, 20, 7))


def test_trainable_gradients_reach_first_conv() -> None:
    enc = MODALITY_ENCODERS.create("resnet18", (32, 7), 8, width=8)
    enc(torch.randn(4, 32, 7)).pow(2).mean().backward()
    assert enc.conv1.weight.grad is not None and enc.conv1.weight.grad.abs().sum() > 0


def test_random_init_warns(caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    from mosaic.encoders.trainable import resnet

    monkeypatch.setattr(resnet, "_warned_no_pretrained", False)
    with caplog.at_level(logging.WARNING, logger="mosaic.encoders.trainable.resnet"):
        MODALITY_ENCODERS.create("resnet18", (20, 7), 8, width=8)
    assert NO_PRETRAINED_MESSAGE in caplog.text
    assert NO_PRETRAINED_MESSAGE == "resnet18: no pretrained weights given, starting from random initialisation"


def test_the_no_pretrained_warning_is_said_once_per_process(caplog: pytest.LogCaptureFixture,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """The "no pretrained weights" line printed 8 times a run (one ResNet per fold, behavior and
    fusion); a model built for counting its FLOPs (warnings held back) does not use it up."""
    from mosaic.config import ModelConfig
    from mosaic.encoders.trainable import resnet
    from mosaic.models.flops import sample_flops

    monkeypatch.setattr(resnet, "_warned_no_pretrained", False)
    with caplog.at_level(logging.WARNING, logger="mosaic"):
        sample_flops({"haptic": (20, 7)}, 8, ModelConfig(dim=8, hidden=16, encoders={"haptic": "resnet18"},
                                                           encoder_options={"haptic": {"width": 8}}))
        assert NO_PRETRAINED_MESSAGE not in caplog.text
        for _ in range(8):
            MODALITY_ENCODERS.create("resnet18", (20, 7), 8, width=8)
    assert caplog.text.count(NO_PRETRAINED_MESSAGE) == 1


def fake_imagenet_state() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    state = {}
    for k, s in TV_SHAPES.items():
        state[k] = torch.tensor(7) if k.endswith("num_batches_tracked") else torch.randn(s, generator=g)
    for k in state:
        if k.endswith("running_var"):
            state[k] = state[k].abs() + 0.5
    return state


@pytest.mark.parametrize("suffix", [".pth", ".safetensors"])
def test_pretrained_torchvision_format(tmp_path, suffix: str, caplog: pytest.LogCaptureFixture) -> None:
    state = fake_imagenet_state()
    path = tmp_path / f"resnet18-imagenet{suffix}"
    if suffix == ".pth":
        torch.save(state, path)
    else:
        save_file(state, str(path))
    with caplog.at_level(logging.WARNING, logger="mosaic.encoders.trainable.resnet"):
        enc = MODALITY_ENCODERS.create("resnet18", (40, 7), 32, pretrained=str(path))
    assert NO_PRETRAINED_MESSAGE not in caplog.text
    sd = enc.state_dict()
    assert torch.allclose(sd["conv1.weight"], state["conv1.weight"].mean(dim=1, keepdim=True))
    assert sd["conv1.weight"].shape == (64, 1, 7, 7)
    for k in ("layer1.0.conv1.weight", "layer3.0.downsample.0.weight", "layer4.1.bn2.running_var", "bn1.bias"):
        assert torch.equal(sd[k], state[k]), k
    assert sd["fc.weight"].shape == (32, 512)  # the ImageNet classifier is skipped
    enc.eval()
    assert enc(torch.randn(2, 40, 7)).shape == (2, 32)


def test_own_state_dict_round_trip(tmp_path) -> None:
    a = MODALITY_ENCODERS.create("resnet18", (30, 7), 12, width=8)
    with torch.no_grad():  # make BN statistics non-trivial
        for m in a.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    path = tmp_path / "own.pth"
    torch.save(a.state_dict(), path)
    b = MODALITY_ENCODERS.create("resnet18", (30, 7), 12, width=8, pretrained=path)
    for k, v in a.state_dict().items():
        if not k.startswith("fc."):
            assert torch.equal(b.state_dict()[k], v), k
    assert not torch.equal(a.fc.weight, b.fc.weight)
    b.fc.load_state_dict(a.fc.state_dict())
    a.eval()
    b.eval()
    x = torch.randn(3, 30, 7)
    assert torch.allclose(a(x), b(x))


def test_pretrained_wrong_width_names_file(tmp_path) -> None:
    path = tmp_path / "imagenet.pth"
    torch.save(fake_imagenet_state(), path)
    with pytest.raises(ValueError, match=r"imagenet\.pth.*width=8"):
        MODALITY_ENCODERS.create("resnet18", (30, 7), 12, width=8, pretrained=path)


def test_pretrained_not_a_resnet(tmp_path) -> None:
    path = tmp_path / "other.pth"
    torch.save({"encoder.weight": torch.zeros(3)}, path)
    with pytest.raises(ValueError, match=r"other\.pth: not a torchvision-format resnet18"):
        MODALITY_ENCODERS.create("resnet18", (30, 7), 12, pretrained=path)


def test_pretrained_missing_and_truncated(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.pth"):
        MODALITY_ENCODERS.create("resnet18", (30, 7), 12, pretrained=tmp_path / "nope.pth")
    good = tmp_path / "good.pth"
    torch.save(fake_imagenet_state(), good)
    for name in ("cut.pth", "cut.safetensors"):
        cut = tmp_path / name
        cut.write_bytes(good.read_bytes()[:100_000])
        with pytest.raises(WeightsFileError, match=name.replace(".", r"\.")):
            MODALITY_ENCODERS.create("resnet18", (30, 7), 12, pretrained=cut)


@pytest.mark.parametrize(("shape", "stride"), [((9, 1), 1), ((4, 1), 2), ((2, 1), 2), ((1, 1), 1), ((8, 2), 1),
                                               ((2, 2), 2), ((1, 5), 1), ((6, 7), 2)])
def test_signal_conv_equals_the_full_convolution(shape: tuple[int, int], stride: int) -> None:
    # the taps it skips only ever meet zero padding: same output and same gradients as nn.Conv2d
    torch.manual_seed(0)
    ours = SignalConv2d(3, 4, 3, stride, 1, bias=False)
    full = torch.nn.Conv2d(3, 4, 3, stride, 1, bias=False)
    full.load_state_dict(ours.state_dict())
    x = torch.randn(2, 3, *shape, requires_grad=True)
    a, b = ours(x), full(x)
    torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)
    ga = torch.autograd.grad(a.square().sum(), [x, ours.weight])
    gb = torch.autograd.grad(b.square().sum(), [x, full.weight])
    for u, v in zip(ga, gb, strict=True):
        torch.testing.assert_close(u, v, rtol=1e-5, atol=1e-5)


def test_taps_of_a_one_column_signal() -> None:
    # width 1 (a 7-channel signal from layer2 on): only the kernel's middle column meets data, no
    # padding needed
    assert _used_taps(1, 3, 1, 1) == (1, 1, 0, 0)
    assert _used_taps(2, 3, 2, 1) == (1, 2, 0, 0)  # stride 2 over 2 rows: the first tap only meets padding
    assert _used_taps(8, 3, 1, 1) == (0, 2, 1, 1)  # wide enough: the whole kernel, the usual padding


def test_resnet_on_torques_skips_padding_only_work() -> None:
    # (T, 7) torques: layer4's 3x3 convolutions see a 1x1 map, so their compute is a ninth of the
    # full kernel's
    model = SignalResNet18(16, width=8).eval()
    seen = []
    hooks = [m.register_forward_hook(lambda mod, inp, out: seen.append(tuple(inp[0].shape[-2:])))
             for m in model.layer4.modules() if isinstance(m, SignalConv2d)]
    out = model(torch.randn(2, 30, 7))
    for h in hooks:
        h.remove()
    assert out.shape == (2, 16)
    assert (1, 1) in seen


def test_trimmed_network_keeps_only_the_used_taps_and_computes_the_same() -> None:
    torch.manual_seed(0)
    full = SignalResNet18(16, width=8)
    trimmed = MODALITY_ENCODERS.create("resnet18", (29, 7), 16, width=8)
    trimmed.load_state_dict(full.state_dict())  # a full torchvision-shaped state dict loads into the trimmed one
    # layer4 sees a 1 x 1 map for 29 x 7 torques: its second 3x3 convolution keeps only its middle
    # tap
    assert trimmed.layer4[1].conv2.kernel().shape == (64, 64, 1, 1)
    # one-column kernels are stored tap-major, the matrix _column_conv multiplies by: (O, k, C)
    assert trimmed.layer4[1].conv2.weight.shape == (64, 1, 64)
    assert trimmed.layer3[1].conv1.weight.shape == (32, 3, 32)  # 2 x 1 maps: all three rows of taps are used
    # 2 columns in, stride 2: the first one of 3 is padding, the 3 x 2 kernel spans the rest (its
    # output: 1 column)
    assert trimmed.layer2[0].conv1.kernel().shape == (16, 8, 3, 2)
    assert trimmed.layer2[0].conv1.weight.shape == (16, 3, 8 * 2)
    # layer1's 3x3 convolutions on 2-wide maps: each of the 2 output columns reads both input
    # columns, with the kernel's taps 1-2 and 0-1: one matrix product too
    assert trimmed.layer1[0].conv1.col_offsets == (1, 0) and trimmed.layer1[0].conv1.weight.shape == (8, 3, 3 * 8)
    # a 1x1 projection of stride 2 on a 2-wide map reads only its first column: a 2-d convolution
    assert trimmed.layer2[0].downsample[0].kernel() is trimmed.layer2[0].downsample[0].weight
    n = sum(p.numel() for p in trimmed.parameters())
    assert n < sum(p.numel() for p in full.parameters()) // 2
    x = torch.randn(4, 29, 7)
    a, b = full(x), trimmed(x)
    # the same sums, some in another order: ~1e-7 apart per layer, which batch statistics of 4
    # samples on maps of a few pixels amplify (both networks are then ~1.5e-5 from a float64 one)
    torch.testing.assert_close(a, b, rtol=1e-4, atol=5e-5)
    full.eval(), trimmed.eval()  # fixed batch-norm statistics: the gradients compare to float rounding
    a, b = full(x), trimmed(x)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    a.square().sum().backward()
    b.square().sum().backward()
    w_full, w_trim = full.layer4[1].conv2.weight.grad, trimmed.layer4[1].conv2.weight.grad.transpose(1, 2)[..., None]
    torch.testing.assert_close(w_full[:, :, 1:2, 1:2], w_trim, rtol=1e-4, atol=1e-6)
    assert w_full.abs().sum() == w_full[:, :, 1, 1].abs().sum()  # the dropped taps' gradient was zero anyway
    # its state dict is torchvision's shapes, the dropped taps as zeros, and loads back to the same
    # network
    sd = trimmed.state_dict()
    assert {k: tuple(v.shape) for k, v in sd.items()} == {k: tuple(v.shape) for k, v in full.state_dict().items()}
    assert sd["layer4.1.conv2.weight"][:, :, 0].abs().sum() == 0
    again = MODALITY_ENCODERS.create("resnet18", (29, 7), 16, width=8)
    again.load_state_dict(sd)
    torch.testing.assert_close(again.eval()(x), b, rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"trimmed for"):
        trimmed(torch.randn(2, 40, 7))  # (30, 7) would pass: its maps are the same size from conv1 on


@pytest.mark.parametrize(("rows", "stride"), [(9, 1), (10, 2), (3, 1), (1, 1), (2, 2)])
def test_one_column_convolutions_are_one_matrix_product_with_the_2d_values(rows: int, stride: int,
                                                                           monkeypatch) -> None:
    from mosaic.encoders.trainable import resnet

    calls = []
    column_conv = resnet._column_conv
    monkeypatch.setattr(resnet, "_column_conv", lambda *a: calls.append(a[0].shape) or column_conv(*a))
    torch.manual_seed(0)
    conv = SignalConv2d(8, 16, 3, stride, 1, bias=False)
    x = torch.randn(5, 8, rows, 1, requires_grad=True)
    ours = conv(x)
    assert calls == [x.shape]
    full = F.conv2d(x, conv.weight, None, conv.stride, 1)  # the plain 2-d convolution, every tap
    torch.testing.assert_close(ours, full, rtol=1e-5, atol=1e-5)
    g1 = torch.autograd.grad(ours.square().sum(), [x, conv.weight])
    g2 = torch.autograd.grad(full.square().sum(), [x, conv.weight])
    for a, b in zip(g1, g2, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(("shape", "kernel", "stride", "pad"),
                         [((9, 2), 3, 2, 1), ((14, 1), 1, 2, 0), ((7, 1), 3, 1, 1), ((8, 2), 3, 1, 1)])
def test_thin_map_convolutions_are_tap_major_matrix_products_with_the_2d_values(
        shape: tuple[int, int], kernel: int, stride: int, pad: int) -> None:
    # layer2's first 3x3 convolution on a 2-wide map (its 3 x 2 used taps span it), a 1x1 projection
    # and a 3x3 convolution on one-column maps, and layer1's 3x3 convolution on 2-wide maps (two
    # output columns, each reading both input columns): one matrix product each, the kernel stored
    # tap-major
    torch.manual_seed(0)
    conv = SignalConv2d(8, 16, kernel, stride, pad, bias=False)
    full_weight = conv.weight.detach().clone()
    conv.trim(*shape)
    assert conv.tap_major and conv.weight.dim() == 3 and conv.weight.is_contiguous()
    x = torch.randn(5, 8, *shape, requires_grad=True)
    ours = conv(x)
    w = full_weight.clone().requires_grad_()
    full = F.conv2d(x, w, None, stride, pad)
    assert ours.shape == full.shape and ours.shape[-1] == len(conv.col_offsets)
    torch.testing.assert_close(ours, full, rtol=1e-5, atol=1e-5)
    gx, gw = torch.autograd.grad(ours.square().sum(), [x, conv.weight])
    fx, fw = torch.autograd.grad(full.square().sum(), [x, w])
    torch.testing.assert_close(gx, fx, rtol=1e-4, atol=1e-4)
    h0, h1, w0, w1 = conv.taps[:4]
    dropped = torch.ones_like(fw, dtype=torch.bool)
    dropped[:, :, h0:h1 + 1, w0:w1 + 1] = False
    assert not fw[dropped].any()  # the dropped taps only ever met padding: their gradient is zero
    kept = fw[:, :, h0:h1 + 1, w0:w1 + 1]
    torch.testing.assert_close(gw, kept.permute(0, 2, 3, 1).flatten(2), rtol=1e-4, atol=1e-4)  # (O, k, W * C)
    torch.testing.assert_close(conv.kernel(), full_weight[:, :, h0:h1 + 1, w0:w1 + 1], rtol=0, atol=0)
    sd = conv.state_dict()  # torchvision's shape back, the kept taps where they were
    torch.testing.assert_close(sd["weight"][:, :, h0:h1 + 1, w0:w1 + 1], full_weight[:, :, h0:h1 + 1, w0:w1 + 1])
    assert tuple(sd["weight"].shape) == tuple(full_weight.shape)
