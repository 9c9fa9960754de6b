"""Corrections of a labelled capture: typed edits applied to `Labeller.label`'s trial and report.

A labelled trial holds the marker set's labels in order, then the unlabelled points `*0`, `*1`,
...; the report says which samples were filled and how (`markers[label].gaps_filled`) and which
fragments carry each label. `correct` applies a list of edits, whole or not at all, and rebuilds
both. Frames are 0-based indices into the capture; ranges are `[start, stop)`.
"""
from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from autolabel import fill
from autolabel.intervals import runs
from autolabel.report import FragmentReport, MarkerReport, Report
from autolabel.trial import Trial, TrialError

METHODS = ("spline", "regression", "rigid")
"""Fill methods; a filled sample keeps the one that computed it."""
EDITED = 1.0
"""The confidence of a fragment a person labelled."""
UNLABELLED = "*"
"""The prefix of an unlabelled point's name."""
_FORBID = {"extra": "forbid"}  # pydantic reads these dataclasses: an unknown field is an error


@dataclass(frozen=True, kw_only=True)
class Swap:
    """Exchange two labels over the frames `[start, stop)`."""

    __pydantic_config__ = _FORBID
    op: Literal["swap"] = "swap"
    labels: tuple[str, str]
    start: int
    stop: int


@dataclass(frozen=True, kw_only=True)
class Assign:
    """Give `point` (`*N`, or a label) the label `label` over `[start, stop)`, or over the whole
    life of the point when neither is given. The label's own measured samples at those frames
    become a new unlabelled point."""

    __pydantic_config__ = _FORBID
    op: Literal["assign"] = "assign"
    point: str
    label: str
    start: int | None = None
    stop: int | None = None


@dataclass(frozen=True, kw_only=True)
class Unlabel:
    """Turn a label's measured samples over `[start, stop)` into a new unlabelled point; its
    filled samples there are dropped (a fill is not a point)."""

    __pydantic_config__ = _FORBID
    op: Literal["unlabel"] = "unlabel"
    label: str
    start: int
    stop: int


@dataclass(frozen=True, kw_only=True)
class RemoveFill:
    """Remove a label's filled samples over `[start, stop)`."""

    __pydantic_config__ = _FORBID
    op: Literal["remove-fill"] = "remove-fill"
    label: str
    start: int
    stop: int


@dataclass(frozen=True, kw_only=True)
class Fill:
    """Fill every gap of a label that lies in `[start, stop)` with `method` (`autolabel.fill`'s)."""

    __pydantic_config__ = _FORBID
    op: Literal["fill"] = "fill"
    label: str
    start: int
    stop: int
    method: Literal["spline", "regression", "rigid"]


Edit = Swap | Assign | Unlabel | RemoveFill | Fill


class EditError(ValueError):
    """An edit that cannot be applied: `index` in the list, and what is wrong."""

    def __init__(self, index: int, edit: Edit, message: str):
        super().__init__(f"edit {index} ({edit.op}): {message}")
        self.index, self.op, self.message = index, edit.op, message


