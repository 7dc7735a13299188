"""Active fetch: the robot chooses what to perform next by the expected information gain about
which candidate is the target, under the calibrated score model's likelihoods
(``mosaic.tasks.scoring``), performs it, updates the posterior and stops at a confidence, a budget
or a share of every interaction.

It performs *sweeps*: the behavior of the largest expected gain summed over the candidates still in
contention, performed on each of them, so that candidates are compared on the same behaviors (a
candidate observed by one behavior is not set against one observed by another through a
likelihood that is only approximately calibrated). An interaction's outcome is its log ratio
``l``: under "this candidate is the target" ``N(+sep/2, spread)``, else ``N(-sep/2, spread)`` (the
fit's, in log-ratio units, times the temperature); the expected entropy of the posterior after it
is computed by Gauss-Hermite quadrature over both. Policies: ``active`` (sweeps), ``all`` (every
interaction, Algorithm 2's information); orders for curves: ``active``, ``greedy`` (one
interaction of the largest gain at a time), ``random``. """

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mosaic.config import RunConfig

POLICIES = ("all", "active")
#: the policies a benchmark compares (``random``: a seeded random order)
ORDERS = ("active", "random")
#: every order an episode takes (``greedy``: one interaction of the largest gain at a time)
EPISODE_ORDERS = (*ORDERS, "greedy")
#: a candidate whose posterior is below it is out of contention: a sweep passes it by (chosen on
#: CY101's validation folds among 0.02, 0.05 and 0.1)
CONTENTION = 0.1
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


#: the stopping rule's defaults: ``mosaic evaluate fetch``'s options (``RunConfig``)
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(RunConfig)
             if f.name in ("budget_share", "confidence", "min_gain")}


@dataclass(frozen=True)
class StopRule:
    """When active fetch stops: the top posterior reached ``confidence``; ``budget`` interactions
    made (None: no count); ``budget_share`` of every interaction there is made (Algorithm 2's count: a
    third of 18 is 6); or no interaction expected to raise the top posterior by ``min_gain``.
    The defaults are ``RunConfig``'s (the CLI's)."""

    budget: int | None = None
    budget_share: float = _DEFAULTS["budget_share"]
    confidence: float = _DEFAULTS["confidence"]
    min_gain: float = _DEFAULTS["min_gain"]

    def __post_init__(self) -> None:
        if not 0.0 < self.budget_share <= 1.0:
            raise ValueError(f"the budget share must lie in (0, 1], got {self.budget_share}")
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"confidence must lie in [0, 1], got {self.confidence}")
        if self.budget is not None and self.budget < 1:
            raise ValueError(f"budget must be at least 1 interaction (None: no count), got {self.budget}")

    def cap(self, total: int) -> int:
        """Most interactions of an episode with ``total`` possible ones."""
        by_share = total if self.budget_share >= 1.0 else max(1, int(self.budget_share * total + 1e-9))
        return min(total, by_share, total if self.budget is None else self.budget)


#: no stopping and no cap: every interaction, in the order's order (the curves')
EVERY = StopRule(None, 1.0, 1.0, 0.0)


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


def _sweep(logits: np.ndarray, cand: np.ndarray, beh: np.ndarray, gain: np.ndarray) -> tuple[int, list[int]]:
    """The next sweep: the behavior of the largest expected gain summed over the candidates in
    contention (posterior above ``CONTENTION``; every candidate where none of them has a gain
    left), and the candidates in contention it can be performed on, the most probable first."""
    p = _posterior(logits)
    live = p[cand] > CONTENTION
    total = np.zeros(int(beh.max()) + 1)
    np.add.at(total, beh[live], gain[live])
    if total.max() <= 0:
        live[:] = True
        np.add.at(total, beh, gain)
    b = int(np.argmax(total))
    on = set(cand[live & (beh == b)].tolist())
    return b, [int(i) for i in np.argsort(-p, kind="stable") if int(i) in on]


