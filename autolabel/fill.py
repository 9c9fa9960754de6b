"""Gap filling of labelled trajectories."""
from __future__ import annotations

from typing import Callable

import numpy as np

from autolabel.intervals import runs


SPLINE_SECONDS = 0.05  # gaps up to this long are bridged best by the spline (see score_gap_fill)
DONORS = 8  # donors the regression learns from
RIDGE = 1e-4  # the regression's ridge, relative to the mean variance of its inputs
WINDOW = 300  # frames on each side of a gap that the regression learns from


def spline_frames(rate: float) -> int:
    """The longest gap (frames) that the spline bridges better than the donors at `rate`."""
    return int(round(SPLINE_SECONDS * rate))


def gaps(present: np.ndarray, edges: bool = False) -> list[tuple[int, int]]:
    """Runs of missing samples `[(start, stop), ...]` (stop exclusive) between present ones.

    With `edges`, also the runs before the first and after the last present sample.
    """
    starts, stops = runs(~present)
    return [(a, b) for a, b in zip(starts, stops) if edges or (a > 0 and b < len(present))]


def spline_fill(track: np.ndarray, start: int, stop: int, context: int = 10) -> np.ndarray | None:
    """Positions of one trajectory `[F, 3]` over the gap `[start, stop)` from a cubic spline.

    The spline runs through up to `context` samples on each side; a gap at the start or end
    of the trajectory is never extrapolated (None).
    """
    present = ~np.isnan(track[:, 0])
    before = np.flatnonzero(present[max(0, start - context) : start]) + max(0, start - context)
    after = np.flatnonzero(present[stop : stop + context]) + stop
    if not len(before) or not len(after) or len(before) + len(after) < 2:
        return None
    known = np.concatenate([before, after])
    return natural_spline(known.astype(np.float64), track[known], np.arange(start, stop, dtype=np.float64))


