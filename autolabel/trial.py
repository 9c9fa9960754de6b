"""The in-memory trial: what every reader returns and every writer takes.

numpy is imported where it is used: the service's settings take `Limits` from here, and
`autolabel keys list` should not pay for numpy.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


class TrialError(ValueError):
    """A file that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class Limits:
    """The largest capture a reader accepts: its declared size is checked before anything of
    that size is allocated."""

    __pydantic_config__ = {"extra": "forbid"}  # a misspelt limit in the settings is an error, not ignored

    max_frames: int = 1_000_000
    max_points: int = 1_000
    """Points per frame (C3D) or marker labels (TRC)."""
    max_samples: int = 20_000_000
    """Frames × points (about 0.5 GB of positions)."""
    max_rate: float = 100_000.0
    """Frames per second."""
    max_coordinate: float = 1e6
    """Largest magnitude of a coordinate in mm (a kilometre); beyond it, infinity included, a
    value is refused."""

    def check_size(self, name: str, frames: int, points: int) -> None:
        """Raise TrialError if `frames` × `points` (as the file declares them) exceed the limits."""
        if points > self.max_points:
            raise TrialError(f"{name}: {points:,} points per frame, more than the limit of {self.max_points:,}")
        if frames > self.max_frames:
            raise TrialError(f"{name}: {frames:,} frames, more than the limit of {self.max_frames:,}")
        if frames * points > self.max_samples:
            raise TrialError(f"{name}: {frames:,} frames of {points:,} points, more than the limit of "
                             f"{self.max_samples:,} samples")

    def check_values(self, trial: Trial) -> None:
        """Raise TrialError for a rate that is not in (0, max_rate], a coordinate beyond
        max_coordinate, or a first frame a C3D file cannot hold."""
        if not 0 < trial.rate <= self.max_rate:  # False for NaN too
            raise TrialError(f"{trial.name}: rate {trial.rate} Hz (expected more than 0 and at most {self.max_rate:g})")
        if not 0 <= trial.first_frame <= 2**31 - 1 - trial.n_frames:
            raise TrialError(f"{trial.name}: first frame {trial.first_frame} (expected 0 to 2**31 - 1 less the frames)")
        import numpy as np

        flat = trial.points.reshape(-1)  # fmax and fmin skip NaN; all NaN compares False
        if len(flat) and (np.fmax.reduce(flat) > self.max_coordinate or np.fmin.reduce(flat) < -self.max_coordinate):
            frame, point, axis = np.argwhere(np.abs(trial.points) > self.max_coordinate)[0]
            raise TrialError(f"{trial.name}: coordinate {trial.points[frame, point, axis]} of "
                             f"{trial.labels[point]!r} in frame {trial.first_frame + frame} is beyond "
                             f"{self.max_coordinate:g} mm")


# A human subject's markers span about 1-2 m in a frame (the shared data's trials: 0.78-1.9 m,
# c3d-samples included); a unit off by 1000 puts them at 1-2 mm or 1-2 km. Far outside these,
# the units are wrong. The upper bound leaves room for reflections across a large hall.
MIN_SPAN_MM = 30.0
MAX_SPAN_MM = 50_000.0
SPAN_FRAMES = 1000  # frames, evenly spaced, that the span's median is taken over (all in a short trial)


def check_span(trial: Trial) -> None:
    """Raise TrialError where the points' span (the median over frames of two or more valid
    points, SPAN_FRAMES at most, of their widest range along an axis) is implausible for a human
    subject."""
    import numpy as np

    points = trial.points[:: max(1, -(-trial.n_frames // SPAN_FRAMES))]
    points = points[(~np.isnan(points).any(axis=2)).sum(axis=1) >= 2]
    if not len(points):
        return  # nothing to measure
    span = float(np.median((np.fmax.reduce(points, axis=1) - np.fmin.reduce(points, axis=1)).max(axis=1)))
    units = "Units" if trial.name.lower().endswith(".trc") else "POINT:UNITS"
    if span < MIN_SPAN_MM:
        raise TrialError(f"{trial.name}: the points span only {span:.3g} mm: values in metres with the units "
                         f"saying mm? (set {units} to m)")
    if span > MAX_SPAN_MM:
        raise TrialError(f"{trial.name}: the points span {span / 1000:,.0f} m: values in mm with the units "
                         f"saying m? (set {units} to mm)")


@dataclass
class Trial:
    """A capture: point labels, positions in mm (NaN where invalid) and timing.

    `points` is float64 `[frames, points, 3]`. `filled` marks samples that were computed
    (interpolated) rather than measured. `source` keeps the original C3D bytes, so that a
    writer can carry over everything that is not point data (analog channels, parameters).
    """

    labels: list[str]
    points: np.ndarray
    rate: float
    first_frame: int = 1
    vertical: int | None = None
    name: str = ""
    subject: str | None = None
    filled: np.ndarray | None = None
    source: bytes | None = field(default=None, repr=False)
    kind: str | None = None
    """The movement kind, where one was given (else `autolabel.kinds.kind_of` tells it from the name)."""

    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    def marker_points(self, markers: list[str]) -> np.ndarray:
        """Positions `[frames, len(markers), 3]` of the named markers, in that order."""
        index = {label: i for i, label in enumerate(self.labels)}
        missing = [m for m in markers if m not in index]
        if missing:
            raise TrialError(f"{self.name}: lacks markers {', '.join(missing)}")
        return self.points[:, [index[m] for m in markers]]

    def positions(self, markers: list[str]) -> np.ndarray:
        """Positions `[frames, len(markers), 3]` of the named markers, NaN for those it lacks."""
        import numpy as np

        index = {label: i for i, label in enumerate(self.labels)}
        out = np.full((self.n_frames, len(markers), 3), np.nan)
        for j, marker in enumerate(markers):
            if marker in index:
                out[:, j] = self.points[:, index[marker]]
        return out
