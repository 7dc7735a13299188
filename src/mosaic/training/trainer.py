"""Contrastive distillation of MOSAIC models into the frozen text space, one model per (fold,
behavior).

A *member* is one (behavior, fold). Members whose inputs have the same shapes (the folds of a
behavior, and behaviors that record the same modalities) train together: their parameters are
stacked and one vectorised step (``torch.func.vmap``) updates every member's model on its own batch.
Each member still sees only its own behavior's rows of its own fold's training objects; the result
is the same set of independent ``MosaicModel``s. Each member draws its batches and descriptions from
its fold's random stream, and the members share one dropout mask per step from a stream seeded by
the config, so (members of equal size) a model is the same whether it is trained alone or beside
others: a resumed run trains exactly what an uninterrupted one would. Stacking more members per step
is what makes training fast: a step costs mostly overhead. Convolutional models on a CPU are the
exception (``vectorised``): their members step one after the other on their slices of the same
stacks.

``device``: the inputs, the description bank, the stacked models and the temperature live there;
models are initialised on the CPU (the same initial weights on every device) and come back to the
CPU with their representations as numpy arrays. """

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch.func import functional_call, stack_module_state, vmap

from mosaic.catalog import Catalog, Fold, split_holdout
from mosaic.config import TrainConfig
from mosaic.data.behavior_data import BehaviorData
from mosaic.data.transforms import standardize_modalities
from mosaic.devices import fused_optimizer, resolve_device, to_host
from mosaic.models.losses import LearnableTemperature
from mosaic.models.mosaic import MosaicModel
from mosaic.registry import LOSSES, LR_SCHEDULES


class TrainingDivergedError(ValueError):
    """The loss of a fold's model became NaN or infinite; nothing of that (behavior, fold) is
    saved."""


def _check_finite(losses: list[float], members: list[Member], epoch: int, lr: float) -> None:
    """``losses``: each member's mean loss of the epoch, already on the host."""
    bad = [e for e in range(len(members)) if not np.isfinite(losses[e])]
    if bad:
        raise TrainingDivergedError(
            f"training diverged: {members[bad[0]].name} has a non-finite loss "
            f"({losses[bad[0]]}) at epoch "
            f"{epoch}; nothing of it was saved (try a lower --lr than {lr})")


@dataclass
class TrainResult:
    """A trained model, the unified representations of every row of the behavior, and the loss
    history."""

    fold: int
    model: MosaicModel
    reps: np.ndarray  # (n_rows, text_dim), L2-normalised, rows as in the BehaviorData
    fused: np.ndarray | None = None  # (n_rows, fusion.out_dim): the head's input, what category probes read
    history: list[dict] = field(default_factory=list)
    best_epoch: int | None = None
    holdout: list[str] = field(default_factory=list)
    temperature: float = 0.0
    behavior: str = ""


def embed(model: MosaicModel, mods: dict[str, np.ndarray], batch: int = 1024) -> np.ndarray:
    """Unified representations (L2-normalised) of every row, in eval mode, on the model's device."""
    return embed_features(model, mods, batch)[0]


