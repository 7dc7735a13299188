"""Where tensors live: ``--device auto|cpu|cuda|cuda:N|mps`` -> a ``torch.device``, and copies back
to the host.

``auto`` is resolved where the work runs (a Ray worker resolves it on its own machine), so one
config can drive a CPU laptop and a GPU cluster. Results always come back as CPU numpy arrays / CPU
tensors, so run directories do not depend on the device that produced them. """

from __future__ import annotations

import numpy as np
import torch

from mosaic.config import check_device


def resolve_device(name: str | torch.device = "auto") -> torch.device:
    """``auto``: the first CUDA GPU when present, else Apple's MPS when present, else the CPU."""
    if isinstance(name, torch.device):
        return name
    check_device(name)
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        return torch.device("mps" if _mps_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} asked for, but torch sees no CUDA GPU (torch {torch.__version__})")
    if name.startswith("mps") and not _mps_available():
        raise ValueError(f"device {name!r} asked for, but torch sees no Apple MPS device (torch {torch.__version__}); "
                         "use --device cpu or auto")
    return torch.device(name)


def _mps_available() -> bool:
    mps = getattr(torch.backends, "mps", None)
    return mps is not None and mps.is_available()


def to_host(t: torch.Tensor) -> np.ndarray:
    """A tensor's values as a CPU numpy array (the one place results leave the device)."""
    return t.detach().cpu().numpy()


def uses_half(device: torch.device, half: bool) -> bool:
    """Half precision only where it pays and is safe for frozen inference: on a CUDA GPU."""
    return bool(half) and device.type == "cuda"


def fused_optimizer(device: torch.device) -> bool:
    """Whether Adam/AdamW may use their fused kernel on ``device``: one pass over the parameters
    instead of several (about 9x faster on a CPU for the stacked probes and models); not available
    on every device."""
    return device.type in ("cpu", "cuda", "mps")