class _Labelled:
    """A labelled capture taken apart for editing: per point (column) its positions, the fill
    method of each sample (0: measured or none, else 1 + its index in METHODS) and the fragment
    each measured sample belongs to (-1: none), with every fragment's confidence."""

    def __init__(self, trial: Trial, report: Report, markers: list[str]):
        if trial.labels[: len(markers)] != markers:
            raise TrialError(f"{trial.name}: its first points are not the marker set's labels")
        self.markers, self.names = markers, list(trial.labels)
        self.points = np.array(trial.points, dtype=np.float64)
        frames = len(self.points)
        self.method = np.zeros((frames, len(self.names)), np.int8)
        self.fragment = np.full((frames, len(self.names)), -1, np.int64)
        self.confidence: list[float] = []
        column = {name: i for i, name in enumerate(markers)}
        for name, marker in report["markers"].items():
            for start, stop, method in marker["gaps_filled"]:
                self.method[start:stop, column[name]] = 1 + METHODS.index(method)
        for part in report["fragments"]:
            self._new_fragment(part["start"], part["stop"], column[part["label"]], part["confidence"])
        present = self.present()
        for m in range(len(self.names)):  # unlabelled points, and any sample no fragment names
            unnamed = present[:, m] & (self.method[:, m] == 0) & (self.fragment[:, m] < 0)
            for start, stop in zip(*runs(unnamed)):
                self._new_fragment(start, stop, m, EDITED)

    def present(self) -> np.ndarray:
        return ~np.isnan(self.points[..., 0])

    def _new_fragment(self, start: int, stop: int, m: int, confidence: float) -> None:
        """Make the measured samples of point `m` in frames `[start, stop)` one new fragment."""
        measured = ~np.isnan(self.points[start:stop, m, 0]) & (self.method[start:stop, m] == 0)
        self.fragment[start:stop, m][measured] = len(self.confidence)
        self.confidence.append(confidence)

    def _new_point(self) -> int:
        numbers = [int(n[1:]) for n in self.names if n.startswith(UNLABELLED) and n[1:].isdigit()]
        self.names.append(f"{UNLABELLED}{max(numbers, default=-1) + 1}")
        frames = len(self.points)
        self.points = np.concatenate([self.points, np.full((frames, 1, 3), np.nan)], axis=1)
        self.method = np.concatenate([self.method, np.zeros((frames, 1), np.int8)], axis=1)
        self.fragment = np.concatenate([self.fragment, np.full((frames, 1), -1)], axis=1)
        return len(self.names) - 1

    def exchange(self, frames: np.ndarray, a: int, b: int) -> None:
        """Exchange the samples of points `a` and `b` at `frames` (mask); what moves becomes
        fragments labelled by hand."""
        for values in (self.points, self.method):
            values[frames, a], values[frames, b] = values[frames, b], values[frames, a].copy()
        for m in (a, b):
            self.fragment[frames, m] = -1
            for start, stop in zip(*runs(frames)):
                self._new_fragment(start, stop, m, EDITED)

    def unlabel(self, frames: np.ndarray, m: int) -> None:
        """Make the measured samples of label `m` at `frames` a new unlabelled point; drop its
        filled samples there."""
        self.clear(frames & (self.method[:, m] > 0), m)
        measured = frames & self.present()[:, m]
        if measured.any():
            self.exchange(measured, m, self._new_point())

    def clear(self, frames: np.ndarray, m: int) -> None:
        self.points[frames, m] = np.nan
        self.method[frames, m] = 0
        self.fragment[frames, m] = -1

    def result(self, trial: Trial, report: Report) -> tuple[Trial, Report]:
        """The labelled trial (unlabelled points left empty dropped) and its rebuilt report."""
        present = self.present()
        keep = [m for m, name in enumerate(self.names) if m < len(self.markers) or present[:, m].any()]
        out = Trial([self.names[m] for m in keep], self.points[:, keep], trial.rate, trial.first_frame,
                    trial.vertical, trial.name, trial.subject, self.method[:, keep] > 0, trial.source)
        markers, fragments = {}, []
        for m, name in enumerate(self.markers):
            method = self.method[:, m]
            filled = [(int(a), int(b), METHODS[method[a] - 1]) for code in np.unique(method[method > 0])
                      for a, b in zip(*runs(method == code))]
            markers[name] = MarkerReport(labelled=round(float((present[:, m] & (method == 0)).mean()), 6),
                                         gaps_filled=sorted(filled),
                                         gaps_left=[(int(a), int(b)) for a, b in fill.gaps(present[:, m])])
            for a, b, f in _fragment_runs(self.fragment[:, m]):
                fragments.append(FragmentReport(label=name, start=a, stop=b,
                                                confidence=round(float(self.confidence[f]), 3)))
        unlabelled = sum(len(_fragment_runs(self.fragment[:, m])) for m in keep[len(self.markers):])
        rebuilt = copy.deepcopy(report)
        rebuilt.update(markers=markers, unlabelled_fragments=unlabelled,
                       fragments=sorted(fragments, key=lambda part: (part["start"], part["label"])))
        return out, rebuilt


