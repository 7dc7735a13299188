"""Readers of each dataset layout: CY101 features, MOSAIC binary pickles (restricted unpickler),
native, raw."""
