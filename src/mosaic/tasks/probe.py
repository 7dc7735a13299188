"""Small classifiers on frozen representations, trained for several folds at once (batched weights).

``device``: probes are initialised on the CPU (the same weights everywhere), then trained there;
probabilities come back as CPU numpy arrays. """

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mosaic.config import PROBE_KINDS, ProbeConfig
from mosaic.devices import fused_optimizer, resolve_device, to_host

#: the probe kinds ``ProbeConfig.kind`` takes
PROBES = PROBE_KINDS


class BatchedProbe(nn.Module):
    """E independent probes (one per fold) evaluated with batched matrix products."""

    def __init__(self, n_models: int, in_dim: int, n_classes: int, hidden: int | None,
                 seeds: list[int] | None = None) -> None:
        """``seeds``: one per probe, each drawing its own initial weights (default: one stream for
        all, drawn in turn), so a probe's weights do not depend on the probes beside it."""
        super().__init__()
        dims = [in_dim, hidden, n_classes] if hidden else [in_dim, n_classes]
        gens = [torch.Generator().manual_seed(s) for s in seeds] if seeds is not None else None
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(a)  # nn.Linear's default initialisation
            self.weights.append(nn.Parameter(_uniform((n_models, a, b), bound, gens)))
            self.biases.append(nn.Parameter(_uniform((n_models, 1, b), bound, gens)))

    def forward(self, x: torch.Tensor, members: slice = slice(None)) -> torch.Tensor:
        """``x`` (E, B, in_dim) -> logits (E, B, n_classes), for the probes ``members`` (default
        all)."""
        every = members == slice(None)  # indexing a parameter, even by ':', costs a zero-filled gradient copy
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w) if every else torch.baddbmm(b[members], x, w[members])
            if i < len(self.weights) - 1:
                x = F.relu(x)
        return x


def _uniform(shape: tuple[int, ...], bound: float, gens: list[torch.Generator] | None) -> torch.Tensor:
    if gens is None:
        return torch.empty(shape).uniform_(-bound, bound)
    return torch.stack([torch.empty(shape[1:]).uniform_(-bound, bound, generator=g) for g in gens])


def fit_probes(
    xs: list[np.ndarray], ys: list[np.ndarray], n_classes: int, config: ProbeConfig,
    device: str | torch.device = "cpu", member_seeds: list[int] | None = None,
) -> BatchedProbe:
    """One probe per (x, y) pair, trained together; each sees only its own rows.

    Each probe draws its initial weights and batch order from its own stream, seeded by
    ``config.seed`` and its ``member_seeds`` entry (default its position), and the loss is the sum
    of the probes' own mean losses: with the same batch size and steps per epoch (set by the largest
    and smallest member), a probe trains the same, up to float rounding, whether alone or stacked
    beside others (e.g. every behavior's folds in one call)."""
    config.validate()
    e, d = len(xs), xs[0].shape[1]
    seeds = list(range(e)) if member_seeds is None else [int(s) for s in member_seeds]
    if len(seeds) != e:
        raise ValueError(f"{len(seeds)} member seeds for {e} probes")
    rngs = [np.random.default_rng([config.seed, s]) for s in seeds]
    dev = resolve_device(device)
    probe = BatchedProbe(e, d, n_classes, config.hidden if config.kind == "mlp" else None,
                         seeds=[config.seed * 1_000_003 + s for s in seeds]).to(dev)
    opt = torch.optim.Adam(probe.parameters(), lr=config.lr, weight_decay=config.weight_decay,
                           fused=fused_optimizer(dev))
    n_max = max(len(x) for x in xs)
    bsz = min(config.batch_size, min(len(x) for x in xs))
    steps = max(1, math.ceil(n_max / bsz))
    # every member's rows padded to n_max and stacked: one gather per step for all members (pad rows
    # are never drawn: each member's order only holds its own row indices)
    xt = torch.zeros(e, n_max, d)
    yt = torch.zeros(e, n_max, dtype=torch.int64)
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        xt[i, :len(x)] = torch.from_numpy(np.asarray(x, np.float32))
        yt[i, :len(y)] = torch.from_numpy(np.asarray(y, np.int64))
    xt, yt = xt.to(dev), yt.to(dev)
    members = torch.arange(e, device=dev)[:, None]
    for _ in range(config.epochs):
        order = np.stack([np.resize(g.permutation(len(x)), steps * bsz).reshape(steps, bsz)
                          for g, x in zip(rngs, xs, strict=True)], axis=1)
        order_t = torch.from_numpy(order).to(dev)  # (steps, E, B)
        for s in range(steps):
            idx = order_t[s]
            logits = probe(xt[members, idx])  # (E, B, classes)
            per_row = F.cross_entropy(logits.flatten(0, 1), yt[members, idx].flatten(), reduction="none")
            loss = per_row.view(e, -1).mean(1).sum()  # each member's gradient is its own mean loss's
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return probe


@torch.no_grad()
def predict_proba(probe: BatchedProbe, xs: list[np.ndarray]) -> list[np.ndarray]:
    """Class probabilities of each probe on its own rows (computed on the probe's device, returned
    on the CPU)."""
    dev = probe.weights[0].device
    out = []
    for i, x in enumerate(xs):  # rows differ in number per probe: one probe at a time
        logits = probe(torch.from_numpy(np.asarray(x, np.float32)).to(dev)[None], slice(i, i + 1))[0]
        out.append(to_host(torch.softmax(logits, dim=-1)))
    return out
