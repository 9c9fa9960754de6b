"""The labelling report: what `Labeller.label` found, as typed JSON-ready structures."""
from __future__ import annotations

from typing_extensions import NotRequired, TypedDict  # pydantic reads these as response models on Python 3.11


class Section(TypedDict):
    """Frames `[start, stop)` between minima of the point count, and the frame that seeded them
    (None: no frame as complete as the network was trained on)."""

    start: int
    stop: int
    seed: int | None


class MarkerReport(TypedDict):
    """Share of frames labelled, gaps filled `(start, stop, method)` and gaps left `(start, stop)`."""

    labelled: float
    gaps_filled: list[tuple[int, int, str]]
    gaps_left: list[tuple[int, int]]


class FragmentReport(TypedDict):
    """One labelled fragment: frames `[start, stop)` and the label's confidence (0-1)."""

    label: str
    start: int
    stop: int
    confidence: float


class Calibration(TypedDict):
    """Which geometry of the subject decided the labels: `static trial` (the session's, named in
    `file`, with the number of tetrahedra and distance orders it calibrated: `checks`) or `own
    frames` (the capture's own confident labels, calibrated while labelling); `note` says why a
    static trial given was not used."""

    source: str
    file: str | None
    checks: int | None
    note: str


class Found(TypedDict):
    """How the labelling found its frame of reference, in words: the vertical axis, the heading,
    the sections and their seed frames. None of them needs a subject who travels."""

    vertical: str
    heading: str
    sections: str
    seeds: str


class Report(TypedDict):
    """The report of one labelling; `doubtful_frames` are the `[start, stop)` ranges to review."""

    file: str
    frames: int
    first_frame: int
    rate: float
    vertical_axis: str
    heading_degrees: float
    point_counts: list[int]
    sections: list[Section]
    markers: dict[str, MarkerReport]
    fragments: list[FragmentReport]
    unlabelled_fragments: int
    doubtful_frames: list[tuple[int, int]]
    calibration: NotRequired[Calibration]  # NotRequired: reports stored before these were added lack them
    found: NotRequired[Found]
