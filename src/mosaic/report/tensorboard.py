"""TensorBoard logs of a run's training curves, written from the histories the trainer keeps
(optional extra)."""

from __future__ import annotations

from pathlib import Path

from mosaic.rundir import RunDir, method_slug


def export_histories(run_path: str | Path, logdir: str | Path) -> int:
    """One TensorBoard run per (method, behavior, fold): ``loss/train``, ``loss/holdout``,
    ``temperature`` per epoch. Returns the number of units written."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as e:  # torch's writer needs the tensorboard package
        raise ImportError("TensorBoard logging needs the tensorboard package: pip install "
                          "'mosaic-multisensory[tensorboard]'") from e
    run = RunDir(run_path)
    n = 0
    for method in run.methods():
        for fold, behaviors in sorted(run.trained_units(method).items()):
            for b in behaviors:
                history = run.unit_info(method, fold, b).history
                with SummaryWriter(str(Path(logdir) / method_slug(method) / b / f"fold{fold}")) as w:
                    for row in history:
                        w.add_scalar("loss/train", row["train_loss"], row["epoch"])
                        if "val_loss" in row:
                            w.add_scalar("loss/holdout", row["val_loss"], row["epoch"])
                        w.add_scalar("temperature", row["temperature"], row["epoch"])
                n += 1
    return n
