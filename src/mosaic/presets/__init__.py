"""Config presets shipped with mosaic, one YAML file each (``paper.yaml``: ``--paper``); read by
``mosaic.config.preset``."""
