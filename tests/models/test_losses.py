"""Contrastive losses: InfoNCE, the multi-positive variant, and the learnable temperature."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from mosaic.models.losses import LearnableTemperature, info_nce, multi_positive_info_nce


def _randn(*shape: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def _reference_multi_positive(x: torch.Tensor, t: torch.Tensor, groups: list[int], scale: float) -> float:
    """The definition written out: each row's KL divergence from the uniform distribution over its
    positives (mean of -log p over the positives, less log(#positives)), both directions."""
    sims = [[scale * float(F.cosine_similarity(x[i], t[j], dim=0)) for j in range(len(t))] for i in range(len(x))]

    def one_side(logits: list[list[float]]) -> float:
        total = 0.0
        for i, row in enumerate(logits):
            log_z = math.log(sum(math.exp(v) for v in row))
            positives = [j for j in range(len(row)) if groups[j] == groups[i]]
            total += -sum(row[j] - log_z for j in positives) / len(positives) - math.log(len(positives))
        return total / len(logits)

    transposed = [list(col) for col in zip(*sims, strict=True)]
    return 0.5 * (one_side(sims) + one_side(transposed))


def test_info_nce_aligned_orthogonal_pairs_is_zero() -> None:
    x = torch.eye(4) * 3.0  # norms do not matter: cosine similarities
    assert float(info_nce(x, torch.eye(4), 100.0)) < 1e-6


def test_info_nce_identical_rows_is_log_batch() -> None:
    x = torch.ones(5, 3)
    t = torch.tensor([[1.0, -2.0, 0.5]]).repeat(5, 1)
    torch.testing.assert_close(info_nce(x, t, 10.0), torch.tensor(math.log(5)))


def test_info_nce_is_symmetric() -> None:
    x, t = _randn(6, 4, seed=1), _randn(6, 4, seed=2)
    a, b = info_nce(x, t, 5.0), info_nce(t, x, 5.0)
    torch.testing.assert_close(a, b)
    assert float(a) > 0.1  # random pairs: far from zero


def test_info_nce_hand_computed() -> None:
    # logits = ln2 * I: each row's softmax puts 2/(2+1+1) = 0.5 on its own pair -> loss ln 2
    torch.testing.assert_close(info_nce(torch.eye(3), torch.eye(3), math.log(2)), torch.tensor(math.log(2)))


def test_multi_positive_equals_info_nce_for_distinct_groups() -> None:
    x, t = _randn(7, 5, seed=3), _randn(7, 5, seed=4)
    groups = torch.tensor([4, 0, 9, 1, 2, 3, 5])
    torch.testing.assert_close(multi_positive_info_nce(x, t, groups, 7.0), info_nce(x, t, 7.0))


def test_multi_positive_hand_computed_3x3() -> None:
    # rows 0 and 1 are the same object, and each trial sits on the *other* description of its object
    x = torch.eye(3)
    t = torch.eye(3)[[1, 0, 2]]
    groups = torch.tensor([0, 0, 1])
    s = math.log(2)
    # row 0 logits [0, s, 0] -> softmax [1/4, 1/2, 1/4]; target [1/2, 1/2, 0]: KL = 1/2 ln(1/2 /
    # 1/4) + 1/2 ln(1/2 / 1/2) = 0.5 ln 2; row 1 likewise; row 2 (alone in its group): -ln 1/2 = ln
    # 2. The logits are symmetric, so both directions agree.
    expected = (0.5 + 0.5 + 1.0) / 3 * math.log(2)
    got = multi_positive_info_nce(x, t, groups, s)
    torch.testing.assert_close(got, torch.tensor(expected))
    # plain InfoNCE punishes the same-object pairs as negatives: rows 0, 1 cost -ln 1/4 = 2 ln 2
    # each
    torch.testing.assert_close(info_nce(x, t, s), torch.tensor((2 + 2 + 1) / 3 * math.log(2)))


def test_multi_positive_has_no_false_negative_penalty() -> None:
    # three trials of one object and two of another, each exactly on its object's description:
    # InfoNCE cannot tell the same-object pairs apart and costs log(#duplicates) per row; the
    # multi-positive loss costs 0
    base = _randn(2, 8, seed=5)
    x = torch.cat([base[0].repeat(3, 1), base[1].repeat(2, 1)])
    groups = torch.tensor([3, 3, 3, 8, 8])
    scale = 1000.0 / float(1 - F.cosine_similarity(base[0], base[1], dim=0))  # other objects: negligible
    torch.testing.assert_close(info_nce(x, x, scale), torch.tensor((3 * math.log(3) + 2 * math.log(2)) / 5))
    assert abs(float(multi_positive_info_nce(x, x, groups, scale))) < 1e-5
    # and with a little noise on both sides it stays far below InfoNCE
    xn = x + 0.05 * _randn(5, 8, seed=6)
    tn = x + 0.05 * _randn(5, 8, seed=7)
    assert float(multi_positive_info_nce(xn, tn, groups, 50.0)) < float(info_nce(xn, tn, 50.0)) - 0.5


def test_multi_positive_matches_reference_on_random_asymmetric_input() -> None:
    x, t = _randn(6, 4, seed=8), _randn(6, 4, seed=9)
    groups = [0, 1, 0, 2, 1, 0]
    got = multi_positive_info_nce(x, t, torch.tensor(groups), 3.0)
    assert abs(float(got) - _reference_multi_positive(x, t, groups, 3.0)) < 1e-5


def test_losses_take_a_tensor_scale_with_gradient() -> None:
    temp = LearnableTemperature(0.5)
    x, t = _randn(4, 3, seed=10), _randn(4, 3, seed=11)
    multi_positive_info_nce(x, t, torch.tensor([0, 0, 1, 2]), temp()).backward()
    assert temp.log_scale.grad is not None and float(temp.log_scale.grad) != 0.0


def test_learnable_temperature_init_and_clamp() -> None:
    temp = LearnableTemperature(0.07)
    torch.testing.assert_close(temp(), torch.tensor(1 / 0.07))
    with torch.no_grad():
        temp.log_scale.fill_(math.log(1000.0))
    assert float(temp().detach()) == 100.0
    temp().backward()
    assert float(temp.log_scale.grad) == 0.0  # clamped: no gradient pushes the scale further up
    assert float(LearnableTemperature(0.001, max_scale=50.0)().detach()) == 50.0