def _fragment_runs(fragment: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs `(start, stop, fragment)` of one fragment in a column of fragment ids (-1: none)."""
    edges = np.flatnonzero(np.diff(fragment)) + 1
    bounds = np.concatenate([[0], edges, [len(fragment)]])
    return [(int(a), int(b), int(fragment[a])) for a, b in zip(bounds[:-1], bounds[1:]) if fragment[a] >= 0]


def correct(trial: Trial, report: Report, markers: list[str], edits: Sequence[Edit]) -> tuple[Trial, Report]:
    """Apply `edits`, in order, to a labelled trial and its report (`Labeller.label`'s, or a
    correction's) of the marker set `markers`; returns the corrected trial and report.

    Each edit sees the result of the ones before it. An edit that cannot apply raises
    `EditError` naming it, and then nothing is applied. Moved samples form new fragments of
    confidence `EDITED`.
    """
    state = _Labelled(trial, report, markers)
    for index, edit in enumerate(edits):
        _apply(state, edit, _Checks(state, index, edit))
    return state.result(trial, report)


class _Checks:
    """Checks of one edit's labels, points and frames: each raises EditError naming the edit."""

    def __init__(self, state: _Labelled, index: int, edit: Edit):
        self.state, self.index, self.edit = state, index, edit

    def fail(self, message: str) -> EditError:
        return EditError(self.index, self.edit, message)

    def label(self, label: str) -> int:
        """The column of a label of the marker set."""
        if label not in self.state.markers:
            raise self.fail(f"label {label!r} is not in the marker set")
        return self.state.markers.index(label)

    def point(self, name: str) -> int:
        """The column of a label or of an unlabelled point of the capture that has samples."""
        if name not in self.state.names:
            raise self.fail(f"point {name!r} does not exist in this revision")
        if not self.state.present()[:, self.state.names.index(name)].any():
            raise self.fail(f"point {name!r} has no samples")
        return self.state.names.index(name)

    def frames(self, start: int, stop: int) -> np.ndarray:
        """The mask of `[start, stop)`, which must lie in the capture."""
        frames = len(self.state.points)
        if not 0 <= start < stop <= frames:
            raise self.fail(f"frames [{start}, {stop}) are not a range within the capture's "
                            f"frames [0, {frames})")
        mask = np.zeros(frames, bool)
        mask[start:stop] = True
        return mask


def _apply(state: _Labelled, edit: Edit, check: _Checks) -> None:
    present = state.present()
    if isinstance(edit, Swap):
        a, b = (check.label(label) for label in edit.labels)
        frames = check.frames(edit.start, edit.stop)
        if a == b:
            raise check.fail(f"swaps {edit.labels[0]!r} with itself")
        if not (frames[:, None] & present[:, [a, b]]).any():
            raise check.fail(f"neither {edit.labels[0]!r} nor {edit.labels[1]!r} has samples in "
                             f"frames [{edit.start}, {edit.stop})")
        state.exchange(frames, a, b)
    elif isinstance(edit, Assign):
        source, target = check.point(edit.point), check.label(edit.label)
        if source == target:
            raise check.fail(f"assigns {edit.point!r} to itself")
        if (edit.start is None) != (edit.stop is None):
            raise check.fail("give both start and stop, or neither (the point's whole life)")
        seen = np.flatnonzero(present[:, source])
        start, stop = (edit.start, edit.stop) if edit.start is not None else (seen[0], seen[-1] + 1)
        frames = check.frames(start, stop) & present[:, source]
        if not frames.any():
            raise check.fail(f"point {edit.point!r} has no samples in frames [{start}, {stop})")
        if (frames & present[:, target]).any():
            state.unlabel(frames, target)
        state.exchange(frames, source, target)
    elif isinstance(edit, Unlabel):
        m, frames = check.label(edit.label), check.frames(edit.start, edit.stop)
        if not (frames & present[:, m]).any():
            raise check.fail(f"{edit.label!r} has no samples in frames [{edit.start}, {edit.stop})")
        state.unlabel(frames, m)
    elif isinstance(edit, RemoveFill):
        m, frames = check.label(edit.label), check.frames(edit.start, edit.stop)
        filled = frames & (state.method[:, m] > 0)
        if not filled.any():
            raise check.fail(f"{edit.label!r} has no filled samples in frames [{edit.start}, {edit.stop})")
        state.clear(filled, m)
    elif isinstance(edit, Fill):
        _fill(state, edit, check)
    else:  # pragma: no cover - the type admits no other edit
        raise TypeError(f"not an edit: {edit!r}")


def _fill(state: _Labelled, edit: Fill, check: _Checks) -> None:
    """Fill each gap of the label within the edit's range with its method."""
    m, frames = check.label(edit.label), check.frames(edit.start, edit.stop)
    present = state.present()[:, m]
    gaps = [(a, b) for a, b in zip(*runs(~present)) if frames[a:b].any()]
    if not gaps:
        raise check.fail(f"{edit.label!r} has no gap in frames [{edit.start}, {edit.stop})")
    points = state.points[:, : len(state.markers)]
    ranking = fill.rigid_donors(points)
    for a, b in gaps:
        if a < edit.start or b > edit.stop:
            raise check.fail(f"frames [{edit.start}, {edit.stop}) cut the gap [{a}, {b}) of "
                             f"{edit.label!r}: fill the whole gap")
        if a == 0 or b == len(present):
            raise check.fail(f"the gap [{a}, {b}) of {edit.label!r} reaches the capture's "
                             f"{'start' if a == 0 else 'end'}: there is nothing to fill it from")
        if edit.method == "spline":
            values = fill.spline_fill(points[:, m], a, b)
        elif edit.method == "regression":
            values = fill.regressed(points, m, ranking, a, b)
        else:
            values = fill.carried(points, m, ranking, a, b)
        if values is None:
            raise check.fail(f"the {edit.method} fill cannot bridge the gap [{a}, {b}) of "
                             f"{edit.label!r}: too few other markers are seen throughout it")
        state.points[a:b, m] = values
        state.method[a:b, m] = 1 + METHODS.index(edit.method)
