"""The report's review ranges: the frames where a label is in doubt."""
from __future__ import annotations

import numpy as np

from autolabel import geometry
from autolabel.tracking import Fragments, Labelling

# A fragment end breaks its label's rigid distances when its misfit there (mean clipped squared
# z-score, `geometry.misfits`) exceeds the label's median misfit in the capture by this much.
# On the LOSO harsh running captures (5 subjects, 27 wrong samples, mostly ghosts taken on at
# fragment ends or as short fragments), the ends alone: 1.5 flags 0.6 % of frames and holds 14
# wrong samples, 2 flags 0.4 % and holds 11, 3 flags 0.2 % and holds 7; with the short
# fragments, 2 keeps every harsh running and walking capture under 5 % of its frames (1.5: 5.1 % on one).
SPIKE = 2.0
END_FRAMES = 2  # frames judged at either end of a fragment: the tracking takes a ghost on at its first or last


def doubtful(fragments: Fragments, decided: Labelling, labelling: Labelling, tracks: np.ndarray,
             learned: geometry.Geometry, short: float, level: float) -> np.ndarray:
    """Frames `[F]` to review: labels `decided` with less confidence than `level` (given or
    left out), labelled fragments shorter than `short` frames (ghosts and pieces of tracks,
    labelled after the network's sure fragments; not those cut by the capture's first or last
    frame, whose length says nothing), and fragment ends that break their label's rigid
    distances in the labelled trajectories `tracks` `[F, M, 3]`."""
    span = fragments.spans
    inside = (span[:, 0] > 0) & (span[:, 1] < len(tracks) - 1)
    brief = inside & (span[:, 1] - span[:, 0] + 1 < short) & (labelling.labels >= 0)
    return (_held_by(fragments, (decided.labels >= 0) & (decided.confidence < level)) | _held_by(fragments, brief)
            | _broken_ends(fragments, labelling, tracks, learned))


def _held_by(fragments: Fragments, chosen: np.ndarray) -> np.ndarray:
    """Frames `[F]` holding a point of one of the `chosen` fragments `[fragments]`."""
    ids = fragments.ids
    return np.where(ids >= 0, chosen[np.maximum(ids, 0)], False).any(axis=1)


def _broken_ends(fragments: Fragments, labelling: Labelling, tracks: np.ndarray,
                 learned: geometry.Geometry) -> np.ndarray:
    """Frames `[F]` where a labelled fragment, in its first or last END_FRAMES frames, keeps its
    label's distances calibrated on this capture (`geometry.calibrate`) SPIKE worse than the
    label usually does in it."""
    labelled = np.flatnonzero(labelling.labels >= 0)
    reference = geometry.calibrate(learned, tracks)
    n_markers = tracks.shape[1]
    sample = np.arange(0, len(tracks), max(1, len(tracks) // geometry.CALIBRATION_FRAMES))
    usual = geometry.nanmedian(geometry.misfits(reference, tracks, np.repeat(sample, n_markers),
                                                np.tile(np.arange(n_markers), len(sample))).reshape(-1, n_markers))
    first, last = fragments.spans[labelled, 0], fragments.spans[labelled, 1]
    frames = np.concatenate([np.minimum(first + k, last) for k in range(END_FRAMES)]
                            + [np.maximum(last - k, first) for k in range(END_FRAMES)])
    markers = np.tile(labelling.labels[labelled], 2 * END_FRAMES)
    excess = geometry.misfits(reference, tracks, frames, markers) - usual[markers]
    out = np.zeros(len(tracks), dtype=bool)
    out[frames[excess > SPIKE]] = True
    return out
