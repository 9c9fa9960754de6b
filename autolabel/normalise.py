"""Body frame: centroid removed, heading removed, scaled into the sensor box (the paper's normalisation)."""
from __future__ import annotations

import numpy as np
from autolabel.jit import njit

from autolabel.trial import TrialError

BODY_MARGIN = 1.25  # the gate around the body, relative to the farthest training marker from the centroid


def detect_vertical(points: np.ndarray) -> int:
    """Index of the vertical axis: the one along which the point cloud is tallest in a frame."""
    points = points[:: max(1, len(points) // 1000)]
    points = points[(~np.isnan(points[..., 0])).sum(axis=1) >= 2]  # frames with a spread
    if not len(points):
        raise TrialError("no frame holds two points: the vertical axis cannot be found")
    centred = points - centroids(points)[:, None]
    spread = np.nanmedian(_spreads(np.ascontiguousarray(centred, dtype=np.float64)), axis=0)
    return int(np.nanargmax(spread))


@njit(cache=True, error_model="numpy")  # a frame without points: NaN, as numpy's
def _spreads(points):  # pragma: no cover - compiled
    """np.nanstd(points, axis=1) `[F, 3]` of frames `[F, N, 3]`, to the bit: as numpy sums over the
    middle axis (slot by slot, an absent point as 0.0), the mean, then the squared deviations."""
    out = np.empty((points.shape[0], 3))
    for t in range(points.shape[0]):
        for k in range(3):
            count, total = 0, 0.0
            for j in range(points.shape[1]):
                count += not np.isnan(points[t, j, k])
            for j in range(points.shape[1]):
                value = points[t, j, k] if not np.isnan(points[t, j, k]) else 0.0
                total = value if j == 0 else total + value
            mean = total / count
            total = 0.0
            for j in range(points.shape[1]):
                deviation = points[t, j, k] - mean if not np.isnan(points[t, j, k]) else 0.0
                total = deviation * deviation if j == 0 else total + deviation * deviation
            out[t, k] = np.sqrt(total / count)
    return out


def body_radius(centred: np.ndarray) -> float:
    """The gate radius (mm) around a subject: `BODY_MARGIN` times its farthest marker from the centroid.

    `centred` is `[F, M, 3]`, marker positions relative to each frame's centroid.
    """
    return BODY_MARGIN * float(np.nanmax(np.linalg.norm(centred, axis=-1)))


def on_body(points: np.ndarray, radius: float) -> np.ndarray:
    """The points `[F, N, 3]` within `radius` of the body's centre, the others NaN.

    The centre is found robustly, so that points far from the subject (stationary reflections,
    a marker left on the floor) move it little: the per-axis median of the frame, then the
    mean of the points within `radius` of it.
    """
    return _on_body(np.ascontiguousarray(points, dtype=np.float64), float(radius))


@njit(cache=True)
def _on_body(points, radius):  # pragma: no cover - compiled
    out = points.copy()
    limit = radius * radius
    for t in range(points.shape[0]):
        valid = np.flatnonzero(~np.isnan(points[t, :, 0]))
        if len(valid) == 0:
            continue
        mean = np.zeros(3)
        for j in valid:
            for k in range(3):
                mean[k] += points[t, j, k]
        mean /= len(valid)
        near = True  # the common frame: every point near the plain centroid, nothing to gate
        for j in valid:
            x, y, z = points[t, j, 0] - mean[0], points[t, j, 1] - mean[1], points[t, j, 2] - mean[2]
            if x**2 + y**2 + z**2 > limit:
                near = False
                break
        if near:
            continue
        centre = np.empty(3)
        for k in range(3):
            centre[k] = np.median(points[t, valid, k])
        for _ in range(2):  # the median, then the mean of the points near it
            total, count = np.zeros(3), 0
            for j in valid:
                d = 0.0
                for k in range(3):
                    d += (points[t, j, k] - centre[k]) ** 2
                if d <= limit:
                    total += points[t, j]
                    count += 1
            if count:
                centre = total / count
        for j in valid:
            d = 0.0
            for k in range(3):
                d += (points[t, j, k] - centre[k]) ** 2
            if d > limit:
                out[t, j] = np.nan
    return out


def centroids(points: np.ndarray) -> np.ndarray:
    """Centroid of the valid points of every frame `[F, 3]`; NaN for an empty frame."""
    return _centroids(np.ascontiguousarray(points, dtype=np.float64))


@njit(cache=True)
def _centroids(points):  # pragma: no cover - compiled
    """The sum of every frame's points, an absent one as 0.0, in slot order (numpy's order for a
    sum over the middle axis), over their count: a tenth of the time of np.where(...).sum(axis=1)."""
    out = np.full((points.shape[0], 3), np.nan)
    for t in range(points.shape[0]):
        total, count = np.zeros(3), 0
        for j in range(points.shape[1]):
            valid = not np.isnan(points[t, j, 0])
            count += valid
            for k in range(3):
                value = points[t, j, k] if valid else 0.0
                total[k] = value if j == 0 else total[k] + value
        if count:
            out[t] = total / count
    return out


def rotation(vertical: int, heading: float) -> np.ndarray:
    """World-to-body rotation `W` (body = world @ W): body axes are forward, left, up.

    `heading` (radians) is the direction of forward in the horizontal plane, counted from
    world axis (vertical+1) % 3 towards (vertical+2) % 3, so that body-frame points turn by
    -heading whichever axis is vertical.
    """
    h1, h2 = (vertical + 1) % 3, (vertical + 2) % 3
    forward = np.zeros(3)
    forward[h1], forward[h2] = np.cos(heading), np.sin(heading)
    up = np.zeros(3)
    up[vertical] = 1.0
    left = np.cross(up, forward)
    return np.stack([forward, left, up], axis=1)


def principal_heading(body_points: np.ndarray) -> float:
    """Angle in the body's horizontal plane of the point cloud's major axis (mod pi)."""
    xy = body_points[..., :2].reshape(-1, 2)
    xy = xy[~np.isnan(xy[:, 0])]
    xy = xy - xy.mean(axis=0)
    values, vectors = np.linalg.eigh(xy.T @ xy)
    major = vectors[:, np.argmax(values)]
    return float(np.arctan2(major[1], major[0]))


def box(body_points: np.ndarray, quantile: float) -> tuple[np.ndarray, np.ndarray]:
    """Robust per-axis extent `(lo, hi)` of body-frame points: the quantile and 1-quantile."""
    flat = body_points.reshape(-1, 3)
    flat = flat[~np.isnan(flat[:, 0])]
    lo, hi = np.quantile(flat, [quantile, 1.0 - quantile], axis=0)
    return lo, np.maximum(hi, lo + 1.0)
