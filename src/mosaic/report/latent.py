"""2-D maps of unified representations (the paper's figure): PCA and a linear autoencoder, fit on
the fold's training objects only, with the test objects marked; coloured by category or by a
property type of the run's catalog."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mosaic.baselines.published import LATENT_MAP_TYPES
from mosaic.catalog import Catalog, get_fold
from mosaic.io import atomic_path
from mosaic.rundir import RunDir

KINDS = ("pca", "autoencoder")


@dataclass
class LatentMap:
    coords: np.ndarray  # (n, 2)
    objects: np.ndarray  # (n,)
    test: np.ndarray  # (n,) bool: the fold's test objects
    kind: str
    behavior: str
    method: str
    fold: int


def project(reps: np.ndarray, fit_rows: np.ndarray, kind: str = "pca", seed: int = 0) -> np.ndarray:
    """2-D coordinates of every row, the projection fit on ``fit_rows`` only."""
    x = np.asarray(reps, np.float64)
    mu = x[fit_rows].mean(0)
    if kind == "pca":
        _, _, vt = np.linalg.svd(x[fit_rows] - mu, full_matrices=False)
        return (x - mu) @ vt[:2].T
    if kind == "autoencoder":
        return _linear_autoencoder(x - mu, fit_rows, seed)
    raise ValueError(f"unknown latent map {kind!r}; known: {', '.join(KINDS)}")


def _linear_autoencoder(x: np.ndarray, fit_rows: np.ndarray, seed: int, steps: int = 400) -> np.ndarray:
    """The paper's linear autoencoder (d -> 2 -> d, MSE), trained on the training rows."""
    import torch

    g = torch.Generator().manual_seed(seed)
    xt = torch.from_numpy(x.astype(np.float32))
    enc = torch.nn.Linear(x.shape[1], 2)
    dec = torch.nn.Linear(2, x.shape[1])
    for p in (*enc.parameters(), *dec.parameters()):
        torch.nn.init.normal_(p, std=0.05, generator=g)
    opt = torch.optim.Adam([*enc.parameters(), *dec.parameters()], lr=1e-2)
    fit = xt[torch.from_numpy(np.asarray(fit_rows))]
    for _ in range(steps):
        loss = ((dec(enc(fit)) - fit) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return enc(xt).double().numpy()


def latent_colors(catalog: Catalog) -> tuple[str, ...]:
    """What the report colours latent maps by: the category, then the paper's property types where
    the catalog has them all (CY101's), else every property type of the catalog."""
    paper = [t for t in LATENT_MAP_TYPES if t in catalog.property_types]
    return ("category", *(paper if len(paper) == len(LATENT_MAP_TYPES) else catalog.property_types))


def latent_map(run: RunDir, method: str, behavior: str, fold: int = 0, kind: str = "pca") -> LatentMap:
    """The 2-D map of a trained unit's representations, fit on the fold's training objects (the
    run's folds)."""
    objects, _trials, reps = run.load_unit(method, fold, behavior)
    f = get_fold(fold, run.catalog())
    test = np.isin(objects, list(f.test))
    return LatentMap(project(reps, np.flatnonzero(~test), kind), objects, test, kind, behavior, method, fold)


def color_values(objects: np.ndarray, color_by: str, catalog: Catalog) -> list[str]:
    """Each row's category, or its value of one of the catalog's property types (``-`` where
    unknown, the first of several)."""
    if color_by.lower() == "category":
        return [catalog.category_of(o) for o in objects]
    if color_by not in catalog.property_types:
        raise ValueError(f"unknown property type {color_by!r}; known: category, "
                         f"{', '.join(catalog.property_types)}")
    vals = [catalog.get(o).properties.get(color_by) for o in objects]
    return [v[0] if v else "-" for v in vals]


def nearest_centroid_accuracy(m: LatentMap, catalog: Catalog) -> float:
    """Share of test rows whose nearest training-category centroid in 2-D is their own category."""
    cats = np.array(color_values(m.objects, "category", catalog))
    train = ~m.test
    names = sorted(set(cats[train]))
    centroids = np.stack([m.coords[train & (cats == c)].mean(0) for c in names])
    d = ((m.coords[m.test][:, None] - centroids[None]) ** 2).sum(-1)
    return float((np.array(names)[d.argmin(1)] == cats[m.test]).mean())


def plot_latent(m: LatentMap, color_by: str, catalog: Catalog, ax=None):
    """Scatter of the map coloured by ``color_by`` (``color_values``); test objects drawn large,
    black-edged."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = np.array(color_values(m.objects, color_by, catalog))
    names = sorted(set(values))
    cmap = plt.get_cmap("tab20" if len(names) > 10 else "tab10")
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 5))
    for i, v in enumerate(names):
        sel = values == v
        c = [cmap(i % cmap.N)]
        ax.scatter(*m.coords[sel & ~m.test].T, s=10, c=c, alpha=0.6, label=v)
        ax.scatter(*m.coords[sel & m.test].T, s=40, c=c, edgecolors="black", linewidths=0.8)
    ax.set_title(f"{m.behavior} ({m.method}, fold {m.fold}, {m.kind}) by {color_by}; ringed: test objects",
                 fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    if len(names) <= 20:
        ax.legend(fontsize=6, ncol=1 if len(names) <= 10 else 2, loc="center left", bbox_to_anchor=(1.0, 0.5),
                  markerscale=1.5, frameon=False)
        ax.figure.tight_layout()
    return fig if fig is not None else ax.figure


def save_figure(fig, path: Path, formats: tuple[str, ...] = ("png", "svg")) -> list[Path]:
    """The figure as PNG (and SVG), atomically."""
    written = []
    for fmt in formats:
        p = Path(path).with_suffix(f".{fmt}")
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format=fmt, dpi=110)
        written.append(p)
    return written
