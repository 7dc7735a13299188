"""Input transforms and standardisation with training-fold statistics; NaN values are repaired with
the training-fold mean.

Input transforms (``mosaic.registry.INPUT_TRANSFORMS``) act on each row alone, before
standardisation, so they need no statistics and a saved model applies them to new trials as they
were applied in training. They exist because standardising is the wrong geometry for some features:
a colour histogram's raw bin counts depend on the object's size in the frame (CY101's rows sum to
1,300 .. 12,400 pixels) and a few large bins dominate, where the Hellinger map (proportions, then
square roots) compares histograms by their shape; and a joint colour histogram of few pixels over
many bins is mostly empty, where its per-channel marginals (``colour_marginals``) are not. """

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


def _counts(x: np.ndarray) -> tuple[np.ndarray, int]:
    """``x`` as float64 counts: negative values (an overflowed or corrupt bin) become 0 and are
    counted; NaN is kept (standardisation repairs it with the training mean)."""
    x = np.asarray(x, dtype=np.float64)
    bad = np.isfinite(x) & (x < 0)
    return np.where(bad, 0.0, x), int(bad.sum())


def l1_normalise(x: np.ndarray) -> tuple[np.ndarray, int]:
    """Counts -> proportions along the last axis (rows of zeros stay zero); negative counts repaired
    to 0."""
    c, repaired = _counts(x)
    total = np.nansum(c, axis=-1, keepdims=True)
    return (c / np.where(total > 0, total, 1.0)).astype(np.float32), repaired


def hellinger(x: np.ndarray) -> tuple[np.ndarray, int]:
    """The Hellinger map of a histogram: square roots of its proportions (Euclidean distance between
    mapped rows is the Hellinger distance between the histograms)."""
    p, repaired = l1_normalise(x)
    return np.sqrt(p), repaired


def colour_marginals(x: np.ndarray) -> tuple[np.ndarray, int]:
    """A joint colour histogram of ``k**3`` bins (``k`` per channel, in either channel order) -> its
    ``3 k`` per-channel marginals through the Hellinger map. Why: a few hundred to a few thousand
    pixels spread over ``k**3`` joint bins leave most of them empty, so a slight change of light
    moves mass into bins no training trial used; each channel's marginal keeps the colour with every
    bin filled."""
    c, repaired = _counts(x)
    k = round(c.shape[-1] ** (1 / 3))
    if k**3 != c.shape[-1]:
        raise ValueError(f"colour marginals need a joint histogram of k**3 bins, got {c.shape[-1]} per row")
    cube = c.reshape(*c.shape[:-1], k, k, k)
    marginals = np.concatenate([cube.sum(axis=(-2, -1)), cube.sum(axis=(-3, -1)), cube.sum(axis=(-3, -2))], -1)
    return hellinger(marginals)[0], repaired


def log1p_counts(x: np.ndarray) -> tuple[np.ndarray, int]:
    """``log(1 + count)``: compresses heavy-tailed counts without normalising them."""
    c, repaired = _counts(x)
    return np.log1p(c).astype(np.float32), repaired


def apply_input_transforms(modalities: dict[str, np.ndarray], transforms: dict[str, str]
                           ) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """``modalities`` with each named modality transformed (others as they are), and the values
    repaired per transformed modality. A transform naming a modality the data lacks is skipped (a
    behavior without it)."""
    from mosaic.registry import INPUT_TRANSFORMS

    out, repaired = dict(modalities), {}
    for m, name in transforms.items():
        if m in modalities:
            transform = INPUT_TRANSFORMS.get(name)  # an unknown name is the registry's error, as it stands
            try:
                out[m], repaired[m] = transform(modalities[m])
            except ValueError as e:  # e.g. a layout's default transform that does not fit one's own data
                raise ValueError(f"{m}: {e}; another input transform for it: dataset.transforms "
                                 f"(--transforms {m}=hellinger, or none)") from e
    return out, repaired


def transform_dataset(data: dict, transforms: dict[str, str]) -> dict:
    """Each behavior's ``BehaviorData`` with its modalities through ``transforms`` (in place, and
    returned), the values they repaired counted in its report."""
    for bd in data.values():
        bd.modalities, repaired = apply_input_transforms(bd.modalities, transforms)
        bd.report.transformed = {m: transforms[m] for m in repaired}
        bd.report.transform_repairs = sum(repaired.values())
    return data


@dataclass
class Standardizer:
    """Per-feature mean/std fitted on training rows only; ``transform`` fills NaN with the mean (->
    0)."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x_train: np.ndarray) -> Standardizer:
        x = np.asarray(x_train, dtype=np.float64)
        x = np.where(np.isfinite(x), x, np.nan)  # inf is as missing as NaN (transform treats both so)
        if x.shape[0] == 0:
            raise ValueError("cannot fit a standardizer on zero training rows")
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: repaired just below
            mean = np.nanmean(x, axis=0)
            std = np.nanstd(x, axis=0)
        mean = np.where(np.isfinite(mean), mean, 0.0)
        std = np.where(np.isfinite(std) & (std > 1e-8), std, 1.0)
        return cls(mean.astype(np.float32), std.astype(np.float32))

    def to_json(self) -> dict:
        """``{"mean": [...], "std": [...]}``, as a unit's info and an exported model's config hold
        it."""
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_json(cls, doc: dict) -> Standardizer:
        return cls(np.asarray(doc["mean"], np.float32), np.asarray(doc["std"], np.float32))

    def transform(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32)
        x = np.where(np.isfinite(x), x, self.mean)
        return ((x - self.mean) / self.std).astype(np.float32)


def standardization_stats(modalities: dict[str, np.ndarray], train_idx: np.ndarray) -> dict[str, Standardizer]:
    """Per modality, the statistics of ``train_idx`` rows (feature axis = last axis) that training
    applies."""
    out = {}
    for m, a in modalities.items():
        train = a.reshape(a.shape[0], -1)[train_idx] if a.ndim <= 2 else a[train_idx].reshape(-1, a.shape[-1])
        out[m] = Standardizer.fit(train)
    return out


def apply_standardization(modalities: dict[str, np.ndarray], stats: dict[str, Standardizer]) -> dict[str, np.ndarray]:
    """``modalities`` standardised with ``stats`` (from :func:`standardization_stats`)."""
    out = {}
    for m, a in modalities.items():
        flat = a.reshape(a.shape[0], -1) if a.ndim <= 2 else a.reshape(-1, a.shape[-1])
        out[m] = stats[m].transform(flat).reshape(a.shape)
    return out


def standardize_modalities(
    modalities: dict[str, np.ndarray], train_idx: np.ndarray
) -> dict[str, np.ndarray]:
    """Every modality standardised with statistics of ``train_idx`` rows (feature axis = last
    axis)."""
    return apply_standardization(modalities, standardization_stats(modalities, train_idx))
