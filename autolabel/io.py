"""Reading and writing trials: C3D (`autolabel.c3dio`) and OpenSim TRC (`autolabel.trc`)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from autolabel.c3dio import c3d_bytes, read_c3d
from autolabel.trc import read_trc, trc_bytes
from autolabel.trial import Limits, Trial, TrialError, check_span


def read_trial(name: str | Path, data: bytes | None = None, *, markers: list[str] | None = None,
               limits: Limits = Limits()) -> Trial:
    """Read a .c3d or .trc trial from the file `name`, or from `data` (then `name` only names it).

    Positions are in mm, NaN where invalid. Without `markers` every marker is returned (C3D model
    outputs left out); with `markers`, exactly those labels in that order. Anything unreadable,
    a capture larger than `limits`, a bad rate or coordinate, or points whose span is implausible
    for a human subject (wrong units) raises TrialError naming the file.
    """
    path, shown = Path(name), str(name)  # errors name the file as given
    suffix = path.suffix.lower()
    if suffix not in (".c3d", ".trc"):
        raise TrialError(f"{shown}: unknown format {path.suffix!r} (expected .c3d or .trc)")
    try:
        if data is None:
            data = path.read_bytes()
        if suffix == ".c3d":
            trial = read_c3d(shown, data, with_outputs=markers is not None, limits=limits)
        else:
            trial = read_trc(shown, data, limits)
    except TrialError:
        raise
    except FileNotFoundError:
        raise TrialError(f"{shown}: no such file") from None
    except Exception as error:  # c3d, struct, numpy and OS errors alike: the file is unusable
        raise TrialError(f"{shown}: unreadable {suffix[1:].upper()} file ({type(error).__name__}: {error})") from error
    limits.check_values(trial)
    if markers is not None:
        trial = dataclasses.replace(trial, labels=list(markers), points=trial.marker_points(markers))
    check_span(trial)
    trial.name = path.name
    return trial


def _check(trial: Trial) -> None:
    frames, n_points = trial.points.shape[:2]
    if trial.points.shape != (frames, len(trial.labels), 3):
        raise TrialError(f"{trial.name}: points of shape {trial.points.shape} for {len(trial.labels)} labels")
    if trial.filled is not None and np.shape(trial.filled) != (frames, n_points):
        raise TrialError(f"{trial.name}: filled of shape {np.shape(trial.filled)} for {frames} frames, {n_points} points")


def trial_bytes(trial: Trial, fmt: str) -> bytes:
    """The trial as a file's bytes: `fmt` "c3d" (float, keeping all else of `trial.source`) or "trc"."""
    _check(trial)
    if fmt == "c3d":
        return c3d_bytes(trial)
    if fmt == "trc":
        return trc_bytes(trial, Path(trial.name or "trial").with_suffix(".trc").name)
    raise ValueError(f"unknown format {fmt!r} (expected 'c3d' or 'trc')")


def write_trial(path: str | Path, trial: Trial) -> None:
    """Write the trial to `path`: TRC for a .trc suffix, C3D otherwise."""
    path = Path(path)
    if path.suffix.lower() == ".trc":
        _check(trial)
        path.write_bytes(trc_bytes(trial, path.name))
    else:
        path.write_bytes(trial_bytes(trial, "c3d"))