def natural_spline(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The natural cubic spline through `y` `[n, k]` at ascending `x` `[n]` (n >= 2), evaluated at
    `at`: scipy's CubicSpline(x, y, bc_type="natural")(at) to the bit, in its order of operations,
    without the import of scipy.interpolate (0.3 s of every labelling process)."""
    dx = np.diff(x)
    slope = np.diff(y, axis=0) / dx[:, None]
    # the first derivatives solve a tridiagonal system: diagonal, super- and sub-diagonal
    diagonal = [2 * dx[0], *(2 * (dx[:-1] + dx[1:])), 2 * dx[-1]]
    upper, lower = [dx[0], *dx[:-1]], [*dx[1:], dx[-1]]
    rows = np.concatenate([[3 * (y[1] - y[0])], 3 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:]),
                           [3 * (y[-1] - y[-2])]])
    s = _tridiagonal_solve(lower, diagonal, upper, rows)
    t = (s[:-1] + s[1:] - 2 * slope) / dx[:, None]
    coefficients = [t / dx[:, None], (slope - s[:-1]) / dx[:, None] - t, s[:-1], y[:-1]]  # of (at - x)^3 .. ^0
    piece = np.clip(np.searchsorted(x, at, side="right") - 1, 0, len(x) - 2)
    offset = (at - x[piece])[:, None]
    value, power = 0.0, 1.0
    for c in coefficients[::-1]:
        value, power = value + c[piece] * power, power * offset
    return value


def _tridiagonal_solve(lower: list[float], diagonal: list[float], upper: list[float], rows: np.ndarray) -> np.ndarray:
    """The solution `[n, k]` of the tridiagonal system with right-hand sides `rows` `[n, k]`:
    Gaussian elimination with row interchanges where the sub-diagonal is the larger, as LAPACK's
    dgtsv (which scipy's CubicSpline calls) does it."""
    n, d, du, dl, b = len(diagonal), list(diagonal), list(upper), list(lower), rows.copy()
    du2 = [0.0] * n  # the second super-diagonal, filled in by interchanges
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            fact = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact * du[i]
            b[i + 1] = b[i + 1] - fact * b[i]
        else:
            fact, d[i], temp = d[i] / dl[i], dl[i], d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if i < n - 2:
                du2[i] = du[i + 1]
                du[i + 1] = -fact * du2[i]
            du[i] = temp
            b[i], b[i + 1] = b[i + 1], b[i] - fact * b[i + 1]
    b[n - 1] = b[n - 1] / d[n - 1]
    b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - du2[i] * b[i + 2]) / d[i]
    return b


def fill_gaps(points: np.ndarray, max_frames: int, spline_frames: int,
              ranking: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Fill every marker's gaps of at most `max_frames` in `[F, M, 3]`, choosing the method per gap.

    A gap of at most `spline_frames` is bridged by a cubic spline (`spline`); a longer one is
    predicted from the marker's donors seen throughout it (`regression`), else carried by three
    of them (`rigid`), else bridged by the spline. Returns the filled points, the filled mask
    `[F, M]` and, per marker index, the gaps filled `(start, stop, method)` and the gaps left
    `(start, stop)`.
    """
    out = points.copy()
    filled = np.zeros(points.shape[:2], dtype=bool)
    ranking = rigid_donors(points) if ranking is None else ranking
    report = {}
    for m in range(points.shape[1]):
        done, left = [], []
        for start, stop in gaps(~np.isnan(points[:, m, 0])):
            values, method = None, None
            if spline_frames < stop - start <= max_frames:
                values, method = regressed(points, m, ranking, start, stop), "regression"
                if values is None:
                    values, method = carried(points, m, ranking, start, stop), "rigid"
            if values is None and stop - start <= max_frames:
                values, method = spline_fill(points[:, m], start, stop), "spline"
            if values is None:
                left.append((int(start), int(stop)))
                continue
            out[start:stop, m] = values
            filled[start:stop, m] = True
            done.append((int(start), int(stop), method))
        report[m] = {"filled": done, "left": left}
    return out, filled, report


def rigid_predictions(points: np.ndarray, wanted: np.ndarray, ranking: np.ndarray) -> np.ndarray:
    """Where missing markers of `[F, M, 3]` should be, carried by their rigid donors (NaN if unknown).

    Only gaps that touch a `wanted` frame `[F]` are worked out; `ranking` is `rigid_donors`'.
    """
    out = np.full(points.shape, np.nan)
    for m in range(points.shape[1]):
        for start, stop in gaps(~np.isnan(points[:, m, 0]), edges=True):
            if not wanted[start:stop].any():
                continue
            values = carried(points, m, ranking, start, stop)
            if values is not None:
                out[start:stop, m] = values
    return out


def carried(points: np.ndarray, m: int, ranking: np.ndarray, start: int, stop: int) -> np.ndarray | None:
    """Marker `m` over the gap `[start, stop)` carried by three donors seen throughout, or None."""
    donors = donors_for(points, ranking[m], start, stop)
    if len(donors) < 3:
        return None
    first = max(0, start - 1)  # the gap and the frame on each side are all that rigid_fill reads
    near = points[first : stop + 1]
    return rigid_fill(near[:, m], near[:, donors], start - first, stop - first)


def regressed(points: np.ndarray, m: int, ranking: np.ndarray, start: int, stop: int) -> np.ndarray | None:
    """Marker `m` over the gap `[start, stop)` predicted from its best donors seen throughout, or None.

    A ridge regression maps the positions of up to `DONORS` donors to the marker's, all relative
    to the donors' centroid; it learns from the frames within `WINDOW` of the gap where all are
    seen. Its errors in the frames just before and just after the gap are blended across it.
    """
    donors = donors_for(points, ranking[m], start, stop, DONORS)
    if len(donors) < 3 or start < 1 or stop >= len(points):
        return None
    a = max(0, start - WINDOW)
    near = points[a : stop + WINDOW, [*donors, m]]
    centre = near[:, :-1].mean(axis=1)
    rel = (near - centre[:, None]).reshape(len(near), -1)  # donors' coordinates, then the marker's
    train = rel[~np.isnan(rel).any(axis=1)]
    if len(train) < rel.shape[1]:
        return None
    mean = train.mean(axis=0)
    deviation = train - mean
    cov = deviation.T @ deviation
    gram = cov[:-3, :-3]
    gram[np.diag_indices_from(gram)] += RIDGE * np.trace(gram) / len(gram)
    beta = np.linalg.solve(gram, cov[:-3, -3:])
    span = rel[start - 1 - a : stop + 1 - a]  # the gap and the frame on each side
    guess = (span[:, :-3] - mean[:-3]) @ beta + mean[-3:]
    error = span[[0, -1], -3:] - guess[[0, -1]]
    w = ramp(stop - start)
    return guess[1:-1] + (1 - w) * error[0] + w * error[1] + centre[start - a : stop - a]


def ramp(length: int) -> np.ndarray:
    """Weights `[length, 1]` rising linearly across a gap, for blending its two ends."""
    return (np.arange(length) + 1.0)[:, None] / (length + 1)


def rigid_donors(points: np.ndarray, moments: Callable[[np.ndarray], Moments] | None = None) -> np.ndarray:
    """For every marker, the others ranked as donors `[M, M-1]`: steady distance first, then near.

    The score is the spread of the distance plus 2 % of its mean, so that of two nearly
    rigid neighbours the closer one, which carries the marker more faithfully, comes first.
    `moments`, if given, works out `distance_moments` as numpy does here (labelling passes the
    compiled `tracking.distance_moments`; this module loads no numba).
    """
    sample = points[:: max(1, len(points) // 400)]
    together, total, squares = (moments or distance_moments)(sample)
    with np.errstate(invalid="ignore", divide="ignore"):  # pairs never seen together: ranked last
        mean = total / together
        score = np.sqrt(np.maximum(squares / together - mean**2, 0.0)) + 0.02 * mean
    score[together == 0] = np.inf
    np.fill_diagonal(score, np.inf)
    return np.argsort(score, axis=1)[:, :-1]


Moments = tuple[np.ndarray, np.ndarray, np.ndarray]


def distance_moments(points: np.ndarray) -> Moments:
    """For every two markers of frames `[F, M, 3]`, the frames that see both, and the sum and the
    sum of squares of their distances there `[M, M]`, added frame by frame."""
    d = np.sqrt(squared_distances(points, points))
    seen = ~np.isnan(d)
    d[~seen] = 0.0  # in place (the distances are this function's own): one [F, M, M] array fewer
    return seen.sum(axis=0), d.sum(axis=0), (d**2).sum(axis=0)


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distances `[F, M, N]` between the points `a` `[F, M, 3]` and `b` `[F, N, 3]` of
    every frame (as np.linalg.norm sums them, without its `[F, M, N, 3]` temporary)."""
    return sum((a[:, :, None, k] - b[:, None, :, k]) ** 2 for k in range(3))


def donors_for(points: np.ndarray, ranking: np.ndarray, start: int, stop: int, count: int = 3) -> np.ndarray:
    """The `count` best-ranked donors seen throughout `[start - 1, stop]` (fewer if not enough are)."""
    seen = ~np.isnan(points[max(0, start - 1) : stop + 1, :, 0]).any(axis=0)
    return ranking[seen[ranking]][:count]


def rigid_fill(track: np.ndarray, donors: np.ndarray, start: int, stop: int) -> np.ndarray | None:
    """Positions of one marker over the gap `[start, stop)` carried by its donor markers.

    The donors' rigid motion (Kabsch) from the last frame before the gap, and back from the
    first frame after it, carries the marker; the two are blended across the gap. `track` is
    `[F, 3]`, `donors` `[F, D, 3]`. None when the donors are not seen throughout.
    """
    ends = [t for t in (start - 1, stop) if 0 <= t < len(track) and not np.isnan(track[t, 0])
            and not np.isnan(donors[t]).any()]
    inside = donors[start:stop]
    if not ends or np.isnan(inside).any():
        return None
    estimates = []
    for t in ends:
        ref = donors[t]
        a = ref - ref.mean(axis=0)
        b = inside - inside.mean(axis=1, keepdims=True)
        u, _, vt = np.linalg.svd(np.einsum("di,fdj->fij", a, b))
        sign = np.sign(np.linalg.det(u @ vt))
        vt[:, -1] *= sign[:, None]
        rot = u @ vt  # [L, 3, 3], maps reference offsets to gap frames: x @ rot
        estimates.append((track[t] - ref.mean(axis=0)) @ rot + inside.mean(axis=1))
    if len(estimates) == 1:
        return estimates[0]
    w = ramp(stop - start)
    return (1 - w) * estimates[0] + w * estimates[1]
