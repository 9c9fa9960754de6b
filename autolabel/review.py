"""The report's review ranges: the frames where a label is in doubt."""
from __future__ import annotations

import numpy as np

from autolabel import geometry
from autolabel.jit import njit
from autolabel.tracking import Fragments, Labelling, medians

# A fragment end breaks its label's rigid distances when its misfit there (mean clipped squared
# z-score, `geometry.misfits`) exceeds the label's median misfit in the capture by this much.
# On the LOSO harsh running captures (5 subjects, 27 wrong samples, mostly ghosts taken on at
# fragment ends or as short fragments), the ends alone: 1.5 flags 0.6 % of frames and holds 14
# wrong samples, 2 flags 0.4 % and holds 11, 3 flags 0.2 % and holds 7; with the short
# fragments, 2 keeps every harsh running and walking capture under 5 % of its frames (1.5: 5.1 % on one).
SPIKE = 2.0
END_FRAMES = 2  # frames judged at either end of a fragment: the tracking takes a ghost on at its first or last
# A sample leaves its label's path where it sits KINK times the label's median distance from the
# midpoint of its neighbours (`_kinks`; at least KINK times the measurement noise: on the captures
# as recorded, with no noise added, the median is 0.1-1 mm), and breaks its rigid distances there
# where its misfit exceeds the label's median by GLITCH: a ghost or a merged point that the tracking
# took on for a frame or two inside a fragment or at a hand-over. On the LOSO harsh running
# captures, with the ends above, KINK 3 and GLITCH 1.5 hold 26 of the 27 wrong samples (the ends
# alone: 24) and flag 1.24 % of frames (1.20 %); KINK 2.5: 1.38 %, KINK 4: 25 wrong samples; GLITCH
# 1: 1.29 %, GLITCH 2: 24. On opencap and walking (truth as audited) they add 0.1 point of flagged
# frames at most; without the noise floor, walking as recorded flagged 8.2 % of its frames (0.4 %).
KINK = 3.0
GLITCH = 1.5
# The first or last frame of a labelled fragment that begins and ends inside the capture (as the
# short ones above), where its label's path kinks SEAM times as much (or the noise), is reviewed
# whatever its distances: the label jumps there, onto another marker's point or a ghost. On the
# LOSO harsh running captures it holds the last wrong sample (a ghost beside CLAV, 10 mm off its
# path, that keeps its distances): 27 of 27, 1.59 % of frames flagged (1.24 %), the worst capture
# 4.4 % (4.2 %); SEAM 3: 3.1 % (5.5 %), SEAM 5: 26 of 27. On opencap (audited): 57 wrong samples
# more, 3.6 % of frames flagged (3.1 %); walking: the same. Judging the inner ends of fragments
# cut by the capture's first or last frame as well flags walking's subjects 0.9-3.6 % (0-2.1 %).
SEAM = 4.0
# A ghost that the tracking took on some frames before a fragment's end may keep the label's
# distances at first (10 mm off) and break them only as it drifts away: from a broken end, the
# review goes back to where the label's path last kinked (KINK) within TAKEN_ON frames. On the
# LOSO harsh running captures: review recall 81.2 -> 100 % (running subject03's LTH2 in Run_5,
# 3 frames), frames flagged on subject03 1.9 -> 2.1 %, no other subject's flags changed.
TAKEN_ON = 10  # frames


