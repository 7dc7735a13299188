"""Active fetch: the robot chooses, one at a time, the (candidate, behavior) interaction with the
largest expected information gain about which candidate is the target, under the calibrated score
model's likelihoods (``mosaic.tasks.scoring``), performs it, updates the posterior and stops at a
confidence or a budget.

An interaction's outcome is its log ratio ``l``: under "this candidate is the target"
``N(+sep/2, spread)``, else ``N(-sep/2, spread)`` (the fit's, in log-ratio units, times the
temperature); the expected entropy of the posterior after it is computed by Gauss-Hermite
quadrature over both. Policies: ``active`` (that rule), ``random`` (a random order of the same
interactions), ``all`` (every interaction, Algorithm 2's information). """

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

POLICIES = ("all", "active")
#: the policies a benchmark compares (``random``: a seeded random order)
ORDERS = ("active", "random")
#: quadrature nodes per outcome distribution
NODES = 16
_X, _W = np.polynomial.hermite.hermgauss(NODES)


def entropy(p: np.ndarray) -> np.ndarray:
    """Entropy (nats) over the last axis."""
    p = np.clip(p, 1e-300, 1.0)
    return -(p * np.log(p)).sum(-1)


def _posterior(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(-1, keepdims=True)


def information_gain(logits: np.ndarray, candidate: np.ndarray, sep: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """Expected entropy reduction of the target posterior for each action (``gains``' first)."""
    return gains(logits, candidate, sep, spread)[0]


def gains(logits: np.ndarray, candidate: np.ndarray, sep: np.ndarray, spread: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Expected entropy reduction of the target posterior for each action.

    Args:
        logits: ``(n,)`` current log posterior (up to a constant) over the candidates.
        candidate: ``(a,)`` each action's candidate; sep, spread: ``(a,)`` its outcome's separation
            and spread in log-ratio units.

    Returns:
        ``(a,)`` twice: the expected information gain (nats), and the expected rise of the top
        posterior probability (how much the action is expected to improve the pick: its value for
        the decision); both 0 for an action of no separation.
    """
    p = _posterior(logits)
    h = entropy(p)
    a = len(candidate)
    # outcomes at the nodes of both hypotheses: (a, 2, NODES)
    means = np.stack([sep / 2, -sep / 2], 1)[:, :, None]
    outcome = means + np.sqrt(2.0) * spread[:, None, None] * _X[None, None, :]
    updated = np.broadcast_to(logits, (a, 2, NODES, len(logits))).copy()
    updated[np.arange(a), :, :, candidate] += outcome
    post = _posterior(updated)
    pi = p[candidate]

    def expect(x: np.ndarray) -> np.ndarray:  # (a, 2, NODES) -> (a,): over the nodes, then the hypotheses
        e = (x * _W).sum(-1) / np.sqrt(np.pi)
        return pi * e[:, 0] + (1 - pi) * e[:, 1]

    gain = h - expect(entropy(post))
    decision = expect(post.max(-1)) - p.max()
    informative = sep > 0
    return np.where(informative, np.maximum(gain, 0.0), 0.0), np.where(informative, np.maximum(decision, 0.0), 0.0)


@dataclass
class Episode:
    """One command's interactions: the picked candidate after each (None: a tie), the actions in
    order, and where the stopping rule stopped (how many interactions)."""

    picks: list[int | None]
    actions: list[tuple[int, int]]
    stopped: int

    @property
    def pick(self) -> int | None:
        return self.picks[self.stopped] if self.picks else None


def _pick(logits: np.ndarray) -> int | None:
    winners = np.flatnonzero(logits == logits.max())
    return int(winners[0]) if len(winners) == 1 else None


def run_episode(observe: Callable[[int, int], float | None], n_candidates: int, sep: np.ndarray, spread: np.ndarray,
                order: str = "active", budget: int | None = None, confidence: float = 1.0,
                rng: np.random.Generator | None = None, available: np.ndarray | None = None,
                temperature: float = 1.0, stop: bool = False, min_gain: float = 0.0) -> Episode:
    """Interactions on one command's candidates until the budget is spent (the whole curve is
    kept) and where the confidence stopped it.

    Args:
        observe: ``(candidate, behavior) -> log ratio`` of performing it (None: it cannot be
            performed; not asked again).
        n_candidates: how many candidates. sep, spread: ``(behaviors,)`` the outcome model per
            behavior (log-ratio units, before the temperature).
        order: ``active`` (largest expected information gain) or ``random``. budget: most
            interactions (default: every one). confidence: stop once the top posterior reaches it.
        available: ``(candidates, behaviors)`` the interactions that exist (default: all).
        temperature: the score model's factor on summed log ratios. stop: end at the confidence
            (else go on to the budget, keeping the whole curve). min_gain: also stop (``active``)
            once no interaction is expected to raise the top posterior by more than it.

    Returns:
        The ``Episode``: ``picks[n]`` the pick after ``n`` interactions.
    """
    n_b = len(sep)
    avail = np.ones((n_candidates, n_b), bool) if available is None else available.copy()
    budget = int(avail.sum()) if budget is None else min(budget, int(avail.sum()))
    rng = rng or np.random.default_rng(0)
    logits = np.zeros(n_candidates)
    picks, actions, stopped = [_pick(logits)], [], None
    while len(actions) < budget:
        if stopped is None and _posterior(logits).max() >= confidence:
            stopped = len(actions)
            if stop:
                break
        cand, beh = np.nonzero(avail)
        if not len(cand):
            break
        if order == "active":
            gain, decision = gains(logits, cand, temperature * sep[beh], temperature * spread[beh])
            if gain.max() <= 0:
                break
            if stopped is None and decision.max() < min_gain:
                stopped = len(actions)
                if stop:
                    break
            a = int(np.argmax(gain))
        else:
            a = int(rng.integers(len(cand)))
        i, b = int(cand[a]), int(beh[a])
        avail[i, b] = False
        value = observe(i, b)
        if value is None:
            continue
        logits[i] += temperature * value
        actions.append((i, b))
        picks.append(_pick(logits))
    return Episode(picks, actions, len(actions) if stopped is None else stopped)


@dataclass
class FoldScores:
    """One fold's commands under the calibrated score model: per command the picked candidate (-1:
    none), the interactions performed, and (``curves``) per order whether the target was picked
    after each number of interactions (``(commands, most interactions + 1)``)."""

    won: np.ndarray
    interactions: np.ndarray
    curves: dict[str, np.ndarray]


def score_fold(llr: np.ndarray, has: np.ndarray, lengths: list[int], sep: np.ndarray, spread: np.ndarray,
               temperature: float, policy: str = "all", budget: int | None = None, confidence: float = 1.0,
               curves: tuple[str, ...] = (), seed: int = 0, min_gain: float = 0.0) -> FoldScores:
    """The calibrated picks of a fold's commands.

    Args:
        llr: ``(commands, candidates, behaviors)`` each drawn trial's log ratio; has: ``(commands,
            behaviors, candidates)`` whether there is one (``mosaic.tasks.trials.TrialPlan.has``).
        lengths: candidates per command. sep, spread: ``(commands, behaviors)`` the outcome model.
        policy: ``all`` (every interaction) or ``active``. budget, confidence, min_gain: the active
            stopping rule. curves: orders (``ORDERS``) whose accuracy after every number of interactions is
            kept (no stopping). seed: the random order's.

    Returns:
        ``FoldScores``.
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    n_cmd = len(lengths)
    won, used = np.full(n_cmd, -1), np.zeros(n_cmd)
    most = int(has.sum((1, 2)).max(initial=0))
    kept = {o: np.zeros((n_cmd, most + 1), bool) for o in curves}
    rng = np.random.default_rng(seed)
    for c, n in enumerate(lengths):
        avail = has[c].T[:n]  # (candidates, behaviors)

        def observe(i: int, b: int, c: int = c) -> float:
            return float(llr[c, i, b])

        if policy == "all" or sep[c].max() <= 0:  # nothing to choose by: every interaction
            p = _pick(llr[c, :n].sum(1))
            used[c] = avail.sum()
        else:
            ep = run_episode(observe, n, sep[c], spread[c], "active", budget, confidence, available=avail,
                             temperature=temperature, stop=True, min_gain=min_gain)
            p, used[c] = ep.pick, ep.stopped
        won[c] = -1 if p is None else p
        for o in curves:
            ep = run_episode(observe, n, sep[c], spread[c], o, None, 1.0, rng, avail, temperature)
            hits = np.array([q == 0 for q in ep.picks])
            kept[o][c, :len(hits)] = hits
            kept[o][c, len(hits):] = hits[-1]
    return FoldScores(won, used, kept)
