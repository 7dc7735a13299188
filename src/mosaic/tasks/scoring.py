"""The calibrated fetch score model: per behavior and asked property type, how that behavior's
similarity is distributed for the object a command describes and for the others, and from it a
posterior over which candidate is the target after any set of observed trials.

A similarity is *standardised* per (command, behavior) against the model's own training objects'
representations: ``z = (r . q - mean) / std`` over the training rows, in two variants, raw and
centred (the representation without its fold's mean training target, the command without the
generic-command mean). For each (behavior, asked key) the score model keeps the variant that
separates best, and an equal-variance Gaussian likelihood ratio on ``z``: target trials
``N(c + s/2, sd)``, others' ``N(c - s/2, sd)``, with ``s`` the separation shrunk by two standard
errors (at least 0): a behavior whose similarity does not separate what a command asks gets weight
0 for it. A key is the sorted tuple of the property types a command names (``category`` for a
category word); a key without enough calibration commands falls back to the pooled key ``*``.

Fitting only ever sees the calibration objects (``calibration_catalog``: each fold's training
objects less one per category, held out of a cross-fitted model, ``RUN/calibration``) and commands
generated over them from the catalog; never a fold's test objects, never a command file. """

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mosaic.catalog import Catalog, make_folds, split_holdout

#: the asked "type" of a category word (level 1)
CATEGORY = "category"
#: the pooled key every behavior has a fit for
ANY = ("*",)
#: the similarity variants a fit chooses between
VARIANTS = ("raw", "centred")
#: added to a fold's index to seed its calibration split (apart from validation and early stopping)
CALIBRATION_SEED = 9_000_011
#: fewest calibration commands a key needs for its own fit
MIN_COMMANDS = 12
#: standard errors the separation is shrunk by
SHRINK = 2.0
#: the unshrunk separation's share of a weight (breaks ties where no behavior separates)
TIE_BREAK = 1e-3


def calibration_dir(run_root: str | Path, repeat: int = 0) -> Path:
    """``RUN/calibration`` (``RUN/calibration_<r>`` for repeat r > 0): the run's cross-fitted
    calibration models (a run folder of its own)."""
    return Path(run_root) / ("calibration" if repeat == 0 else f"calibration_{repeat}")


def calibration_dirs(run_root: str | Path) -> list[Path]:
    """The run's calibration model folders that hold a run, in repeat order."""
    out, r = [], 0
    while (calibration_dir(run_root, r) / "config.json").exists():
        out.append(calibration_dir(run_root, r))
        r += 1
    return out


def calibration_catalog(catalog: Catalog, seed: int = 0, repeat: int = 0) -> Catalog:
    """``catalog`` with cross-fitting folds: fold k trains on its training objects less one of each
    category (seeded by ``seed``, ``repeat`` and k), which it then represents without having seen
    them. A catalog without splits (one fold of every object) is split from all its objects.

    Raises:
        ValueError: a fold whose categories have one training object each (none can be held out).
    """
    folds = make_folds(catalog) if catalog.splits else []
    bases = [(f.index, f.train) for f in folds] or [(0, tuple(catalog.names))]
    splits = []
    for k, train in bases:
        fit, held = split_holdout(tuple(train), 1, seed + CALIBRATION_SEED + 1000 * repeat + k, catalog)
        if not held:
            raise ValueError(f"fold {k}: no category has two training objects; the calibrated scorer needs one "
                             "held out per category")
        splits.append((tuple(fit), tuple(held)))
    import dataclasses

    return dataclasses.replace(catalog, splits=tuple(splits))


def _vocabulary(catalog: Catalog) -> list[tuple[str, str]]:
    """``(word, type)`` for every property value, synonym and category word, longest first."""
    words = {(w.lower(), t) for t in catalog.property_types for v in catalog.all_values(t)
             for w in catalog.synonyms_of(t, v)}
    words |= {(w.lower(), CATEGORY) for c in catalog.categories for w in catalog.category_words(c)}
    return sorted(words, key=lambda x: (-len(x[0]), x))