@torch.no_grad()
def embed_features(model: MosaicModel, mods: dict[str, np.ndarray], batch: int = 1024
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Every row's unified representation (L2-normalised, in the text space) and its fused vector
    (the head's input, ``MosaicModel.fuse``), from one forward in eval mode on the model's
    device."""
    model.eval()
    device = next(model.parameters()).device
    n = next(iter(mods.values())).shape[0]
    reps, fused = [], []
    for i in range(0, n, batch):
        x = {m: torch.from_numpy(np.ascontiguousarray(a[i:i + batch])).to(device) for m, a in mods.items()}
        z = model.fuse(x)
        reps.append(F.normalize(model.head(z), dim=-1))
        fused.append(z)
    return to_host(torch.cat(reps)), to_host(torch.cat(fused))


def _host_model(model: MosaicModel) -> MosaicModel:
    """The trained model on the CPU, so results and saved state dicts do not depend on the
    device."""
    return model.cpu()


@contextmanager
def _no_mha_fastpath() -> Iterator[None]:
    """Keep ``nn.MultiheadAttention`` in eval mode off its fused inference kernel, which has no vmap
    batching rule (vmap would fall back to a slow per-model loop); vmapped parameters do not count
    as requiring grad, so autograd being on does not keep it off."""
    before = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        yield
    finally:
        torch.backends.mha.set_fastpath_enabled(before)


@dataclass(frozen=True)
class Member:
    """One model to train: a behavior's data, its description bank ``(n_objects, n_descriptions,
    text_dim)`` (row i: ``bank_objects[i]``) and the fold whose training objects it learns from."""

    data: BehaviorData
    bank: np.ndarray
    fold: Fold

    @property
    def name(self) -> str:
        return f"{self.data.behavior} fold {self.fold.index}"


@dataclass
class _Prepared:
    """Everything the members' training shares: standardised inputs stacked per member (rows padded
    to the longest member; padding is never drawn), rows, description ids."""

    rngs: list[np.random.Generator]  # one stream per member: its batches do not depend on the members beside it
    groups: torch.Tensor  # (E, n_rows) row -> index of its object in the description bank
    bank: torch.Tensor  # (n_banks, n_objects, n_descriptions, text_dim)
    bank_of: torch.Tensor  # (E,) member -> its bank
    splits: list[tuple[list[str], list[str]]]  # per member: (fit objects, holdout objects)
    fit_rows: list[np.ndarray]
    held_rows: list[np.ndarray]
    per_member: list[dict[str, np.ndarray]]  # inputs standardised with each member's training statistics
    inputs: dict[str, torch.Tensor]  # modality -> (E, n_rows, ...)
    shapes: dict[str, tuple[int, ...]]


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return a if len(a) == n else np.concatenate([a, np.zeros((n - len(a), *a.shape[1:]), a.dtype)])


def _prepare(members: list[Member], bank_objects: list[str], config: TrainConfig, catalog: Catalog,
             device: torch.device) -> _Prepared:
    shapes = members[0].data.input_shapes
    pos = {o: i for i, o in enumerate(bank_objects)}
    for mb in members:
        if mb.data.input_shapes != shapes:
            raise ValueError(f"{mb.name}: input shapes differ from {members[0].name}'s; train them apart")
        missing = sorted(set(mb.data.objects.tolist()) - set(pos))
        if missing:
            raise ValueError(f"no descriptions for objects {missing[:5]}")
    splits = [split_holdout(mb.fold.train, config.holdout_per_category, config.seed + mb.fold.index, catalog)
              for mb in members]
    fit_rows = [mb.data.rows_of(fit) for mb, (fit, _) in zip(members, splits, strict=True)]
    for mb, r in zip(members, fit_rows, strict=True):
        if len(r) < 2:
            raise ValueError(f"{mb.name}: {len(r)} training rows")
    per_member = [standardize_modalities(mb.data.modalities, r)  # training-fold statistics only
                  for mb, r in zip(members, fit_rows, strict=True)]
    n = max(len(mb.data) for mb in members)
    banks: dict[int, int] = {}  # id of a bank array -> its index (members of one behavior share theirs)
    distinct: list[np.ndarray] = []
    for mb in members:
        if id(mb.bank) not in banks:
            banks[id(mb.bank)] = len(distinct)
            distinct.append(np.ascontiguousarray(mb.bank, dtype=np.float32))
    return _Prepared(
        rngs=[np.random.default_rng([config.seed, mb.fold.index]) for mb in members],
        groups=torch.from_numpy(np.stack([_pad(np.array([pos[o] for o in mb.data.objects]), n)
                                          for mb in members])).to(device),
        bank=torch.from_numpy(np.stack(distinct)).to(device),
        bank_of=torch.tensor([banks[id(mb.bank)] for mb in members], device=device),
        splits=splits, fit_rows=fit_rows,
        held_rows=[mb.data.rows_of(held) for mb, (_, held) in zip(members, splits, strict=True)],
        per_member=per_member,
        inputs={m: torch.from_numpy(np.stack([_pad(p[m], n) for p in per_member])).to(device) for m in shapes},
        shapes=shapes,
    )


def _stack_models(prep: _Prepared, members: list[Member], text_dim: int, config: TrainConfig,
                  device: torch.device):
    """One model per member (seeded by its fold, initialised on the CPU: the same weights whatever
    the device), moved to ``device``, their parameters stacked for vmap, and a meta-device
    skeleton."""
    models = []
    for mb in members:
        torch.manual_seed(config.seed * 1000 + mb.fold.index)
        models.append(MosaicModel(prep.shapes, text_dim, config.model).to(device))
    params, buffers = stack_module_state(models)
    return models, params, buffers, copy.deepcopy(models[0]).to("meta")


def _matrices_transposed(stacked: dict[str, torch.Tensor]) -> tuple[dict[str, torch.Tensor], set[str]]:
    """The optimised leaves of the vmapped step, and the names of those stored transposed: every
    stacked matrix ``(E, out, in)`` (the weights that ``F.linear`` applies) is kept as its transpose
    ``(E, in, out)`` and seen by the model through a transposed view (``_model_layout``). Under vmap
    a linear layer's weight gradient comes out as ``input^T @ grad``, ``(in, out)``: in
    ``nn.Linear``'s own layout every step copied it into ``(out, in)``, and the forward read the
    weight transposed. Stored this way the gradient lands in place. Values are the same: only where
    the numbers lie in memory changes."""
    flipped = {k for k, v in stacked.items() if v.dim() == 3}
    return {k: v.detach().transpose(1, 2).contiguous().requires_grad_(v.requires_grad) if k in flipped else v
            for k, v in stacked.items()}, flipped


def _model_layout(leaves: dict[str, torch.Tensor], flipped: set[str]) -> dict[str, torch.Tensor]:
    """The leaves as the stacked model's parameters: transposed views of those stored transposed, so
    the optimiser's in-place updates are what the model sees."""
    return {k: v.transpose(1, 2) if k in flipped else v for k, v in leaves.items()}


