"""Time series stored as tables: a ``.csv`` with a header row, or a ``.parquet`` file (pyarrow),
one column per declared channel and optionally a ``timestamp`` column (seconds).

Without timestamps the rows are samples at the declared rate; with them the rows are interpolated
onto an even grid at the declared rate over the stream's own start and end (or a trial window), so
an irregularly sampled sensor is read at its true times. """

from __future__ import annotations

from pathlib import Path

import numpy as np

from mosaic.data.decode.errors import DecodeError
from mosaic.extras import require

TABLE_EXTENSIONS = (".csv", ".parquet")
TIMESTAMP = "timestamp"


def read_table(path: Path, channels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
    """``(values (rows, channels) float32, timestamps (rows,) float64 or None)`` of a table.

    Raises:
        DecodeError: unreadable, a declared channel missing (naming it and the columns there are),
        a non-numeric column, or timestamps that are not increasing; each naming the file.
    """
    pa = require("pyarrow", "data", "reading CSV and Parquet tables")

    path = Path(path)
    try:
        if path.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(str(path))
        else:
            import pyarrow.csv as pcsv

            table = pcsv.read_csv(str(path))
    except (pa.ArrowException, OSError) as e:
        raise DecodeError(f"{path}: not a readable table ({e})") from e
    missing = [c for c in channels if c not in table.column_names]
    if missing:
        raise DecodeError(f"{path}: channel {', '.join(map(repr, missing))} missing (the declared channels are "
                          f"{', '.join(channels)}; the file has columns {', '.join(table.column_names)})")
    try:
        values = np.stack([table.column(c).to_numpy(zero_copy_only=False).astype(np.float32) for c in channels],
                          axis=1)
        times = (table.column(TIMESTAMP).to_numpy(zero_copy_only=False).astype(np.float64)
                 if TIMESTAMP in table.column_names else None)
    except (ValueError, TypeError, pa.ArrowException) as e:
        raise DecodeError(f"{path}: a column is not numeric ({e})") from e
    if times is not None and (len(times) < 2 or not np.all(np.diff(times) > 0)):
        raise DecodeError(f"{path}: the {TIMESTAMP} column must increase from row to row")
    return values, times


def on_grid(values: np.ndarray, times: np.ndarray | None, rate: float,
            window: tuple[float, float] | None = None) -> np.ndarray:
    """The samples of ``window`` (the whole table without one) at ``rate``: rows as they are
    without timestamps, else the channels interpolated at ``start + k / rate``."""
    if times is None:
        if window is None:
            return values
        return values[int(round(window[0] * rate)):int(round(window[1] * rate))]
    start, stop = (float(times[0]), float(times[-1])) if window is None else window
    n = int(np.floor((stop - start) * rate + 1e-6)) + (1 if window is None else 0)
    grid = start + np.arange(max(n, 0)) / rate
    return np.stack([np.interp(grid, times, values[:, c]) for c in range(values.shape[1])], axis=1
                    ).astype(np.float32)


def write_csv(path: Path, values: np.ndarray, channels: list[str], times: np.ndarray | None = None) -> Path:
    """Write a time series as a CSV with a header (and a ``timestamp`` column when ``times``)."""
    pa = require("pyarrow", "data", "reading CSV and Parquet tables")
    import pyarrow.csv as pcsv

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = ({TIMESTAMP: pa.array(np.asarray(times, np.float64))} if times is not None else {}) | {
        c: pa.array(np.asarray(values[:, i], np.float32)) for i, c in enumerate(channels)}
    pcsv.write_csv(pa.table(cols), str(path))
    return path