def asked_types(query: str, catalog: Catalog, vocabulary: list[tuple[str, str]] | None = None) -> tuple[str, ...]:
    """The property types (and ``category``) a command's words name, sorted; ``ANY`` when it names
    none. A word shared by two types names both."""
    text = " " + re.sub(r"[^a-z0-9]+", " ", query.lower()) + " "
    found = set()
    for w, t in vocabulary or _vocabulary(catalog):
        token = " " + re.sub(r"[^a-z0-9]+", " ", w).strip() + " "
        if token.strip() and token in text:
            found.add(t)
    return tuple(sorted(found)) or ANY


@dataclass(frozen=True)
class BehaviorFit:
    """One (behavior, key)'s likelihood model on standardised similarity ``z``.

    Attributes:
        variant: ``raw`` or ``centred``. centre: the midpoint of the two means. separation: the
        target's mean minus the others', shrunk (>= 0). spread: the pooled standard deviation.
        commands: calibration commands it was fitted on.
    """

    variant: str
    centre: float
    separation: float
    spread: float
    commands: int
    raw_separation: float = 0.0

    @property
    def weight(self) -> float:
        """The log ratio's slope: the shrunk separation's, plus a thousandth of the unshrunk one's
        (only a tie-break where nothing separates)."""
        return (self.separation + TIE_BREAK * max(self.raw_separation, 0.0)) / self.spread ** 2

    def log_ratio(self, z: np.ndarray) -> np.ndarray:
        """log p(z | target) - log p(z | not the target)."""
        return self.weight * (np.asarray(z, float) - self.centre)

    def means(self) -> tuple[float, float]:
        """(target's, others') mean of ``z``."""
        return self.centre + self.separation / 2, self.centre - self.separation / 2

    def to_json(self) -> dict:
        return {"variant": self.variant, "centre": self.centre, "separation": self.separation,
                "spread": self.spread, "commands": self.commands, "raw_separation": self.raw_separation}


@dataclass
class Observations:
    """Calibration observations of one behavior: per trial of a candidate of a calibration command,
    its command, key, whether the candidate is the target, and ``z`` per variant."""

    command: np.ndarray  # (n,) int
    key: list[tuple[str, ...]]  # (n,)
    target: np.ndarray  # (n,) bool
    z: np.ndarray  # (n, len(VARIANTS))


def _fit_one(z: np.ndarray, target: np.ndarray, command: np.ndarray, variant: str) -> BehaviorFit:
    z1, z0 = z[target], z[~target]
    n_cmd = len(np.unique(command))
    d = float(z1.mean() - z0.mean())
    spread = float(np.sqrt(((z1 - z1.mean()) ** 2).sum() + ((z0 - z0.mean()) ** 2).sum()) / max(len(z) - 2, 1) ** 0.5)
    spread = max(spread, 1e-3)
    # the commands are the independent units (trials of one object are not): the standard error over
    # them
    se = spread * np.sqrt(2.0 / max(n_cmd, 1))
    sep = max(0.0, d - SHRINK * se)
    return BehaviorFit(variant, float((z1.mean() + z0.mean()) / 2), sep, spread, n_cmd, d)


def fit_behavior(obs: Observations) -> dict[tuple[str, ...], BehaviorFit]:
    """Per key with at least ``MIN_COMMANDS`` calibration commands (and ``ANY``, pooled): the variant
    whose shrunk separation per spread is largest, and its fit."""
    keys = np.array(["|".join(k) for k in obs.key])
    out = {}
    for key in [ANY, *sorted(set(obs.key))]:
        sel = np.ones(len(keys), bool) if key == ANY else keys == "|".join(key)
        if not sel.any() or not obs.target[sel].any() or obs.target[sel].all():
            continue
        if key != ANY and len(np.unique(obs.command[sel])) < MIN_COMMANDS:
            continue
        fits = [_fit_one(obs.z[sel, v], obs.target[sel], obs.command[sel], name) for v, name in enumerate(VARIANTS)]
        out[key] = max(fits, key=lambda f: (f.separation / f.spread, f.variant == VARIANTS[0]))
    return out


