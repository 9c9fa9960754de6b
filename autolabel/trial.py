"""The in-memory trial: what every reader returns and every writer takes."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class TrialError(ValueError):
    """A file that cannot be used; the message names the file and the problem."""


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
