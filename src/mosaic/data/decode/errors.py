"""The one error of the decoders."""

from __future__ import annotations


class DecodeError(ValueError):
    """A file cannot be decoded as the modality it is declared to be; the message names the
    file."""
