"""Learning-rate schedules of the trainer, registered in ``mosaic.registry.LR_SCHEDULES``.

A schedule is ``factor(progress) -> float``: the multiple of ``TrainConfig.lr`` used at a step,
where ``progress`` in [0, 1) is the fraction of all planned steps (``epochs x steps per epoch``)
already taken. """

from __future__ import annotations

import math


def constant(progress: float) -> float:
    """``lr`` throughout (the default; the paper's)."""
    return 1.0


def cosine(progress: float) -> float:
    """Half a cosine from ``lr`` down to 0 at the last planned step (as CLIP's training, without
    warm-up)."""
    return 0.5 * (1.0 + math.cos(math.pi * progress))