def doubtful(fragments: Fragments, decided: Labelling, labelling: Labelling, tracks: np.ndarray,
             learned: geometry.Geometry, short: float, level: float, noise: float) -> np.ndarray:
    """Frames `[F]` to review: labels `decided` with less confidence than `level` (given or
    left out), labelled fragments shorter than `short` frames (ghosts and pieces of tracks,
    labelled after the network's sure fragments; not those cut by the capture's first or last
    frame, whose length says nothing), the fragment ends and the samples off their label's path
    that break its rigid distances in the labelled trajectories `tracks` `[F, M, 3]`, and the
    ends of those fragments where the path jumps;
    `noise` (mm), the measurement noise, is the least kink a path is judged to have."""
    span = fragments.spans
    inside = (span[:, 0] > 0) & (span[:, 1] < len(tracks) - 1)
    brief = inside & (span[:, 1] - span[:, 0] + 1 < short) & (labelling.labels >= 0)
    reference = geometry.calibrate(learned, tracks)
    sample = np.arange(0, len(tracks), max(1, len(tracks) // geometry.CALIBRATION_FRAMES))
    n_markers = tracks.shape[1]
    usual = medians(geometry.misfits(reference, tracks, np.repeat(sample, n_markers),
                                     np.tile(np.arange(n_markers), len(sample))).reshape(-1, n_markers), skip_nan=True)
    kinks, usual_kink, kinked = _path_kinks(tracks, sample, noise)
    return (_held_by(fragments, (decided.labels >= 0) & (decided.confidence < level)) | _held_by(fragments, brief)
            | _broken_ends(fragments, labelling, tracks, reference, usual, kinked)
            | _glitches(fragments, labelling, inside, tracks, reference, usual, kinks, usual_kink, kinked))


def _held_by(fragments: Fragments, chosen: np.ndarray) -> np.ndarray:
    """Frames `[F]` holding a point of one of the `chosen` fragments `[fragments]`."""
    ids = fragments.ids
    return np.where(ids >= 0, chosen[np.maximum(ids, 0)], False).any(axis=1)


def _broken_ends(fragments: Fragments, labelling: Labelling, tracks: np.ndarray, reference: geometry.Reference,
                 usual: np.ndarray, kinked: np.ndarray) -> np.ndarray:
    """Frames `[F]` where a labelled fragment, in its first or last END_FRAMES frames, keeps its
    label's distances calibrated on this capture (`geometry.calibrate`) SPIKE worse than the
    label usually does in it (its median misfit `usual` `[M]`), and from such an end to the
    nearest frame within TAKEN_ON where its label's path kinks (`kinked` `[F, M]`)."""
    labelled = np.flatnonzero(labelling.labels >= 0)
    first, last = fragments.spans[labelled, 0], fragments.spans[labelled, 1]
    frames = np.concatenate([np.minimum(first + k, last) for k in range(END_FRAMES)]
                            + [np.maximum(last - k, first) for k in range(END_FRAMES)])
    markers = np.tile(labelling.labels[labelled], 2 * END_FRAMES)
    excess = geometry.misfits(reference, tracks, frames, markers) - usual[markers]
    out = np.zeros(len(tracks), dtype=bool)
    broken = excess > SPIKE
    out[frames[broken]] = True
    step = np.repeat([1, -1], END_FRAMES * len(labelled))  # inwards: on from a first end, back from a last one
    bound = np.concatenate([np.tile(last, END_FRAMES), np.tile(first, END_FRAMES)])
    for frame, marker, inwards, stop in zip(frames[broken], markers[broken], step[broken], bound[broken]):
        end = min(frame + TAKEN_ON, stop) if inwards > 0 else max(frame - TAKEN_ON, stop)
        reach = np.arange(frame, end + inwards, inwards)
        kink = np.flatnonzero(kinked[reach[1:], marker])  # the end's own kink: where the label goes on, or stops
        if len(kink):
            out[reach[: kink[0] + 2]] = True
    return out


def _glitches(fragments: Fragments, labelling: Labelling, inside: np.ndarray, tracks: np.ndarray,
              reference: geometry.Reference, usual: np.ndarray, kinks: np.ndarray, usual_kink: np.ndarray,
              kinked: np.ndarray) -> np.ndarray:
    """Frames `[F]` holding a sample off its label's path (`kinked` `[F, M]`: its `kinks` over
    KINK² times the label's `usual_kink`) that keeps the label's calibrated distances GLITCH worse
    than usual, or the first or last frame of a labelled fragment `inside` the capture
    `[fragments]` where the path kinks SEAM times as much."""
    frames, markers = np.nonzero(kinked)
    excess = geometry.misfits(reference, tracks, frames, markers) - usual[markers]
    judged = np.flatnonzero(inside & (labelling.labels >= 0))
    ends, labels = fragments.spans[judged].T.ravel(), np.tile(labelling.labels[judged], 2)
    with np.errstate(invalid="ignore"):
        jumps = kinks[ends, labels] > SEAM**2 * usual_kink[labels]
    out = np.zeros(len(tracks), dtype=bool)
    out[frames[excess > GLITCH]] = True
    out[ends[jumps]] = True
    return out


def _path_kinks(tracks: np.ndarray, sample: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_kinks` `[F, M]` of the trajectories `tracks` `[F, M, 3]`; each label's usual kink `[M]`, its
    median over the `sample` frames, or the measurement `noise` (mm) squared where that is more;
    and where the path kinks KINK times as much `[F, M]`."""
    kinks, midpoint = _kinks(tracks)
    usual_kink = np.maximum(medians(midpoint[sample], skip_nan=True), noise**2)  # NaN: a label with no midpoint
    with np.errstate(invalid="ignore"):  # NaN: no sample
        return kinks, usual_kink, kinks > KINK**2 * usual_kink


def _kinks(tracks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances `[F, M]` of every sample of the trajectories `tracks` `[F, M, 3]` from
    the midpoint of its neighbours, or where one is missing, from the line through the two after
    it (else the two before; NaN where neither pair is there); and the squared distances from the
    midpoint alone."""
    return _kinks_compiled(np.ascontiguousarray(tracks, dtype=np.float64))


@njit(cache=True)
def _kinks_compiled(tracks):  # pragma: no cover - compiled
    n_frames, n_markers = tracks.shape[0], tracks.shape[1]
    kinks = np.full((n_frames, n_markers), np.nan)
    midpoint = np.full((n_frames, n_markers), np.nan)
    seen = ~np.isnan(tracks[:, :, 0])
    for t in range(n_frames):
        for m in range(n_markers):
            if not seen[t, m]:
                continue
            middle = t >= 1 and t + 1 < n_frames and seen[t - 1, m] and seen[t + 1, m]
            if middle:
                near, far = t + 1, t - 1
            elif t + 2 < n_frames and seen[t + 1, m] and seen[t + 2, m]:
                near, far = t + 1, t + 2
            elif t >= 2 and seen[t - 1, m] and seen[t - 2, m]:
                near, far = t - 1, t - 2
            else:
                continue
            square = 0.0
            for k in range(3):
                if middle:  # off the midpoint of the two neighbours
                    off = tracks[t, m, k] - (tracks[near, m, k] + tracks[far, m, k]) / 2
                else:  # off the line through the two on one side
                    off = tracks[t, m, k] - 2 * tracks[near, m, k] + tracks[far, m, k]
                square += off * off
            kinks[t, m] = square
            if middle:
                midpoint[t, m] = square
    return kinks, midpoint