def run_episode(observe: Callable[[int, int], float | None], n_candidates: int, sep: np.ndarray, spread: np.ndarray,
                order: str = "active", rule: StopRule = StopRule(), rng: np.random.Generator | None = None,
                available: np.ndarray | None = None, temperature: float = 1.0, stop: bool = False) -> Episode:
    """Interactions on one command's candidates until the rule's cap is spent (the whole curve is
    kept) and where the rule stopped it.

    Orders: ``active`` performs sweeps: the behavior of the largest expected information gain
    over the candidates in contention, performed on each of them (the candidates are compared on
    the same behaviors), the stopping rule checked between sweeps. ``greedy``: the one
    interaction of the largest expected gain at a time. ``random``: a random order.

    Args:
        observe: ``(candidate, behavior) -> log ratio`` of performing it (None: it cannot be
            performed; not asked again).
        n_candidates: how many candidates. sep, spread: ``(behaviors,)`` the outcome model per
            behavior (log-ratio units, before the temperature).
        order: one of ``EPISODE_ORDERS``. rule: the stopping rule and cap (``StopRule``).
        available: ``(candidates, behaviors)`` the interactions that exist (default: all).
        temperature: the score model's factor on summed log ratios. stop: end where the rule stops
            (else go on to its cap, keeping the whole curve).

    Returns:
        The ``Episode``: ``picks[n]`` the pick after ``n`` interactions.
    """
    if order not in EPISODE_ORDERS:
        raise ValueError(f"unknown order {order!r}; known: {', '.join(EPISODE_ORDERS)}")
    avail = np.ones((n_candidates, len(sep)), bool) if available is None else available.copy()
    cap = rule.cap(int(avail.sum()))
    rng = rng or np.random.default_rng(0)
    logits = np.zeros(n_candidates)
    picks, actions, stopped = [_pick(logits)], [], None
    queue: list[int] = []
    b = -1
    while len(actions) < cap:
        if not queue:
            if stopped is None and _posterior(logits).max() >= rule.confidence:
                stopped = len(actions)
                if stop:
                    break
            cand, beh = np.nonzero(avail)
            if not len(cand):
                break
            if order == "random":
                a = int(rng.integers(len(cand)))
                b, queue = int(beh[a]), [int(cand[a])]
            else:
                gain, decision = gains(logits, cand, temperature * sep[beh], temperature * spread[beh])
                if gain.max() <= 0:
                    break
                if stopped is None and decision.max() < rule.min_gain:
                    stopped = len(actions)
                    if stop:
                        break
                if order == "greedy":
                    a = int(np.argmax(gain))
                    b, queue = int(beh[a]), [int(cand[a])]
                else:
                    b, queue = _sweep(logits, cand, beh, gain)
        i = queue.pop(0)
        if not avail[i, b]:
            continue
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
               temperature: float, policy: str = "all", rule: StopRule = StopRule(), curves: tuple[str, ...] = (),
               seed: int = 0) -> FoldScores:
    """The calibrated picks of a fold's commands. Each command's candidates are shuffled (seeded)
    before its episode: the target comes first in ``llr``, and a policy must not learn that from
    the order (a tie among equal gains goes to the first candidate).

    Args:
        llr: ``(commands, candidates, behaviors)`` each drawn trial's log ratio; has: ``(commands,
            behaviors, candidates)`` whether there is one (``mosaic.tasks.trials.TrialPlan.has``).
        lengths: candidates per command. sep, spread: ``(commands, behaviors)`` the outcome model.
        policy: ``all`` (every interaction) or ``active``. rule: active fetch's stopping rule.
            curves: orders (``ORDERS``) whose accuracy after every number of interactions is kept
            (no stopping). seed: the shuffles' and the random order's.

    Returns:
        ``FoldScores``; ``won`` and the curves name candidates in ``llr``'s order (0: the target).
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    n_cmd = len(lengths)
    won, used = np.full(n_cmd, -1), np.zeros(n_cmd)
    most = int(has.sum((1, 2)).max(initial=0))
    kept = {o: np.zeros((n_cmd, most + 1), bool) for o in curves}
    rng, shuffle = np.random.default_rng(seed), np.random.default_rng([seed, 1])
    for c, n in enumerate(lengths):
        perm = shuffle.permutation(n)  # position j holds candidate perm[j]
        avail = has[c].T[:n][perm]  # (candidates, behaviors)

        def observe(j: int, b: int, c: int = c, perm: np.ndarray = perm) -> float:
            return float(llr[c, perm[j], b])

        if policy == "all" or sep[c].max() <= 0:  # nothing to choose by: every interaction
            p = _pick(llr[c, :n].sum(1))
            used[c] = avail.sum()
        else:
            ep = run_episode(observe, n, sep[c], spread[c], "active", rule, available=avail,
                             temperature=temperature, stop=True)
            p, used[c] = (None if ep.pick is None else int(perm[ep.pick])), ep.stopped
        won[c] = -1 if p is None else p
        for o in curves:
            ep = run_episode(observe, n, sep[c], spread[c], o, EVERY, rng, avail, temperature)
            hits = np.array([q is not None and perm[q] == 0 for q in ep.picks])
            kept[o][c, :len(hits)] = hits
            kept[o][c, len(hits):] = hits[-1]
    return FoldScores(won, used, kept)
