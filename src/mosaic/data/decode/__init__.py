"""Decoding of recordings as labs keep them: video files (PyAV), image folders (Pillow), audio files
(soundfile), tables (CSV / Parquet via pyarrow), streamed and resampled in time while decoded.

``resample``: the paper's temporal resampling, streamed (frames in, frames out, few held at once);
``video``: probe and stream a video file or an image folder; ``audio``: probe and read an audio
file; ``tables``: a time series from a CSV / Parquet table. Every error is a :class:`DecodeError`
naming the file. """

from mosaic.data.decode.errors import DecodeError

__all__ = ["DecodeError"]
