"""Trained models as artifacts: self-describing unit folders, bundles of one method, loading and
fetching.

A *unit* folder holds one trained (method, behavior) model::

    config.json         format, mosaic version, model config, modality order and input shapes, the modalities'
                        kinds and frozen encoders (id, weights hash), the preprocessing target
                        lengths, the text encoder (id, dim, options), the standardisation
                        statistics, the training objects
    model.safetensors   the weights
    README.md           a model card: data, behavior, training settings, the run's metrics

A *bundle* (``mosaic export``, :meth:`Model.save_pretrained`) is a folder with its model card
``README.md`` (the Hub's YAML metadata, ``artifacts/card.py``), ``bundle.json`` (method, behaviors, the dataset's
catalog, and the fetch centring of a run scored centred: its fold's mean training target per
behavior and the mean generic-command embedding) and one unit folder per behavior;
:func:`load_model` reads it, :meth:`Model.embed` embeds new trials, :func:`fetch` ranks candidates
for a command, scored as the run's fetch evaluation scored it. A bundle goes to and comes from the
Hugging Face Hub as a model repository (``artifacts/hub.py``: ``load_model("user/repo")``;
``artifacts/publish.py``: :func:`push`). """

from mosaic.artifacts.checks import FORMAT, UNIT_FILES, VERSION, Centring, ModelFormatError
from mosaic.artifacts.export import export_model
from mosaic.artifacts.model import Embedded, Model, UnitModel, candidates_of, fetch, load_model
from mosaic.artifacts.publish import push

__all__ = ["FORMAT", "UNIT_FILES", "VERSION", "Centring", "Embedded", "Model", "ModelFormatError", "UnitModel",
           "candidates_of", "export_model", "fetch", "load_model", "push"]
