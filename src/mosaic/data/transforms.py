"""Standardisation with training-fold statistics; NaN values are repaired with the training-fold mean."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


@dataclass
class Standardizer:
    """Per-feature mean/std fitted on training rows only; ``transform`` fills NaN with the mean (-> 0)."""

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

    def transform(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32)
        x = np.where(np.isfinite(x), x, self.mean)
        return ((x - self.mean) / self.std).astype(np.float32)


def standardization_stats(modalities: dict[str, np.ndarray], train_idx: np.ndarray) -> dict[str, Standardizer]:
    """Per modality, the statistics of ``train_idx`` rows (feature axis = last axis) that training applies."""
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
    """Every modality standardised with statistics of ``train_idx`` rows (feature axis = last axis)."""
    return apply_standardization(modalities, standardization_stats(modalities, train_idx))
