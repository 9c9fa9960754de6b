"""Runs of flags and packing of intervals into columns: the two interval helpers every stage shares."""
from __future__ import annotations

import numpy as np


def runs(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and stops (exclusive) of the runs of True in `flags` `[F]`."""
    edge = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)


def pack(starts, stops) -> np.ndarray:
    """A column for every interval `[start, stop)` so that none in one column overlap: in order
    of start, each takes the first column free by then (a new one if none is)."""
    column = np.empty(len(starts), dtype=np.int64)
    free: list[int] = []  # where each column becomes free
    for i in np.argsort(starts, kind="stable"):
        c = next((c for c, at in enumerate(free) if at <= starts[i]), len(free))
        if c == len(free):
            free.append(0)
        free[c] = stops[i]
        column[i] = c
    return column
