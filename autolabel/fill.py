"""Gap filling of labelled trajectories."""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def gaps(present: np.ndarray) -> list[tuple[int, int]]:
    """Runs of missing samples `[(start, stop), ...]` (stop exclusive) between present ones."""
    edge = np.diff(np.concatenate([[1], present.astype(np.int8), [1]]))
    starts, stops = np.flatnonzero(edge == -1), np.flatnonzero(edge == 1)
    return [(a, b) for a, b in zip(starts, stops) if a > 0 and b < len(present)]


def spline_fill(track: np.ndarray, max_frames: int, context: int = 10) -> tuple[np.ndarray, list[tuple[int, int]], list[tuple[int, int]]]:
    """Fill the gaps of one trajectory `[F, 3]` no longer than `max_frames` with a cubic spline.

    The spline runs through up to `context` samples on each side of the gap; nothing is
    extrapolated before the first or after the last sample. Returns the filled trajectory,
    the gaps filled and the gaps left.
    """
    present = ~np.isnan(track[:, 0])
    filled, left = [], []
    out = track.copy()
    for start, stop in gaps(present):
        if stop - start > max_frames:
            left.append((int(start), int(stop)))
            continue
        before = np.flatnonzero(present[max(0, start - context) : start]) + max(0, start - context)
        after = np.flatnonzero(present[stop : stop + context]) + stop
        known = np.concatenate([before, after])
        if len(known) < 2:
            left.append((int(start), int(stop)))
            continue
        out[start:stop] = CubicSpline(known, track[known], bc_type="natural")(np.arange(start, stop))
        filled.append((int(start), int(stop)))
    return out, filled, left