class _EarlyStopping:
    """Per fold: the best holdout loss so far, its epoch and parameters, and epochs since it
    improved."""

    def __init__(self, n: int, patience: int) -> None:
        self.best_val = np.full(n, np.inf)
        self.best_epoch: list[int | None] = [None] * n
        self.best_state: list[dict | None] = [None] * n
        self.stale = np.zeros(n, int)
        self.patience = patience

    def update(self, epoch: int, val: np.ndarray, state: dict[str, torch.Tensor]) -> None:
        for e in range(len(val)):
            if val[e] < self.best_val[e]:
                self.best_val[e], self.best_epoch[e], self.stale[e] = val[e], epoch, 0
                self.best_state[e] = {k: v[e].detach().clone() for k, v in state.items()}
            else:
                self.stale[e] += 1

    def done(self) -> bool:
        return bool((self.stale >= self.patience).all())


def vectorised(model: torch.nn.Module, device: torch.device) -> bool:
    """Whether members' steps run as one ``vmap`` (else one after the other, on their slices of the
    stacked parameters). On a CPU a convolution under vmap becomes one grouped convolution, whose
    backward runs about a quarter slower than the members' own convolutions one by one (the haptic
    ResNet-18, 5 folds of 100 samples: 0.63 against 0.45 s a step); small dense models gain far more
    from one step than they lose."""
    convs = any(isinstance(m, torch.nn.modules.conv._ConvNd) for m in model.modules())
    return device.type != "cpu" or not convs


