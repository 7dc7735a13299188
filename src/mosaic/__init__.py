"""MOSAIC: unified multi-sensory object property representations learned from robot interaction.

The Python API (``docs/api.md``)::

    import mosaic run = mosaic.train(mosaic.RunConfig(out="runs/robot",
    dataset=mosaic.DatasetConfig(layout="native", root="DATA"))) mosaic.evaluate_category(run.root);
    mosaic.evaluate_fetch(run.root) model = mosaic.load_model(mosaic.export_model(run.root,
    "models/robot")) print(mosaic.fetch("bring an object that is heavy", model.embed("NEW_TRIALS"),
    model)[0])
"""

__version__ = "0.1.0"

#: the API, imported on first use (``import mosaic`` stays light)
_API = {
    "load_model": "mosaic.artifacts", "export_model": "mosaic.artifacts", "fetch": "mosaic.artifacts",
    "Model": "mosaic.artifacts", "Embedded": "mosaic.artifacts", "ModelFormatError": "mosaic.artifacts",
    "RunFormatError": "mosaic.rundir", "push": "mosaic.artifacts",
    "train": "mosaic.pipeline:train_run", "train_run": "mosaic.pipeline",
    "evaluate_category": "mosaic.tasks.category", "evaluate_fetch": "mosaic.tasks.fetch",
    "RunConfig": "mosaic.config", "DatasetConfig": "mosaic.config", "TrainConfig": "mosaic.config",
    "ModelConfig": "mosaic.config",
    "Layout": "mosaic.data.loading", "recordings_layout": "mosaic.data.loading",
    "RecordingSet": "mosaic.data.layouts.recordings",
    "train_calibration": "mosaic.pipeline", "evaluate_active_category": "mosaic.tasks.active_category",
    "interaction_curves": "mosaic.tasks.fetch_curves",
}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'mosaic' has no attribute {name!r}")
    import importlib

    module, _, attr = _API[name].partition(":")
    return getattr(importlib.import_module(module), attr or name)
