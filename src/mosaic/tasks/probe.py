"""Small classifiers on frozen representations, trained for several folds at once (batched weights).

``device``: probes are initialised on the CPU (the same weights everywhere), then trained there; probabilities
come back as CPU numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mosaic.config import ProbeConfig
from mosaic.devices import resolve_device, to_host

#: the probe kinds ``ProbeConfig.kind`` takes
PROBES = ("mlp", "linear")


class BatchedProbe(nn.Module):
    """E independent probes (one per fold) evaluated with batched matrix products."""

    def __init__(self, n_models: int, in_dim: int, n_classes: int, hidden: int | None) -> None:
        super().__init__()
        dims = [in_dim, hidden, n_classes] if hidden else [in_dim, n_classes]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(a)  # nn.Linear's default initialisation
            self.weights.append(nn.Parameter(torch.empty(n_models, a, b).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_models, 1, b).uniform_(-bound, bound)))

    def forward(self, x: torch.Tensor, members: slice = slice(None)) -> torch.Tensor:
        """``x`` (E, B, in_dim) -> logits (E, B, n_classes), for the probes ``members`` (default all)."""
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b[members], x, w[members])
            if i < len(self.weights) - 1:
                x = F.relu(x)
        return x


def fit_probes(
    xs: list[np.ndarray], ys: list[np.ndarray], n_classes: int, config: ProbeConfig,
    device: str | torch.device = "cpu",
) -> BatchedProbe:
    """One probe per (x, y) pair, trained together; each sees only its own rows."""
    if config.kind not in PROBES:
        raise ValueError(f"unknown probe {config.kind!r}; known: mlp, linear")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    e, d = len(xs), xs[0].shape[1]
    dev = resolve_device(device)
    probe = BatchedProbe(e, d, n_classes, config.hidden if config.kind == "mlp" else None).to(dev)
    opt = torch.optim.Adam(probe.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    n_max = max(len(x) for x in xs)
    bsz = min(config.batch_size, min(len(x) for x in xs))
    steps = max(1, math.ceil(n_max / bsz))
    # every member's rows padded to n_max and stacked: one gather per step for all members (pad rows are never
    # drawn: each member's order only holds its own row indices)
    xt = torch.zeros(e, n_max, d)
    yt = torch.zeros(e, n_max, dtype=torch.int64)
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        xt[i, :len(x)] = torch.from_numpy(np.asarray(x, np.float32))
        yt[i, :len(y)] = torch.from_numpy(np.asarray(y, np.int64))
    xt, yt = xt.to(dev), yt.to(dev)
    members = torch.arange(e, device=dev)[:, None]
    for _ in range(config.epochs):
        order = np.stack([np.resize(rng.permutation(len(x)), steps * bsz).reshape(steps, bsz) for x in xs], axis=1)
        order_t = torch.from_numpy(order).to(dev)  # (steps, E, B)
        for s in range(steps):
            idx = order_t[s]
            loss = F.cross_entropy(probe(xt[members, idx]).flatten(0, 1), yt[members, idx].flatten())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return probe


@torch.no_grad()
def predict_proba(probe: BatchedProbe, xs: list[np.ndarray]) -> list[np.ndarray]:
    """Class probabilities of each probe on its own rows (computed on the probe's device, returned on the CPU)."""
    dev = probe.weights[0].device
    out = []
    for i, x in enumerate(xs):  # rows differ in number per probe: one probe at a time
        logits = probe(torch.from_numpy(np.asarray(x, np.float32)).to(dev)[None], slice(i, i + 1))[0]
        out.append(to_host(torch.softmax(logits, dim=-1)))
    return out