def _member_by_member(member_loss, n: int):
    """``vmap(member_loss, randomness="same")`` as a loop: member ``e`` computes on slice ``e`` of
    every stacked argument (views, so gradients and BatchNorm statistics land in the stacks), each
    from the same generator state, hence the shared dropout mask. Parameters are sliced by
    ``unbind``, whose backward stacks the members' gradients once; indexing each member would give
    every member a zero-filled gradient of the whole stack."""

    def step(p, b, x, t, g, ls):
        state = torch.get_rng_state()
        slices = {k: v.unbind(0) for k, v in p.items()}
        out = []
        for e in range(n):
            torch.set_rng_state(state)
            out.append(member_loss({k: v[e] for k, v in slices.items()}, {k: v[e] for k, v in b.items()},
                                   {m: a[e] for m, a in x.items()}, t[e], g[e], ls[e]))
        return torch.stack(out)

    return step


def train_folds(
    data: BehaviorData,
    folds: list[Fold],
    bank: np.ndarray,
    bank_objects: list[str],
    config: TrainConfig,
    catalog: Catalog,
    device: str | torch.device = "cpu",
) -> list[TrainResult]:
    """Train one model per fold on that fold's training objects; test objects are embedded, never
    trained on.

    ``bank`` is ``(n_objects, n_descriptions, text_dim)``, row i holding ``bank_objects[i]``'s
    descriptions; each step pairs every sample with one of its object's descriptions drawn at
    random. ``device``: where the training runs (``auto``, ``cpu``, ``cuda[:N]``, ``mps``); results
    come back on the CPU. """
    return train_members([Member(data, bank, f) for f in folds], bank_objects, config, catalog, device)