@dataclass
class ScoreModel:
    """A fold's calibrated score model: ``fits[behavior][key]`` and the temperature that calibrates
    the summed log ratios (fitted on the calibration commands, per behavior set).

    ``calibration``: per behavior, the calibration observations' mean log ratio per (command,
    candidate), kept to fit temperatures (training objects only)."""

    fits: dict[str, dict[tuple[str, ...], BehaviorFit]]
    calibration: dict[str, np.ndarray] = field(default_factory=dict, repr=False)  # behavior -> (cmds, cands)
    calibration_mask: np.ndarray | None = field(default=None, repr=False)  # (cmds, cands): a candidate there
    _temperature: dict[tuple[str, ...], float] = field(default_factory=dict, repr=False)

    def fit_for(self, behavior: str, key: tuple[str, ...]) -> BehaviorFit | None:
        """The fit of ``key`` for ``behavior``, else its pooled fit (None: the behavior has none)."""
        fits = self.fits.get(behavior, {})
        return fits.get(tuple(key)) or fits.get(ANY)

    def temperature(self, behaviors: list[str]) -> float:
        """The factor on summed log ratios that maximises the calibration commands' likelihood of
        their targets with ``behaviors`` (1 without calibration commands)."""
        bs = tuple(sorted(b for b in behaviors if b in self.calibration))
        if bs not in self._temperature:
            self._temperature[bs] = _fit_temperature([self.calibration[b] for b in bs], self.calibration_mask)
        return self._temperature[bs]

    def to_json(self) -> dict:
        return {b: {"|".join(k): f.to_json() for k, f in fits.items()} for b, fits in self.fits.items()}


def _fit_temperature(llrs: list[np.ndarray], mask: np.ndarray | None) -> float:
    if not llrs or mask is None:
        return 1.0
    total = np.sum(llrs, axis=0)
    best, best_ll = 1.0, -np.inf
    for t in np.geomspace(0.02, 4.0, 60):
        ll = np.where(mask, t * total, -np.inf)
        ll = ll - ll.max(1, keepdims=True)
        logp = ll[:, 0] - np.log(np.exp(ll).sum(1))
        if logp.sum() > best_ll:
            best, best_ll = float(t), float(logp.sum())
    return best


def posterior(log_ratio: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Posterior over candidates (last axis) from summed log ratios, a uniform prior; ``mask``
    False: no such candidate (probability 0)."""
    ll = np.asarray(log_ratio, float)
    if mask is not None:
        ll = np.where(mask, ll, -np.inf)
    ll = ll - ll.max(-1, keepdims=True)
    p = np.exp(ll)
    return p / p.sum(-1, keepdims=True)


def fit_score_model(observations: dict[str, Observations], n_commands: int, n_candidates: int,
                    candidate: dict[str, np.ndarray]) -> ScoreModel:
    """The score model of one fold from its calibration observations.

    Args:
        observations: per behavior, every calibration trial's observation (``Observations``).
        n_commands, n_candidates: the calibration commands and the most candidates one has.
        candidate: per behavior, each observation's candidate position in its command.

    Returns:
        The fitted model, with the calibration commands' mean log ratios for its temperatures.
    """
    fits = {b: fit_behavior(o) for b, o in observations.items()}
    calib, mask = {}, np.zeros((n_commands, n_candidates), bool)
    for b, o in observations.items():
        llr_sum = np.zeros((n_commands, n_candidates))
        count = np.zeros((n_commands, n_candidates))
        for key in set(o.key):
            sel = np.array([k == key for k in o.key])
            f = fits[b].get(key) or fits[b].get(ANY)
            if f is None:
                continue
            z = o.z[sel, VARIANTS.index(f.variant)]
            np.add.at(llr_sum, (o.command[sel], candidate[b][sel]), f.log_ratio(z))
            np.add.at(count, (o.command[sel], candidate[b][sel]), 1)
        mask |= count > 0
        calib[b] = np.where(count > 0, llr_sum / np.maximum(count, 1), 0.0)
    return ScoreModel(fits, calib, mask)