def train_members(
    members: list[Member],
    bank_objects: list[str],
    config: TrainConfig,
    catalog: Catalog,
    device: str | torch.device = "cpu",
    on_epoch: Callable[[list[dict]], None] | None = None,
) -> list[TrainResult]:
    """Train every member's model together (see the module's docstring); results in the members'
    order. ``catalog`` gives the objects' categories (early-stopping holdouts are drawn per
    category).

    ``on_epoch``: called after every epoch with each member's history row of it (members' order:
    ``epoch``, ``train_loss``, ``temperature``, ``val_loss`` with a holdout), values already on the
    host; what it does never changes the training (live tracking, ``mosaic.tracking``)."""
    if not members:
        return []
    loss_fn = LOSSES.get(config.loss)
    schedule = LR_SCHEDULES.get(config.lr_schedule)
    config.validate()
    dev = resolve_device(device)
    prep = _prepare(members, bank_objects, config, catalog, dev)
    models, params, buffers, base = _stack_models(prep, members, members[0].bank.shape[-1], config, dev)
    vmapped = vectorised(base, dev)
    params, flipped = _matrices_transposed(params) if vmapped else (params, set())  # the optimised leaves
    temperature = LearnableTemperature(config.init_temperature, n=len(members)).to(dev)
    opt = torch.optim.AdamW([{"params": list(params.values()), "weight_decay": config.weight_decay},
                             {"params": list(temperature.parameters()), "weight_decay": 0.0}], lr=config.lr,
                            fused=fused_optimizer(dev))

    def member_loss(p, b, x, t, g, ls):
        return loss_fn(functional_call(base, (p, b), (x,)), t, g, ls.exp().clamp(max=temperature.max_scale))

    # one dropout mask per step, shared by the members, drawn from a stream seeded here: a member's
    # model is then the same whether it trains alone (a resumed run) or stacked beside any others
    torch.manual_seed(config.seed)
    n_members = len(members)
    step_loss = vmap(member_loss, randomness="same") if vmapped else _member_by_member(member_loss, n_members)
    ar = torch.arange(n_members, device=dev)[:, None]

    def batch_loss(idx: np.ndarray, desc: np.ndarray) -> torch.Tensor:
        it = torch.from_numpy(idx).to(dev)
        x = {m: a[ar, it] for m, a in prep.inputs.items()}
        g = prep.groups[ar, it]
        t = prep.bank[prep.bank_of[:, None], g, torch.from_numpy(desc).to(dev)]
        return step_loss(_model_layout(params, flipped), buffers, x, t, g, temperature.log_scale)

    n_desc = members[0].bank.shape[1]
    n_max = max(len(r) for r in prep.fit_rows)
    bsz = min(config.batch_size, min(len(r) for r in prep.fit_rows))
    steps = max(1, n_max // bsz)
    has_val = all(len(r) > 1 for r in prep.held_rows)
    n_val = min(len(r) for r in prep.held_rows) if has_val else 0
    val_idx = np.stack([r[:n_val] for r in prep.held_rows]) if has_val else None
    val_desc = np.stack([g.integers(0, n_desc, n_val) for g in prep.rngs]) if has_val else None
    history: list[list[dict]] = [[] for _ in members]
    stopping = _EarlyStopping(n_members, config.patience)

    for epoch in range(config.epochs):
        base.train()
        orders = [np.resize(g.permutation(r), steps * bsz).reshape(steps, bsz)
                  for g, r in zip(prep.rngs, prep.fit_rows, strict=True)]
        order = np.stack(orders, axis=1)  # (steps, E, B)
        descs = np.stack([g.integers(0, n_desc, (steps, bsz)) for g in prep.rngs], axis=1)  # (steps, E, B)
        totals = torch.zeros(n_members, device=dev)
        for s in range(steps):
            for group in opt.param_groups:  # planned over every epoch: early stopping does not rescale it
                group["lr"] = config.lr * schedule((epoch * steps + s) / (config.epochs * steps))
            losses = batch_loss(order[s], descs[s])
            opt.zero_grad(set_to_none=True)
            losses.sum().backward()
            opt.step()
            totals += losses.detach()
        temps = to_host(1.0 / temperature().detach()).tolist()  # one device -> host copy per epoch
        mean_loss = to_host(totals / steps).tolist()
        _check_finite(mean_loss, members, epoch + 1, config.lr)
        rows = [{"epoch": epoch + 1, "train_loss": mean_loss[e], "temperature": temps[e]} for e in range(n_members)]
        if has_val:
            base.eval()
            with torch.no_grad(), _no_mha_fastpath():
                val = to_host(batch_loss(val_idx, val_desc))
            for e in range(n_members):
                rows[e]["val_loss"] = float(val[e])
            stopping.update(epoch + 1, val, {**_model_layout(params, flipped), **buffers})
        for e, r in enumerate(rows):
            history[e].append(r)
        if on_epoch is not None:
            on_epoch([dict(r) for r in rows])
        if has_val and stopping.done():
            break
    return _assemble(members, models, {**_model_layout(params, flipped), **buffers}, stopping, history, prep)


def _assemble(members: list[Member], models: list[MosaicModel], state: dict[str, torch.Tensor],
              stopping: _EarlyStopping, history: list[list[dict]], prep: _Prepared) -> list[TrainResult]:
    """Each member's model with the best holdout epoch's parameters *and* buffers (e.g. BatchNorm
    statistics), else the last epoch's, and the representations of every row of its behavior."""
    results = []
    for e, (mb, model) in enumerate(zip(members, models, strict=True)):
        model.load_state_dict(stopping.best_state[e] or {k: v[e].detach() for k, v in state.items()})
        at = history[e][(stopping.best_epoch[e] or len(history[e])) - 1]
        reps, fused = embed_features(model, prep.per_member[e])
        results.append(TrainResult(
            fold=mb.fold.index, model=_host_model(model), reps=reps, fused=fused, history=history[e],
            behavior=mb.data.behavior, best_epoch=stopping.best_epoch[e], holdout=prep.splits[e][1],
            temperature=at["temperature"],
        ))
    return results


def train_behavior(data: BehaviorData, fold: Fold, bank: np.ndarray, bank_objects: list[str],
                   config: TrainConfig, catalog: Catalog,
                   device: str | torch.device = "cpu") -> TrainResult:
    """One fold's model (see ``train_folds``)."""
    return train_folds(data, [fold], bank, bank_objects, config, catalog, device)[0]
