"""The subject's rigid geometry: marker pairs that keep their distance decide the network's labels.

Markers of one segment or cluster plate keep their distance in any movement. Training learns
those pairs (`learn`); labelling calibrates them to the subject from its own labelling
(`calibrate`) and re-decides every fragment against them (`decide`): the network proposes, the
geometry disposes.
"""
from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from itertools import combinations, permutations

import numpy as np
from autolabel.jit import njit

from autolabel.tracking import (Fragments, Labelling, block_spans, label_confidence, medians_and_deviations,
                                overlapping_blocks, spans)

RIGID_SPREAD = 8.0  # mm: a pair is rigid when its distance varies at most this much (sd) in the median training trial
MAX_DISTANCE = 500.0  # mm: farther pairs carry too little about one marker's place
PARTNERS = 8  # rigid partners kept per marker, the steadiest first
SAMPLE = 400  # training frames per trial that the pairs are measured on
CLIP = 9.0  # a check's cost is its squared z-score, clipped at 3 sd so that one outlier cannot dominate
MIN_CHECKS = 3  # a fragment is judged on at least this many (frame, partner) distances
FRAMES_JUDGED = 40  # frames, spread over a fragment, on which its distances are measured
CALIBRATION_FRAMES = 500  # frames, spread over a capture, that calibrate its pairs and judge handedness
# A tetrahedron of rigid markers has a handedness when its normalised volume keeps at least HANDED,
# with one sign, in all but HANDED_FRAMES of every training trial's frames (a forearm's elbow and
# wrist markers: 0.11-0.17 in every frame of three opencap subjects, a thin tetrahedron, but never
# turned); a frame judges a tetrahedron's handedness where its volume is at least HANDED.
HANDED = 0.075
HANDED_FRAMES = 0.05
FLIPPED = 0.2  # two labels are swapped when at most this share of their tetrahedra keep their handedness
SWAP_PASSES = 3  # passes of the handedness and order swaps, at most
VOTES = 20  # ... judged on at least this many (frame, tetrahedron) volumes
CANDIDATES = 4  # labels a fragment is judged for: those the network finds nearest
MOVE_FRAMES = 10  # fragments shorter than this are left to the calibrated check (ghosts, mostly)
# An unlabelled fragment beside a label's holder for this share of the holder's frames contests
# the label (`_contest`): ghosts live 0.1-0.5 s, beside fragments that mostly live longer.
PERSISTENT = 0.5
# ... unless the rival's misfit is CLEAR times the holder's. (On the shared trials as recorded:
# RTH2 holding RTH1 2.2 against RTH1's 2.2, R_TAM holding R_FAL 1.7 against R_FAL's 0.5, both
# left out; no true holder that fits lost its label.)
CLEAR = 2.0


@dataclass(frozen=True)
class Geometry:
    """Each marker's rigid partners `[M, K]` (-1: none), their mean distance, its spread between
    training subjects and within a trial (mm); and tetrahedra `[T, 4]` of mutually rigid
    markers with their handedness `[T]` (+1 or -1, see `volumes`), the same in every training
    trial: a cluster plate's front and back; and `orders` `[R, 3]` (a, b, c) of rigid markers,
    a farther from c than b is by at least ORDERED in every training trial: a segment's top and
    bottom marker, which its distances alone cannot tell apart on a new subject."""

    partners: np.ndarray
    distance: np.ndarray
    between: np.ndarray
    within: np.ndarray
    tetrahedra: np.ndarray
    handedness: np.ndarray
    orders: np.ndarray

    @cached_property
    def segment_pairs(self) -> np.ndarray:
        """For each of the `segments`, the pairs `[M, K]` that join two of its markers, as flat
        indices `[S, P]` (-1 past a segment's last; worked out once per model: every labelling asks twice)."""
        pairs = [np.flatnonzero(np.isin(np.arange(len(self.partners)), group)[:, None] & np.isin(self.partners, group))
                 for group in segments(self.partners)]
        out = np.full((len(pairs), max(map(len, pairs), default=0)), -1)
        for row, segment in zip(out, pairs):
            row[: len(segment)] = segment
        return out

    @cached_property
    def exchange_groups(self) -> list[tuple[int, ...]]:
        """The pairs, then the triples, of mutual partners whose labels `_unscramble` exchanges
        (worked out once per model)."""
        rigid = partnered(self.partners)
        mutual = rigid & rigid.T
        pairs = [(a, int(b)) for a in range(len(self.partners)) for b in self.partners[a] if b > a and mutual[a, b]]
        return pairs + [(a, b, int(c)) for a, b in pairs for c in self.partners[a] if c > b and mutual[b, c]]

    def prior(self, scale: float | np.ndarray = 1.0) -> "Reference":
        """Distances as the training subjects have them, times the subject's `scale` (one, or
        one per pair `[M, K]`), with a tolerance for a new subject."""
        return Reference(self.partners, scale * self.distance, self.between + self.within + 3.0)


@dataclass(frozen=True)
class Reference:
    """Expected distance `[M, K]` to each partner and its tolerance (one sd), in mm."""

    partners: np.ndarray
    distance: np.ndarray
    tolerance: np.ndarray


def learn(trials: list[np.ndarray]) -> Geometry:
    """The rigid pairs of labelled trials (each `[F, M, 3]`, the same markers in order)."""
    means, spreads = [], []
    for points in trials:
        sample = points[:: max(1, len(points) // SAMPLE)]
        d = np.linalg.norm(sample[:, :, None] - sample[:, None], axis=-1)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker the trial lacks: all NaN
            means.append(np.nanmean(d, axis=0))
            spreads.append(np.nanstd(d, axis=0))
    means, spreads = np.array(means), np.array(spreads)
    # medians over trials, so that one trial with a labelling error cannot hide a rigid pair
    spread = np.median(np.where(np.isnan(spreads), np.inf, spreads), axis=0)
    mean = np.nanmedian(means, axis=0)
    rigid = (spread <= RIGID_SPREAD) & (mean <= MAX_DISTANCE)
    np.fill_diagonal(rigid, False)
    n = len(mean)
    partners = np.full((n, PARTNERS), -1)
    for m in range(n):
        steady = np.flatnonzero(rigid[m])
        steady = steady[np.argsort(spread[m, steady], kind="stable")][:PARTNERS]
        partners[m, : len(steady)] = steady
    rows = np.arange(n)[:, None]
    take = lambda a: np.where(partners >= 0, a[rows, np.maximum(partners, 0)], np.nan)  # noqa: E731
    between = np.nanstd(means, axis=0) if len(means) > 1 else np.zeros_like(mean)
    within = np.sqrt(np.nanmean(spreads**2, axis=0))
    tetrahedra, handedness = _handed(trials, partners, rigid)
    return Geometry(partners, take(mean), np.maximum(take(between), 5.0), np.maximum(take(within), 1.0),
                    tetrahedra, handedness, _ordered(means, rigid))


ORDERED = 20.0  # mm: a's distance to c exceeds b's by at least this in every training trial's mean


def _ordered(means: np.ndarray, rigid: np.ndarray) -> np.ndarray:
    """Triples (a, b, c) of mutually rigid markers where a lies farther from c than b does by
    ORDERED or more in every training trial (`means` `[trials, M, M]`, two trials at least)."""
    if len(means) < 2:
        return np.zeros((0, 3), dtype=np.int64)
    least = np.full((means.shape[1],) * 3, np.inf)  # [a, b, c]: the least of d(a, c) - d(b, c) over the trials
    for mean in means:  # trial by trial: [M, M, M] at a time, whatever the number of trials
        least = np.minimum(least, mean[:, None, :] - mean[None, :, :])  # NaN (a marker a trial lacks) stays
    a, b, c = np.nonzero((least >= ORDERED) & rigid[:, :, None] & rigid[:, None, :] & rigid[None, :, :])
    return np.stack([a, b, c], axis=1).astype(np.int64)


def shape_misfit(geometry: Geometry, tracks: np.ndarray) -> float:
    """How badly labelled trajectories `[F, M, 3]` break the training subjects' rigid distances,
    scaled to this subject's size: the mean clipped squared z-score over every pair and frame."""
    fit = _prior_misfits(geometry, tracks)
    return CLIP if fit is None else float(np.nanmean(fit[0]))


def _prior_misfits(geometry: Geometry, tracks: np.ndarray) -> tuple[np.ndarray, Reference] | None:
    """Clipped squared z-scores `[F, M, K]` of labelled trajectories' distances to each marker's
    partners, against the training subjects' distances scaled to this subject, and those
    distances (None: no pair is measured)."""
    d = partner_distances(geometry.partners, tracks)
    if np.isnan(d).all():
        return None
    prior = geometry.prior(float(np.nanmedian(d / geometry.distance)))
    return np.minimum(((d - prior.distance) / prior.tolerance) ** 2, CLIP), prior


def partner_distances(partners: np.ndarray, tracks: np.ndarray) -> np.ndarray:
    """Distances `[F, M, K]` from every marker of trajectories `[F, M, 3]` to its partners `[M, K]`
    (NaN: no partner), their squares summed per coordinate in the order numpy's sum over the
    last axis adds them."""
    return _partner_distances(np.asarray(partners, dtype=np.int64), np.ascontiguousarray(tracks, dtype=np.float64))


@njit(cache=True)
def _partner_distances(partners, tracks):  # pragma: no cover - compiled
    out = np.full((tracks.shape[0], len(partners), partners.shape[1]), np.nan)
    for f in range(tracks.shape[0]):
        for m in range(len(partners)):
            for k in range(partners.shape[1]):
                b = partners[m, k]
                if b >= 0:
                    x, y, z = (tracks[f, m, 0] - tracks[f, b, 0], tracks[f, m, 1] - tracks[f, b, 1],
                               tracks[f, m, 2] - tracks[f, b, 2])
                    out[f, m, k] = np.sqrt((x * x + y * y) + z * z)
    return out


def volumes(points: np.ndarray, tetrahedra: np.ndarray) -> np.ndarray:
    """Normalised signed volumes `[F, T]` of tetrahedra `[T, 4]` (a, b, c, d) in `[F, M, 3]`:
    det(b - a, c - a, d - a) / (|b - a| |c - a| |d - a|), in [-1, 1]; NaN where one is missing."""
    return _volumes(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(tetrahedra, dtype=np.int64))


@njit(cache=True, error_model="numpy")
def _volumes(points, tetrahedra):  # pragma: no cover - compiled
    """`volumes`, one tetrahedron at a time, with numpy's products and sums in numpy's order
    (np.cross, einsum, np.linalg.norm), so that the values are the same to the bit."""
    out = np.empty((points.shape[0], len(tetrahedra)))
    e = np.empty((3, 3))  # the edges b - a, c - a, d - a
    for f in range(points.shape[0]):
        for t in range(len(tetrahedra)):
            for i in range(3):
                for k in range(3):
                    e[i, k] = points[f, tetrahedra[t, i + 1], k] - points[f, tetrahedra[t, 0], k]
            x = e[0, 1] * e[1, 2] - e[0, 2] * e[1, 1]
            y = e[0, 2] * e[1, 0] - e[0, 0] * e[1, 2]
            z = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
            det = 0.0 + ((x * e[2, 0] + z * e[2, 2]) + y * e[2, 1])  # einsum's order: two lanes, then their sum
            norms = 1.0
            for i in range(3):
                norms = norms * np.sqrt(e[i, 0] * e[i, 0] + e[i, 1] * e[i, 1] + e[i, 2] * e[i, 2])
            out[f, t] = det / norms
    return out


def _handed(trials: list[np.ndarray], partners: np.ndarray, rigid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedra of a marker and three of its partners, all mutually rigid, whose handedness is
    clear (`HANDED`, `HANDED_FRAMES`) and the same in every training trial that has them (two at least)."""
    found = set()
    for m, row in enumerate(partners):
        for b, c, d in combinations(row[row >= 0], 3):
            if rigid[b, c] and rigid[b, d] and rigid[c, d]:
                found.add(tuple(sorted((m, int(b), int(c), int(d)))))
    tetrahedra = np.array(sorted(found), dtype=np.int64).reshape(-1, 4)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # tetrahedra a trial lacks a marker of: all NaN
        sampled = [volumes(points[:: max(1, len(points) // SAMPLE)], tetrahedra) for points in trials]
        trial_volumes = np.array([np.nanmedian(v, axis=0) for v in sampled]).reshape(len(trials), len(tetrahedra))
        least = np.array([np.nanquantile(v * np.sign(median), HANDED_FRAMES, axis=0)
                          for v, median in zip(sampled, trial_volumes)]).reshape(len(trials), len(tetrahedra))
    seen = ~np.isnan(trial_volumes)
    sign = np.sign(np.nan_to_num(trial_volumes))
    clear = np.where(seen, np.nan_to_num(least) >= HANDED, True).all(axis=0)
    agreed = (np.abs(np.where(seen, sign, 0).sum(axis=0)) == seen.sum(axis=0)) & (seen.sum(axis=0) >= 2)
    keep = clear & agreed
    return tetrahedra[keep], np.where(seen, sign, 0).sum(axis=0)[keep].clip(-1, 1).astype(np.int64)


@dataclass(frozen=True)
class Calibration:
    """The subject's own geometry, measured on one of its labelled trials (the session's static
    trial): tetrahedra `[T, 4]` of rigid markers with the handedness `[T]` they have on this
    subject, whose plates may sit turned from the training subjects', and the training `orders`
    that hold on this subject. Its distances are not taken: a static pose's forearm distances,
    off in movement, took a running forearm's radius label to its ulna (running subjects 03 and
    04: 99.9 and 99.5 % right with them, 99.99 and 99.94 % as without the static trial)."""

    tetrahedra: np.ndarray
    handedness: np.ndarray
    orders: np.ndarray


STATIC_MISFIT = 2.5  # a static trial whose labelling breaks the training distances more (`shape_misfit`) calibrates nothing
# (on five running static trials: 1.2-2.3 as truly labelled, 3.3-5.4 as labelled by models that had never seen the pose)
# A static pose is one pose: flat tetrahedra turn in it. So a static trial calibrates the
# tetrahedra whose handedness is at least STATIC_HANDED, of markers that fit the training
# distances (`_fits_prior`), and keeps the training's that it does not turn.
STATIC_HANDED = 0.3


def calibration(geometry: Geometry, tracks: np.ndarray) -> Calibration | None:
    """The subject's `Calibration` from its labelled trajectories `[F, M, 3]`: every
    tetrahedron of mutual partners whose handedness is clear in this trial (and the training's
    that it does not turn), and the training orders that hold in it by ORDERED / 2 or more. None
    when the labelling itself breaks the training subjects' distances (`STATIC_MISFIT`): a
    calibration from wrong labels would spread them."""
    if shape_misfit(geometry, tracks) > STATIC_MISFIT:
        return None
    partners = geometry.partners
    fits = _fits_prior(geometry, tracks)
    rigid = partnered(partners)
    mutual = rigid & rigid.T
    sample = _sampled(tracks)
    found = {tuple(sorted((m, int(b), int(c), int(d))))
             for m, row in enumerate(partners) for b, c, d in combinations(row[row >= 0], 3)
             if mutual[b, c] and mutual[b, d] and mutual[c, d]}
    tetrahedra = np.array(sorted(found), dtype=np.int64).reshape(-1, 4)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # tetrahedra and orders never seen whole: all NaN
        median = np.nanmedian(volumes(sample, tetrahedra), axis=0)
        held = np.nanmedian(_order_gaps(sample, geometry.orders), axis=0)
        turned = np.nanmedian(volumes(sample, geometry.tetrahedra), axis=0) * geometry.handedness < 0
    clear = (np.abs(np.nan_to_num(median)) >= STATIC_HANDED) & fits[tetrahedra].all(axis=1)
    # and the training's tetrahedra that this trial does not turn (too flat here to count on their own)
    kept = ~np.isin(_keys(geometry.tetrahedra), _keys(tetrahedra[clear])) & ~turned
    return Calibration(np.concatenate([tetrahedra[clear], geometry.tetrahedra[kept]]),
                       np.concatenate([np.sign(median[clear]).astype(np.int64), geometry.handedness[kept]]),
                       geometry.orders[held >= ORDERED / 2])


def _keys(tetrahedra: np.ndarray) -> np.ndarray:
    """One integer per tetrahedron `[T, 4]` (sorted marker indices), to compare sets of them."""
    return (tetrahedra.astype(np.int64) * np.array([1 << 48, 1 << 32, 1 << 16, 1])).sum(axis=1)


def partnered(partners: np.ndarray) -> np.ndarray:
    """`[M, M]`: whether marker m has marker b among its `partners` `[M, K]`."""
    out = np.zeros((len(partners),) * 2, dtype=bool)
    rows = np.repeat(np.arange(len(partners)), partners.shape[1])
    out[rows[partners.ravel() >= 0], partners.ravel()[partners.ravel() >= 0]] = True
    return out


def _fits_prior(geometry: Geometry, tracks: np.ndarray) -> np.ndarray:
    """Which markers `[M]` of labelled trajectories keep the training subjects' distances (scaled
    to this subject) to their partners: median clipped squared z-score at most GOOD. A marker
    labelled wrong in a static trial breaks them, and calibrates nothing."""
    fit = _prior_misfits(geometry, _sampled(tracks))
    if fit is None:
        return np.zeros(len(geometry.partners), dtype=bool)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # markers never seen: all NaN
        return np.nanmedian(fit[0], axis=(0, 2)) <= GOOD


def calibrate(geometry: Geometry, tracks: np.ndarray) -> Reference:
    """The pairs' distances in this subject, from its labelled trajectories `[F, M, 3]`.

    A pair is calibrated when it is about as steady as in training and within the training
    subjects' range; the others are not judged on (NaN).
    """
    return _calibrated(geometry, tracks)[0]


def _calibrated(geometry: Geometry, tracks: np.ndarray) -> tuple[Reference, np.ndarray]:
    """`calibrate`'s pairs, and the median distance `[M, K]` of every pair, calibrated or not."""
    d = partner_distances(geometry.partners, _sampled(tracks))
    enough = (~np.isnan(d)).sum(axis=0) >= 20
    pairs = geometry.partners >= 0  # the others' distances are all NaN, and so their medians
    median, spread = np.full(pairs.shape, np.nan), np.full(pairs.shape, np.nan)
    median[pairs], deviation = medians_and_deviations(d[:, pairs])  # NaN: a pair never seen together
    spread[pairs] = 1.4826 * deviation
    steady = spread <= 2 * geometry.within + 2.0
    usual = np.abs(median - geometry.distance) <= 3 * geometry.between + 10.0
    calibrated = enough & steady & usual
    tolerance = np.maximum(np.maximum(1.5 * spread, geometry.within), 2.0) + 1.0
    return (Reference(geometry.partners, np.where(calibrated, median, np.nan), np.where(calibrated, tolerance, np.nan)),
            median)


def misfits(reference: Reference, tracks: np.ndarray, frames: np.ndarray, markers: np.ndarray) -> np.ndarray:
    """How badly each marker `markers[i]` keeps its distances to its partners in frame
    `frames[i]` of labelled trajectories `[F, M, 3]`: the mean clipped squared z-score over the
    partners measured there, NaN where fewer than 2 are."""
    partners = reference.partners[markers]
    d = _distances_to_partners(np.ascontiguousarray(tracks, dtype=np.float64), np.asarray(frames, dtype=np.int64),
                               np.asarray(markers, dtype=np.int64), reference.partners.astype(np.int64))
    z = np.minimum(((d - reference.distance[markers]) / reference.tolerance[markers]) ** 2, CLIP)
    judged = ~np.isnan(z) & (partners >= 0)
    n = judged.sum(axis=1)
    return np.where(n >= 2, np.where(judged, z, 0.0).sum(axis=1) / np.maximum(n, 1), np.nan)


@njit(cache=True)
def _distances_to_partners(tracks, frames, markers, partners):  # pragma: no cover - compiled
    """Distances `[E, K]` from marker `markers[e]` to its `partners` (none, -1: to marker 0) in frame
    `frames[e]`, with the squares summed as np.einsum("ekc,ekc->ek") adds them: x and z, then y
    (to the bit, without its `[E, K, 3]` temporaries: a tenth of the time)."""
    out = np.empty((len(frames), partners.shape[1]))
    for e in range(len(frames)):
        t, m = frames[e], markers[e]
        for k in range(partners.shape[1]):
            b = max(partners[m, k], 0)
            x, y, z = tracks[t, m, 0] - tracks[t, b, 0], tracks[t, m, 1] - tracks[t, b, 1], tracks[t, m, 2] - tracks[t, b, 2]
            out[e, k] = np.sqrt((x * x + z * z) + y * y)
    return out


class Labelled:
    """A labelling being re-decided: each fragment's label, the labelled trajectories `[F, M, 3]`
    and which fragment holds each label in each frame."""

    def __init__(self, fragments: Fragments, labels: np.ndarray, n_markers: int):
        self.labels, self.spans = labels.copy(), fragments.spans
        self.points = points = fragments.points
        self.tracks, self.holder, self.frames, self.slots, self.start = _index(points, fragments.ids, labels,
                                                                              n_markers)
        counts = np.diff(self.start)
        # FRAMES_JUDGED samples spread over each fragment, for `misfit` and `own_misfits`
        picks = np.minimum(counts, FRAMES_JUDGED)
        owner = np.repeat(np.arange(len(counts)), picks)
        rank = np.arange(picks.sum()) - np.repeat(np.cumsum(picks) - picks, picks)
        step = np.where(picks[owner] > 1, (counts[owner] - 1) / np.maximum(picks[owner] - 1, 1), 0.0)
        chosen = self.start[owner] + (rank * step).astype(int)
        self.judged_ids, self.judged_frames, self.judged_slots = owner, self.frames[chosen], self.slots[chosen]
        self.judged_start = np.concatenate([[0], np.cumsum(picks)])

    def where(self, f: int) -> tuple[np.ndarray, np.ndarray]:
        """Fragment f's frames and slots."""
        return self.frames[self.start[f] : self.start[f + 1]], self.slots[self.start[f] : self.start[f + 1]]

    def move(self, f: int, m: int) -> None:
        """Give fragment f the label m (-1: none)."""
        frames, slots = self.where(f)
        if self.labels[f] >= 0:
            _hold(self.tracks, self.holder, self.points, frames, slots, int(self.labels[f]), -1)
        self.labels[f] = m
        if m >= 0:
            _hold(self.tracks, self.holder, self.points, frames, slots, m, f)

    def free(self, f: int, m: int, apart: int = -1) -> bool:
        """Whether label m is free over fragment f's frames (or held only by f or by `apart`)."""
        held = self.holder[self.where(f)[0], m]
        return bool(((held == -1) | (held == f) | (held == apart)).all())  # np.isin costs four times as much

    def own_misfits(self, labels: np.ndarray, reference: Reference) -> tuple[np.ndarray, np.ndarray]:
        """`misfit` of every fragment for its own label (0 for the unlabelled), all at once."""
        return _own_misfits(self.points, self.judged_ids, self.judged_frames, self.judged_slots, labels,
                            self.tracks, self.holder, reference.partners, reference.distance,
                            reference.tolerance, CLIP, MIN_CHECKS)

    def misfit(self, f: int, m: int, reference: Reference, ignore: tuple[int, ...] = (),
               within: tuple[int, int] | None = None) -> tuple[float, int]:
        """Mean clipped squared z-score of fragment f's distances to marker m's partners, and the
        number of partners it was measured against (0 with fewer than MIN_CHECKS distances).

        Partners held by the fragments `ignore` (and by f itself) are left out; `within`
        (start, stop) limits the frames.
        """
        a, b = self.judged_start[f], self.judged_start[f + 1]
        frames, slots = self.judged_frames[a:b], self.judged_slots[a:b]
        if within is not None:
            frames, slots = self.where(f)
            keep = (frames >= within[0]) & (frames < within[1])
            frames, slots = frames[keep], slots[keep]
            pick = np.linspace(0, len(frames) - 1, min(len(frames), FRAMES_JUDGED)).astype(int)
            frames, slots = frames[pick], slots[pick]
        cost, judged = _misfit(self.points, self.tracks, self.holder, frames, slots, f, reference.partners[m],
                               reference.distance[m], reference.tolerance[m], np.array(ignore, dtype=np.int64),
                               CLIP, MIN_CHECKS)
        return float(cost), int(judged)


BAD = 4.0  # mean squared z-score above which a fragment's label breaks the subject's geometry
GOOD = 1.5  # ... and below which a label fits it
# An unlabelled fragment takes the one free label it misfits by at most TAKEN where every other
# breaks the distances (`_best_label`): in a drop jump's landing, opencap subjectC's elbow misfits
# its own label 1.84 (the others 5.4-9). On the LOSO captures (harsh; running and walking as
# recorded) 2.0 against GOOD: 0.7 point more right on subjectC, 0.2 on subjectA's static, no other
# figure changed.
TAKEN = 2.0


def decide(fragments: Fragments, labelling: Labelling, costs: np.ndarray, geometry: Geometry,
           reject: float, subject: Calibration | None = None) -> Labelling:
    """The labelling re-decided against the subject's rigid geometry.

    Labels pass to the fragments that the training subjects' distances fit far better (a marker
    the set lacks, such as a medial marker left on, gives back the label it took), or to none
    where the network finds their holder clearly nearer (what the prior cannot carry through, a
    move one marker along that no move closes or a label taken in a dispute whose rival kept its
    own, goes back as the network had it: `_follow_prior`); two labels
    that mirror a tetrahedron of known handedness, or that reverse the training `orders` of
    their distances to third markers, are swapped back; the labels of two or three
    mutual partners are exchanged among their fragments where that is clearly better; a label
    that misfits, beside a persistent unlabelled point that fits it about as well or better, is
    left out (`_contest`); then the pairs are calibrated to this subject, and a fragment whose
    label breaks them takes the one free label that fits, or none (an unlabelled one, a held label
    whose holders take another of its tetrahedron's where that keeps the handedness), and what
    that mirrors or reverses is swapped back (at the end, a fragment shorter than MOVE_FRAMES
    breaks them where it does not fit them). Only labels the network
    finds plausible (among the `CANDIDATES` nearest, cost within `reject`) are considered. Where
    the geometry judges a labelled fragment on two partners or more, its fit is the fragment's
    confidence; elsewhere, the network's margin over the labels it could take instead (`_margin`);
    beside an unlabelled rival (`_rivals`), at most the fit's margin over the rival's.

    With the `subject`'s own calibration (from its static trial), its handedness and orders
    stand in for the training subjects'; its distances do not (see `Calibration`). What finally
    unlabels a fragment is the calibration on this capture's own frames; where the labelling as a
    whole breaks the training distances (its `shape_misfit` over BAD), the scaled prior too, for
    the fragments that the calibration judges on fewer than two partners.
    """
    state = Labelled(fragments, labelling.labels, geometry.partners.shape[0])
    plausible = _plausible(costs, reject)
    _follow_prior(state, geometry, costs, plausible)
    handed = (geometry.tetrahedra, geometry.handedness) if subject is None else (subject.tetrahedra,
                                                                               subject.handedness)
    orders = geometry.orders if subject is None else subject.orders
    _swap_back(state, handed, orders, costs)
    prior = _scaled_prior(state, geometry)
    _unscramble(state, geometry, costs, plausible, prior)
    _contest(state, costs, plausible, prior)
    reference = _follow_calibration(state, geometry, plausible, handed, orders, costs)
    confidence = labelling.confidence.copy()
    own, judged = state.own_misfits(state.labels, reference)
    # A fragment shorter than MOVE_FRAMES is mostly a ghost by a hidden marker: it breaks the
    # geometry over GOOD. On the LOSO harsh captures the short labelled fragments over GOOD were
    # 4 ghosts of 4 (13 samples) on running, and 18 of 24 (50 of 60 samples) on opencap.
    length = state.spans[:, 1] - state.spans[:, 0] + 1
    breaks = (state.labels >= 0) & (judged > 0) & (own > np.where(length < MOVE_FRAMES, GOOD, BAD))
    # A labelling that breaks the training distances as a whole (over BAD) calibrated the capture
    # without the pairs it breaks, so the scaled prior judges where the calibration cannot. On the
    # LOSO captures, labelled by models of the other subjects, every labelling misfits them 1.0-1.9
    # (opencap); labelled by opencap models of walking alone, the squats and sit-to-stand trials are
    # labelled one marker along and misfit 5.8-7.0 (their truth 2.6-2.9), and subjectB's drop jump,
    # labelled right by a model of subjectA's walking, 2.5 (its truth 2.8).
    if shape_misfit(geometry, _sampled(state.tracks)) > BAD:
        by_prior, judged_by_prior = state.own_misfits(state.labels, _scaled_prior(state, geometry))
        breaks |= (state.labels >= 0) & (judged < 2) & (judged_by_prior >= 2) & (by_prior > BAD)
    for f in np.flatnonzero(breaks):  # it breaks the calibrated geometry still: better missing than wrong
        state.move(int(f), -1)
    fitted = (state.labels >= 0) & (judged >= 2)  # where the geometry can judge, its fit is the confidence
    confidence[fitted] = _fit_confidence(own[fitted])
    for f in np.flatnonzero((state.labels >= 0) & (judged < 2)):  # one distance cannot tell which end is wrong
        confidence[f] = _margin(state, int(f), costs[f], reference, reject)
    # Beside a persistent unlabelled point that fits its label about as well, a label is as sure
    # as its fit's margin over that point's: opencap subjectA's ulnar styloid, holding the radial
    # one's label in a squat while the radial one was left unlabelled, fitted it as well (review
    # recall on subjectA, truth as audited: 6.9 -> 28.3 %, frames flagged 2.2 -> 4.1 %; running
    # and walking, harsh and as recorded: no flag changed).
    for f, rival in _rivals(state, plausible, reference):
        confidence[f] = min(confidence[f], float(np.clip((rival - own[f]) / BAD, 0, 1)))
    return Labelling(state.labels, confidence)


def _rivals(state: Labelled, plausible: list[np.ndarray], reference: Reference) -> list[tuple[int, float]]:
    """(holder, misfit) for every labelled fragment and each unlabelled one of MOVE_FRAMES or
    more that the network finds plausible for its label and that lives beside it for PERSISTENT
    of its frames or more: the rival's misfit for the label's `reference` distances over their
    common frames (judged on two partners or more)."""
    span = state.spans
    out = []
    for g in np.flatnonzero((state.labels < 0) & (span[:, 1] - span[:, 0] + 1 >= MOVE_FRAMES)).tolist():
        for m, f, common in _beside(state, g, plausible[g]):
            rival, n = state.misfit(g, m, reference, (f,), common)
            if n >= 2:
                out.append((f, rival))
    return out


def _beside(state: Labelled, g: int, labels: np.ndarray) -> Iterator[tuple[int, int, tuple[int, int]]]:
    """(label, holder, their common frames) for each of the `labels` and each fragment that
    holds it beside fragment g for PERSISTENT of its own frames or more."""
    span = state.spans
    for m in labels.tolist():
        holders = np.unique(state.holder[state.where(g)[0], m])
        for f in holders[holders >= 0].tolist():
            common = (max(span[f, 0], span[g, 0]), min(span[f, 1], span[g, 1]) + 1)
            if common[1] - common[0] >= PERSISTENT * (span[f, 1] - span[f, 0] + 1):
                yield m, f, common


# The tracking carries a marker's fragment on with a ghost beside it for a few frames when the
# marker is occluded, and starts the marker anew when it is seen again (running subject03's RLEL:
# 4 frames of a ghost at the start of its next fragment, 98 frames, left that one unlabelled).
TAKE_OVER = 5  # frames


def take_over(fragments: Fragments, labelling: Labelling, costs: np.ndarray, geometry: Geometry,
              reject: float) -> tuple[Fragments, Labelling]:
    """Give an unlabelled fragment the one plausible label that fits the calibrated distances
    (misfit at most GOOD, any other over BAD) where the label's holders reach into it by at most
    TAKE_OVER frames at its ends and do not fit the distances there (over GOOD): those frames
    are cut from the holders as fragments of their own, unlabelled. Longest fragments first."""
    length = fragments.spans[:, 1] - fragments.spans[:, 0] + 1
    unlabelled = np.flatnonzero((labelling.labels < 0) & (length >= MOVE_FRAMES))
    if not len(unlabelled):
        return fragments, labelling
    state = Labelled(fragments, labelling.labels, geometry.partners.shape[0])
    reference = calibrate(geometry, state.tracks)
    ids, confidence, cuts = fragments.ids.copy(), labelling.confidence.copy(), len(length)
    plausible = dict(zip(unlabelled.tolist(), _plausible(costs[unlabelled], reject)))
    for g in unlabelled[np.argsort(-length[unlabelled], kind="stable")].tolist():
        sole = _sole_fit(state, g, reference, plausible[g], GOOD, 2)
        pieces = [] if sole is None else _reaching(state, g, sole[1], reference)
        if not pieces:
            continue
        state.move(g, sole[1])  # the holders' frames inside g are g's now: their points are cut off below
        confidence[g] = float(_fit_confidence(sole[0]))
        for frames, slots in pieces:
            ids[frames, slots] = cuts
            cuts += 1
    if cuts == len(length):
        return fragments, labelling
    labels = np.concatenate([state.labels, np.full(cuts - len(length), -1)])
    return (Fragments(fragments.points, ids, spans(ids)),
            Labelling(labels, np.concatenate([confidence, np.zeros(cuts - len(length))])))


def _reaching(state: Labelled, g: int, m: int, reference: Reference) -> list[tuple[np.ndarray, np.ndarray]]:
    """The frames and slots of the holders of label m inside fragment g, one piece per holder,
    where every holder reaches in by at most TAKE_OVER frames at an end of both and misfits the
    `reference` distances there (over GOOD); else none."""
    (g0, g1), pieces = state.spans[g], []
    holders = np.unique(state.holder[state.where(g)[0], m])
    for h in holders[holders >= 0].tolist():
        frames, slots = state.where(h)
        inside = (frames >= g0) & (frames <= g1)
        lo, hi = frames[inside].min(), frames[inside].max()
        at_ends = hi < g0 + TAKE_OVER and hi == state.spans[h, 1] or lo > g1 - TAKE_OVER and lo == state.spans[h, 0]
        if not at_ends or inside.all():
            return []
        cost, n = state.misfit(h, m, reference, (g,), (lo, hi + 1))
        if not n or cost <= GOOD:
            return []
        pieces.append((frames[inside], slots[inside]))
    return pieces


def _swap_back(state: Labelled, handed: tuple[np.ndarray, np.ndarray], orders: np.ndarray, costs: np.ndarray,
               among: set[int] | None = None) -> bool:
    """Swap back the labels that mirror the `handed` tetrahedra or reverse the `orders`, in turn
    until neither swaps (an order's swap can leave a tetrahedron mirrored, and the other way
    round), at most SWAP_PASSES times; only pairs with a label `among` these, if given; whether
    any were swapped."""
    swapped = False
    for _ in range(SWAP_PASSES):
        if not (_unmirror(state, *handed, orders, costs, among) | _unreverse(state, orders, among)):
            break
        swapped = True
    return swapped


def _margin(state: Labelled, f: int, row: np.ndarray, reference: Reference, threshold: float) -> float:
    """How clearly the network's costs `row` give fragment f its label (`tracking.label_confidence`)
    over the cheapest other label it could take: free over its frames and not breaking the
    calibrated distances (misfit over BAD)."""
    m = int(state.labels[f])
    possible = np.full(len(row), np.inf)
    possible[m] = row[m]
    for r in np.argsort(row, kind="stable"):
        if row[r] > threshold:
            break
        if r == m or not state.free(f, int(r)):
            continue
        cost, n = state.misfit(f, int(r), reference)
        if not n or cost <= BAD:
            possible[r] = row[r]
            break
    return label_confidence(possible, m, threshold)


def _follow_prior(state: Labelled, geometry: Geometry, costs: np.ndarray,
                  plausible: list[np.ndarray]) -> None:
    """Move labels where the training subjects' distances, scaled to this subject, fit another
    fragment far better; the best move first, since one that fits well may free the label
    another needs. A labelled fragment moves only when its own label fits it poorly. A label
    whose holder the network (`costs`) finds clearly nearer (its cost lower by TIE, and by half)
    is taken from it but given to neither: network and prior disagree, and the distances are
    other subjects' (running subject02's upper-arm plate, 60-100 mm higher on the arm, fits them
    one marker along). At the end, what the prior could not carry through goes back as the
    network had it: a chain one marker along that no move closed (a labelled fragment took the
    label of a holder that stays unlabelled, and the label it gave up stays free over its frames),
    unless the network finds the label taken clearly nearer than the one given up (as for a
    dispute: subject08's C7, labelled as the acromion at a cost of 0.39 and taking C7 at 0.005,
    stands); then a label taken in a dispute, where its holder stays unlabelled and the fragment
    it was offered to kept a label of its own."""
    labels, span = state.labels, state.spans
    prior = _scaled_prior(state, geometry)
    offers: dict[int, list[tuple[int, float, int, float]]] = {}  # per fragment, until a move changes them
    disputed: set[tuple[int, int]] = set()
    labels_of = [set(row.tolist()) for row in plausible]
    needs = [{m} for m in range(len(geometry.partners))]  # the labels whose misfits depend on each
    for m, row in enumerate(geometry.partners):
        for b in row[row >= 0]:
            needs[b].add(m)

    def offered(g: int) -> list[tuple[int, float, int, float]]:
        """The plausible labels m that the prior fits fragment g well in, each with the misfit,
        the one holder that gives m up (-1: m is free over g) and the holder's misfit (0.0)."""
        if g not in offers:
            offers[g] = []
            for m in plausible[g].tolist():
                if (g, m) in disputed:
                    continue
                fit, n = state.misfit(g, m, prior)
                if n < 2 or fit >= GOOD:
                    continue
                holders = np.unique(state.holder[state.where(g)[0], m])
                holders = holders[holders >= 0]
                if len(holders) > 1:
                    continue
                f, held = -1, 0.0
                if len(holders):  # the label is held: only a holder that the geometry fits far worse gives it up
                    f = int(holders[0])
                    common = (max(span[f, 0], span[g, 0]), min(span[f, 1], span[g, 1]) + 1)
                    held, n_held = state.misfit(f, m, prior, (g,), common)
                    if n_held < 2 or held <= GOOD or fit >= held / 4 or not state.free(g, m, f):
                        continue
                offers[g].append((m, fit, f, held))
        return offers[g]

    own, judged = state.own_misfits(labels, prior)
    long = span[:, 1] - span[:, 0] + 1 >= MOVE_FRAMES
    along = []  # (taker, label taken, label given up, holder it was taken from)
    taken = []  # (fragment offered the label, label, holder it was taken from and given to neither)
    for _ in range(len(geometry.partners)):
        moves = []
        for g in np.flatnonzero(long & ((labels < 0) | ((judged >= 2) & (own > GOOD)))).tolist():
            if offer := offered(g):  # most fragments have none
                now = own[g] if labels[g] >= 0 else BAD  # what g's present state costs
                moves += [(now - fit + held, g, m, f) for m, fit, f, held in offer if m != labels[g] and fit < 0.5 * now]
        if not moves:
            break
        _, g, m, f = max(moves)
        changed = needs[m] | (needs[labels[g]] if labels[g] >= 0 else set())
        if f >= 0:
            state.move(f, -1)
        if f >= 0 and costs[g, m] > max(costs[f, m] + TIE, 2 * costs[f, m]):  # better missing than wrong
            disputed.add((g, m))
            taken.append((g, m, f))
            changed = needs[m]
        else:
            if f >= 0 and labels[g] >= 0:
                along.append((g, m, int(labels[g]), f))
            state.move(g, m)
        # a move changes the misfits of the labels that depend on the two, over the two's frames only
        lo = min(span[g, 0], span[f, 0]) if f >= 0 else span[g, 0]
        hi = max(span[g, 1], span[f, 1]) if f >= 0 else span[g, 1]
        near = (span[:, 0] <= hi) & (span[:, 1] >= lo)
        offers = {x: offer for x, offer in offers.items() if not (near[x] and not changed.isdisjoint(labels_of[x]))}
        for x in np.flatnonzero(near & np.isin(labels, list(changed))):
            own[x], judged[x] = state.misfit(int(x), int(labels[x]), prior)
    for g, m, given_up, f in along:
        if (labels[g] == m and labels[f] < 0 and state.free(g, given_up)
                and costs[g, given_up] <= max(costs[g, m] + TIE, 2 * costs[g, m])):
            state.move(g, given_up)
            if state.free(f, m):
                state.move(f, m)
    for g, m, f in taken:
        if labels[f] < 0 and labels[g] >= 0 and labels[g] != m and state.free(f, m):
            state.move(f, m)


def relative_size(geometry: Geometry, tracks: np.ndarray) -> float:
    """The subject's size relative to the training subjects': the median ratio of its
    calibrated pair distances (`calibrate`, of labelled trajectories `[F, M, 3]`) to theirs
    (1.0 where none is calibrated)."""
    return _size(geometry, calibrate(geometry, tracks))


def _size(geometry: Geometry, reference: Reference) -> float:
    """The median ratio of the `reference`'s calibrated distances to the training subjects' (1.0
    where none is calibrated)."""
    ratio = reference.distance / geometry.distance
    return float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else 1.0


def _scaled_prior(state: Labelled, geometry: Geometry) -> Reference:
    """The training subjects' distances scaled to this subject's size as labelled: each
    segment's (a group of mutual partners) by its own size where its pairs agree on it (a
    labelling one marker along does not), within
    SEGMENT_SCALE of the whole subject's. A foot may be a sixth larger than the training's in a
    subject no taller than they: on opencap subjectB, scaled by the whole subject, the network's
    toe broke the prior and the fifth metatarsal head fitted it."""
    reference, median = _calibrated(geometry, state.tracks)
    whole = _size(geometry, reference)
    seen = (median / geometry.distance).ravel()  # every pair's, as sampled
    index = geometry.segment_pairs
    ratios = np.where(index >= 0, seen[index], np.nan)  # [S, P]
    ratios[~np.isfinite(ratios)] = np.nan
    sizes, deviations = medians_and_deviations(ratios.T)
    agreed = (np.isfinite(ratios).sum(axis=1) >= 3) & (deviations <= SEGMENT_AGREE * sizes)  # the pairs agree on the size
    scale = np.full(seen.shape, whole)
    for pairs, size in zip(index[agreed], sizes[agreed]):
        scale[pairs[pairs >= 0]] = np.clip(size, whole / SEGMENT_SCALE, whole * SEGMENT_SCALE)
    return geometry.prior(scale.reshape(geometry.partners.shape))


SEGMENT_SCALE = 1.25  # a segment's size, relative to the whole subject's, is taken within this factor
SEGMENT_AGREE = 0.03  # ... where its pairs' ratios to the training distances agree within this share (median)


def segments(partners: np.ndarray) -> list[list[int]]:
    """The maximal groups of three or more mutual rigid partners: a segment's or a plate's markers."""
    rigid = partnered(partners)
    mutual = rigid & rigid.T
    found: list[list[int]] = []

    def extend(group: list[int], candidates: set[int], excluded: set[int]) -> None:  # Bron-Kerbosch
        if not candidates and not excluded and len(group) >= 3:
            found.append(group)
        for v in sorted(candidates):
            near = set(np.flatnonzero(mutual[v]).tolist())
            extend(group + [v], candidates & near, excluded & near)
            candidates, excluded = candidates - {v}, excluded | {v}

    extend([], set(range(len(partners))), set())
    return found


def _unscramble(state: Labelled, geometry: Geometry, costs: np.ndarray, plausible: list[np.ndarray],
                prior: Reference) -> None:
    """Exchange the labels of two or three mutual partners (a segment's or a plate's markers)
    among the fragments holding them where another assignment of the same labels is clearly
    better (`_exchanged`). A cluster labelled in a cycle (ulna as radius, radius as elbow, elbow
    as ulna) passes every check that follows, since the capture calibrates itself on its own labels."""
    n = len(geometry.partners)
    depends = partnered(geometry.partners) | np.eye(n, dtype=bool)  # depends[m, b]: label m's misfit measures label b
    groups = geometry.exchange_groups
    padded = np.array([group + group[-1:] * (3 - len(group)) for group in groups]).reshape(-1, 3)
    length = state.spans[:, 1] - state.spans[:, 0] + 1
    own, judged = state.own_misfits(state.labels, prior)
    allowed = [set(row.tolist()) for row in plausible]
    doubted = np.zeros(len(length), dtype=bool)  # long fragments that misfit or that the network doubts

    def holding_doubted() -> np.ndarray:  # which groups hold a doubted fragment (as found below), all at once
        return _holding_doubted(padded, state.labels, length >= MOVE_FRAMES, (judged >= 2) & (own > GOOD), costs)

    candidates = holding_doubted()
    for i, group in enumerate(groups):
        if not candidates[i]:  # most groups
            continue
        # np.isin's fragments, in a quarter of its time
        members = np.flatnonzero(np.logical_or.reduce([state.labels == m for m in group]))
        doubted[members] = (length[members] >= MOVE_FRAMES) & (((judged[members] >= 2) & (own[members] > GOOD)) | (
            costs[members][:, group].min(axis=1) < costs[members, state.labels[members]] / 2))
        measuring = depends[:, list(group)].any(axis=1)
        for block in overlapping_blocks(state.spans, members):
            if not doubted[block].any():
                continue
            exchanged = _exchanged(state, block, length, measuring, own, costs, allowed, prior)
            if exchanged is not None:
                _relabel(state, block, exchanged)
                own, judged = state.own_misfits(state.labels, prior)
                candidates = holding_doubted()


def _holding_doubted(groups: np.ndarray, labels: np.ndarray, long: np.ndarray, misfit: np.ndarray,
                     costs: np.ndarray) -> np.ndarray:
    """Which `groups` `[G, 3]` of labels hold a doubted fragment as `_unscramble` doubts them: a
    `long` one whose label misfits (`misfit`), or whose network cost for another label of the
    group is less than half its own."""
    labelled = np.flatnonzero((labels >= 0) & long)
    label = labels[labelled]
    misfitting = np.zeros(costs.shape[1], dtype=bool)
    misfitting[label[misfit[labelled]]] = True
    nearer = np.zeros((costs.shape[1],) * 2, dtype=bool)  # [m, r]: a fragment holding m finds r twice as near
    holder, rival = np.nonzero(costs[labelled] < costs[labelled, label][:, None] / 2)
    nearer[label[holder], rival] = True
    return misfitting[groups].any(axis=1) | nearer[groups[:, :, None], groups[:, None, :]].any(axis=(1, 2))


def _exchanged(state: Labelled, block: np.ndarray, length: np.ndarray, measuring: np.ndarray, own: np.ndarray,
               costs: np.ndarray, allowed: list[set[int]], prior: Reference) -> np.ndarray | None:
    """The best exchange of the labels the fragments `block` hold, or None: the block as
    exchanged fits the `prior` distances, and either its labels broke them and the exchange saves
    the affected fragments (those of the labels `measuring` `[M]` them, in the block's time)
    BAD per frame, or the network (`costs`) finds it twice as good and the affected fragments
    fit about as well. `own`: the fragments' misfits as labelled. Each new label must be
    plausible to the network (among the fragment's `allowed`). `length`: every fragment's."""
    labels = state.labels[block]
    held = np.unique(labels)
    weights = length[block]
    frames = weights.sum()
    broken = weights @ own[block] > BAD * frames  # the block's labels break the distances
    network = weights @ costs[block, labels]
    # No exchange costs less than every fragment's cheapest held label (the weights are positive,
    # so the sum, added in the same order, is monotone in each cost): most blocks stop here.
    if not broken and weights @ costs[block[:, None], held].min(axis=1) > network / 2:
        return None
    as_labelled, held = labels.tolist(), held.tolist()  # (labels: a copy, as fancy indexing makes)
    slots, ok = [held.index(m) for m in as_labelled], [allowed[f] for f in block]
    exchanges = []  # the labels the block holds, exchanged among its fragments, each plausible
    for order in permutations(held):
        exchanged = [order[slot] for slot in slots]
        if exchanged != as_labelled and all(m in labels_ok for m, labels_ok in zip(exchanged, ok)):
            exchanges.append(exchanged)
    if not exchanges:
        return None
    candidates = []  # (labels, whether the network finds them twice as good)
    for exchanged in exchanges:
        preferred = weights @ costs[block, exchanged] <= network / 2
        if preferred or broken:
            candidates.append((np.array(exchanged), preferred))
    if not candidates:
        return None
    near = (state.spans[:, 0] <= state.spans[block, 1].max()) & (state.spans[:, 1] >= state.spans[block, 0].min())
    affected = np.flatnonzero(near & (state.labels >= 0) & measuring[np.maximum(state.labels, 0)])
    before, in_block = length[affected] @ own[affected], np.isin(affected, block)
    best = None  # (the affected fragments' misfit, the labels)
    for exchanged, preferred in candidates:
        _relabel(state, block, exchanged)
        after = np.array([state.misfit(int(f), int(state.labels[f]), prior)[0] for f in affected])
        _relabel(state, block, labels)
        cost = length[affected] @ after
        fits = length[affected][in_block] @ after[in_block] <= GOOD * frames
        clearer = broken and before - cost >= BAD * frames
        if fits and (clearer or preferred and cost <= before + GOOD * frames) and (best is None or cost < best[0]):
            best = (cost, exchanged)
    return None if best is None else best[1]


def _contest(state: Labelled, costs: np.ndarray, plausible: list[np.ndarray], prior: Reference) -> None:
    """Leave out the labels that an unlabelled fragment contests: one that the network finds
    plausible for a label and that lives beside the label's holder for at least PERSISTENT of
    the holder's frames (a marker the set lacks, left on all trial beside one it resembles).
    Over their common frames, where the holder does not fit the `prior` distances and the rival
    breaks them no more than BAD and is not CLEAR times worse, or where the rival fits them at
    least as well as the holder and the network (`costs`) finds it about as near (within TIE: a
    medial malleolus beside the lateral one), the label is left out: wrong is worse than
    missing. A holder that loses its label contests in turn (walking 2014004's right foot,
    labelled one along: the lateral malleolus, freed of the fifth metatarsal head's label, then
    contests its own with the medial one). The rival takes no label here: the prior's distances
    are those of other subjects (on running subject02, whose upper-arm plate sits turned, its
    LUA2 fits LUA1 better than LUA1 does). A calibration from this capture's own labels cannot judge: it
    learned the distances of whichever point held the label. Judged on two partners or more:
    one distance cannot tell two points of a segment apart (a toe from a fifth metatarsal head,
    by the heel): there, where the rival fits the one distance (or cannot be judged, and the
    holder does not fit it) and the network finds the rival about as near, the label is left
    out too."""
    labels, span = state.labels, state.spans
    length = span[:, 1] - span[:, 0] + 1
    rivals = np.flatnonzero((labels < 0) & (length >= MOVE_FRAMES))
    queue = rivals[np.argsort(-length[rivals], kind="stable")].tolist()
    for g in queue:  # grows as it goes: a holder that loses its label is a rival in turn
        for m, f, common in _beside(state, g, plausible[g]):
            held, n_held = state.misfit(f, m, prior, (g,), common)
            rival, n_rival = state.misfit(g, m, prior, (f,), common)
            if min(n_held, n_rival) < 2:  # the rival fits the one distance, or only the holder is judged, badly
                alike = rival <= GOOD if n_rival else not (n_held and held <= GOOD)
                loses = alike and costs[g, m] <= costs[f, m] + TIE
            else:  # the holder misfits and the rival clearly less, or the rival fits as well and the network ties
                loses = (held > GOOD and rival <= BAD and rival < CLEAR * held
                         or rival <= min(held, GOOD) and costs[g, m] <= costs[f, m] + TIE)
            if loses:
                state.move(f, -1)
                if length[f] >= MOVE_FRAMES:
                    queue.append(f)


TIE = 0.05  # network costs this close (15 mm of the reach, on average) cannot tell two points apart


def _relabel(state: Labelled, block: np.ndarray, labels: np.ndarray) -> None:
    """Give the fragments `block` the `labels` (all taken first: they share frames)."""
    for f in block:
        state.move(int(f), -1)
    for f, m in zip(block, labels):
        state.move(int(f), int(m))


def _follow_calibration(state: Labelled, geometry: Geometry, plausible: list[np.ndarray],
                        handed: tuple[np.ndarray, np.ndarray], orders: np.ndarray, costs: np.ndarray) -> Reference:
    """Twice: calibrate the pairs to this subject, then, longest first, leave out every label
    that breaks them and give an unlabelled fragment the one free label that fits it; then give
    the unlabelled the labels whose holders can take another of a tetrahedron's, free, where both
    fit and the tetrahedron keeps its handedness (`_handed_rivals`); then swap
    back the labels given that mirror the `handed` tetrahedra or reverse the `orders`
    (`_swap_back`): a free label that fits can (opencap subjectA's wrist in a squat: its radial
    styloid, freed of the forearm's label, took the ulnar one's, free while the ulnar styloid
    held the radial's). Returns the calibration of the result."""
    order = np.argsort(state.spans[:, 0] - state.spans[:, 1], kind="stable")
    given = set()
    for _ in range(2):
        reference = calibrate(geometry, state.tracks)
        own, judged = state.own_misfits(state.labels, reference)
        for f in order:
            if state.labels[f] >= 0:
                if not judged[f] or own[f] <= BAD:
                    continue
                state.move(int(f), -1)
            best = _best_label(state, int(f), reference, plausible[f])
            if best is not None:
                state.move(int(f), best)
                given.add(best)
    given |= _handed_rivals(state, handed, reference)
    _swap_back(state, handed, orders, costs, given)
    return calibrate(geometry, state.tracks)


def _handed_rivals(state: Labelled, handed: tuple[np.ndarray, np.ndarray], reference: Reference) -> set[int]:
    """Where an unlabelled fragment g of MOVE_FRAMES or more fits label a (misfit at most GOOD)
    and a's holders over g's frames can all take b, a label of one of the `handed` tetrahedra
    with a that is free over them, give g label a and its holders b where that gives those
    tetrahedra their handedness (1 - FLIPPED / 2 of VOTES or more volumes) and every holder fits
    b (at most TAKEN): two points that distances alone cannot tell apart, the network's nearest
    labels for neither (opencap subjectA's wrist in a squat: its ulnar styloid held the radial
    one's label, its radial styloid none). Returns the labels given."""
    tetrahedra, handedness = handed
    others: dict[int, list[int]] = {}  # per label of a tetrahedron, the labels it shares one with
    for a, b in _handed_pairs(tetrahedra):
        others.setdefault(a, []).append(b)
        others.setdefault(b, []).append(a)
    span = state.spans
    given: set[int] = set()
    for g in np.flatnonzero((state.labels < 0) & (span[:, 1] - span[:, 0] + 1 >= MOVE_FRAMES)).tolist():
        frames = state.where(g)[0]
        for a in others:  # fitting g comes first: few labels do, and most have no room
            fit, n = state.misfit(g, a, reference)
            if n < 2 or fit > GOOD:
                continue
            holders = np.unique(state.holder[frames, a])
            holders = holders[holders >= 0].tolist()
            if not holders:
                continue
            b = next((b for b in others[a] if all(state.free(h, b) for h in holders)
                      and _take_rivals(state, g, a, b, holders, handed, reference)), None)
            if b is not None:
                given |= {a, b}
                break
    return given


def _take_rivals(state: Labelled, g: int, a: int, b: int, holders: list[int], handed: tuple[np.ndarray, np.ndarray],
                 reference: Reference) -> bool:
    """Give fragment g label a and its `holders` b where the tetrahedra holding both keep their
    handedness over g's frames and every holder fits b (at most TAKEN); else leave all as they were."""
    for h in holders:
        state.move(h, b)
    state.move(g, a)
    if _handed_over(state, *handed, a, b, state.where(g)[0]) and all(
            (fit := state.misfit(h, b, reference))[1] >= 2 and fit[0] <= TAKEN for h in holders):
        return True
    state.move(g, -1)
    for h in holders:
        state.move(h, a)
    return False


def _handed_over(state: Labelled, tetrahedra: np.ndarray, handedness: np.ndarray, a: int, b: int,
                 frames: np.ndarray) -> bool:
    """Whether the tetrahedra holding labels a and b keep their handedness over `frames` as
    labelled: 1 - FLIPPED / 2 of their volumes judged (HANDED or more), VOTES of them at least."""
    both = (tetrahedra == a).any(axis=1) & (tetrahedra == b).any(axis=1)
    volume = volumes(state.tracks[frames[:: max(1, len(frames) // CALIBRATION_FRAMES)]], tetrahedra[both])
    judged = np.abs(np.nan_to_num(volume)) >= HANDED
    agree = judged & (np.sign(volume) == handedness[both])
    return judged.sum() >= VOTES and agree.sum() >= (1 - FLIPPED / 2) * judged.sum()


def _best_label(state: Labelled, f: int, reference: Reference, candidates: np.ndarray) -> int | None:
    """The one free label among `candidates` that fits fragment f (misfit at most TAKEN, any other
    over BAD), or None."""
    sole = _sole_fit(state, f, reference, [m for m in candidates if state.free(f, int(m))], TAKEN, 1)
    return None if sole is None else sole[1]


def _sole_fit(state: Labelled, f: int, reference: Reference, candidates, limit: float,
              least: int) -> tuple[float, int] | None:
    """The one label among `candidates` whose `reference` distances fragment f fits (misfit at
    most `limit`, judged on `least` partners or more) while it misfits every other over BAD:
    (misfit, label), or None."""
    fits = sorted((cost, int(m)) for m in candidates for cost, n in [state.misfit(f, int(m), reference)] if n >= least)
    if fits and fits[0][0] <= limit and (len(fits) == 1 or fits[1][0] > BAD):
        return fits[0]
    return None


def _plausible(costs: np.ndarray, reject: float) -> list[np.ndarray]:
    """For each row of network `costs` `[F, M]`, the labels it finds plausible: among the
    CANDIDATES nearest, costing at most `reject`."""
    nearest = np.argsort(costs, axis=1, kind="stable")[:, :CANDIDATES]
    return [row[costs[f, row] <= reject] for f, row in enumerate(nearest)]


def _fit_confidence(misfit):
    """A label's confidence from its fragment's misfit (0-1): 1 at none, 0 at BAD or more."""
    return np.clip(1 - misfit / BAD, 0, 1)


def _unreverse(state: Labelled, orders: np.ndarray, among: set[int] | None = None) -> bool:
    """Swap two labels back in the blocks (fragments holding either, overlapping in time) where,
    as labelled, at most FLIPPED of the `orders` between the two (which of them lies farther
    from a third marker) hold, two orders at least, each judged on the majority of
    CALIBRATION_FRAMES spread over the capture where the two distances differ by ORDERED / 2
    or more (one third marker labelled wrong cannot swap the two). Only pairs with a label
    `among` these, if given."""
    of_pair: dict[tuple[int, int], list[int]] = {}  # the orders between each two labels
    for r, (x, y, _) in enumerate(orders.tolist()):
        of_pair.setdefault((min(x, y), max(x, y)), []).append(r)
    pairs = [p for p in sorted(of_pair) if among is None or not among.isdisjoint(p)]
    if not pairs:
        return False
    frames = _spread(0, len(state.tracks))

    def tallies() -> np.ndarray:  # per frame, each order's judged frames, then those it holds in
        gap = _order_gaps(state.tracks[frames], orders)
        judged = np.abs(np.nan_to_num(gap)) >= ORDERED / 2
        return np.hstack([judged, judged & (gap > 0)])

    def running_sums() -> np.ndarray:
        return np.cumsum(np.vstack([np.zeros((1, 2 * len(orders)), dtype=np.int64), counts]), axis=0)

    counts, running, swapped = tallies(), None, False  # the running sums once a pair needs them
    total = counts.sum(axis=0)
    for a, b in pairs:
        pair = np.array(of_pair[a, b])
        if not _may_be_reversed(total, pair, len(orders)):  # most pairs: their blocks need not be found
            continue
        if running is None:
            running = running_sums()
        blocks = overlapping_blocks(state.spans, np.flatnonzero((state.labels == a) | (state.labels == b)))
        starts, ends = block_spans(state.spans, blocks)
        firsts, lasts = np.searchsorted(frames, starts, side="left"), np.searchsorted(frames, ends, side="right")
        k = 0  # the blocks from k on are judged on the tallies as they are now
        while k < len(blocks) and (hits := np.flatnonzero(_reversed(running[lasts[k:]] - running[firsts[k:]],
                                                                      pair, len(orders)))).size:
            k += hits[0]
            _relabel(state, blocks[k], np.where(state.labels[blocks[k]] == a, b, a))
            counts = tallies()
            running, total = running_sums(), counts.sum(axis=0)
            k += 1
            swapped = True
    return swapped


def _may_be_reversed(total: np.ndarray, pair: np.ndarray, n_orders: int) -> bool:
    """Whether any block could be `_reversed` by the orders `pair`, from the whole capture's
    tallies `total` `[2 * n_orders]`: a block needs two of them judged without holding on VOTES / 8
    of its frames or more (judged on VOTES / 4 or more, holding on at most half), and its tallies
    are at most the capture's."""
    return int(np.count_nonzero(total[pair] - total[n_orders + pair] >= VOTES / 8)) >= 2


def _reversed(counts: np.ndarray, pair: np.ndarray, n_orders: int) -> np.ndarray:
    """Which blocks `[B]` the tallies `counts` `[B, 2 * n_orders]` (see `_unreverse`) find with the
    orders `pair` reversed: judged on VOTES frames in all, at most FLIPPED of the orders judged on
    enough frames (two at least) holding on most of theirs."""
    votes, judged, holding = _order_votes(counts, pair, n_orders)
    with np.errstate(invalid="ignore", divide="ignore"):  # no order judged: not reversed
        return (votes >= VOTES) & (judged >= 2) & (holding / judged <= FLIPPED)


def _order_votes(counts: np.ndarray, pair: np.ndarray, n_orders: int) -> tuple[np.ndarray, ...]:
    """From tallies `counts` `[B, 2 * n_orders]` (each order's judged frames, then those it holds
    in), per block: the judged frames of the orders `pair` in all, how many of them are judged on
    VOTES / 4 frames or more, and how many of those hold on most of theirs."""
    votes, holds = counts[:, pair], counts[:, n_orders + pair]
    enough = votes >= VOTES / 4
    return votes.sum(axis=1), enough.sum(axis=1), ((holds > votes / 2) & enough).sum(axis=1)


def _order_gaps(tracks: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """How much farther a lies from c than b does `[F, R]` for `orders` (a, b, c) in
    trajectories `[F, M, 3]`: positive where the order holds. The distances are np.linalg.norm's
    to the bit, without its `[F, R, 3]` temporaries (a twentieth of the time)."""
    return _gaps(np.asarray(tracks, dtype=np.float64), np.asarray(orders, dtype=np.int64))


@njit(cache=True)
def _gaps(tracks, orders):  # pragma: no cover - compiled
    out = np.empty((tracks.shape[0], len(orders)))
    for t in range(tracks.shape[0]):
        for r in range(len(orders)):
            a, b, c = orders[r, 0], orders[r, 1], orders[r, 2]
            x, y, z = tracks[t, a, 0] - tracks[t, c, 0], tracks[t, a, 1] - tracks[t, c, 1], tracks[t, a, 2] - tracks[t, c, 2]
            u, v, w = tracks[t, b, 0] - tracks[t, c, 0], tracks[t, b, 1] - tracks[t, c, 1], tracks[t, b, 2] - tracks[t, c, 2]
            out[t, r] = np.sqrt((x * x + y * y) + z * z) - np.sqrt((u * u + v * v) + w * w)
    return out


def _unmirror(state: Labelled, tetrahedra: np.ndarray, handedness: np.ndarray, orders: np.ndarray,
              costs: np.ndarray, among: set[int] | None = None) -> bool:
    """Swap two labels back in the blocks where they mirror a tetrahedron (`_mirrored`), unless
    the `orders` between the two hold there (any swap within a tetrahedron restores its handedness:
    the orders tell the wrong pair, and of the others the swap the network's `costs` mind least
    comes first); only pairs with a label `among` these, if given; whether any were swapped."""
    swapped, frames = False, _spread(0, len(state.tracks))
    pairs = [p for p in _handed_pairs(tetrahedra) if among is None or not among.isdisjoint(p)]

    def judged() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracks at `frames`, their tetrahedra's volumes and, per tetrahedron, the frames
        judged with the other handedness: a mirrored block needs (1 - FLIPPED) VOTES of them or
        more in the tetrahedra holding both labels."""
        tracks = state.tracks[frames]
        volume = volumes(tracks, tetrahedra)
        return tracks, volume, ((np.abs(np.nan_to_num(volume)) >= HANDED) & (np.sign(volume) != handedness)).sum(axis=0)

    def may_be_mirrored(a: int, b: int) -> bool:  # most pairs are not: their blocks need not be found
        return sampled[2][(tetrahedra == a).any(axis=1) & (tetrahedra == b).any(axis=1)].sum() >= (1 - FLIPPED) * VOTES

    sampled = judged() if pairs else None  # until a swap changes them
    if not any(may_be_mirrored(a, b) for a, b in pairs):
        return False  # nothing swaps, in whichever order the pairs come: most captures
    for a, b in _by_swap_cost(state, costs, pairs):
        if sampled is None:
            sampled = judged()
        if not may_be_mirrored(a, b):
            continue
        members = np.flatnonzero((state.labels == a) | (state.labels == b))
        for block in _mirrored(state, tetrahedra, handedness, a, b, overlapping_blocks(state.spans, members),
                               frames, sampled[0], sampled[1]):
            if not _orders_hold(state, orders, a, b, block):
                _relabel(state, block, np.where(state.labels[block] == a, b, a))
                swapped, sampled = True, None
    return swapped


def _orders_hold(state: Labelled, orders: np.ndarray, a: int, b: int, block: np.ndarray) -> bool:
    """Whether more than 1 - FLIPPED of the `orders` between labels a and b, two at least, hold
    over the block's frames as labelled (each judged as in `_unreverse`)."""
    pair = orders[((orders[:, 0] == a) & (orders[:, 1] == b)) | ((orders[:, 0] == b) & (orders[:, 1] == a))]
    start, stop = state.spans[block, 0].min(), state.spans[block, 1].max() + 1
    frames = _spread(start, stop)
    gap = _order_gaps(state.tracks[frames], pair)
    judged = np.abs(np.nan_to_num(gap)) >= ORDERED / 2
    counts = np.concatenate([judged.sum(axis=0), (judged & (gap > 0)).sum(axis=0)])[None]
    _, judged_orders, holding = _order_votes(counts, np.arange(len(pair)), len(pair))
    return bool(judged_orders[0] >= 2 and holding[0] > (1 - FLIPPED) * judged_orders[0])


def _sampled(tracks: np.ndarray) -> np.ndarray:
    """Every k-th frame of `tracks`, about CALIBRATION_FRAMES of them (or all)."""
    return tracks[:: max(1, len(tracks) // CALIBRATION_FRAMES)]


def _spread(start: int, stop: int) -> np.ndarray:
    """CALIBRATION_FRAMES frames (or all) spread evenly over `start`-`stop` (stop exclusive)."""
    return np.unique(np.linspace(start, stop - 1, min(stop - start, CALIBRATION_FRAMES)).astype(int))


def _by_swap_cost(state: Labelled, costs: np.ndarray, pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The label `pairs`, those whose exchange raises the network's `costs` of the fragments
    holding them least first (each fragment weighted by its frames)."""
    labelled = np.flatnonzero(state.labels >= 0)
    length = (state.spans[labelled, 1] - state.spans[labelled, 0] + 1).astype(float)
    own = costs[labelled, state.labels[labelled]]
    rise = np.zeros((costs.shape[1],) * 2)  # [a, b]: the cost of a's fragments as b, less as a
    np.add.at(rise, state.labels[labelled], (costs[labelled] - own[:, None]) * length[:, None])
    return sorted(pairs, key=lambda pair: rise[pair[0], pair[1]] + rise[pair[1], pair[0]])


def _handed_pairs(tetrahedra: np.ndarray) -> list[tuple[int, int]]:
    """The label pairs that share one of the tetrahedra (of known handedness)."""
    pairs = {(int(t[i]), int(t[j])) for t in tetrahedra for i, j in combinations(range(4), 2)}
    return sorted(pairs)


def _mirrored(state: Labelled, tetrahedra: np.ndarray, handedness: np.ndarray, a: int, b: int,
              blocks: list[np.ndarray], frames: np.ndarray, tracks: np.ndarray, volume: np.ndarray) -> list[np.ndarray]:
    """The blocks (fragments holding labels a or b, overlapping in time) in which a and b are
    swapped: the tetrahedra that hold both lose their handedness as labelled, and all that hold
    either keep it with the two exchanged. Judged on the `tracks` at `frames` (`CALIBRATION_FRAMES`
    spread over the capture), whose tetrahedra have the volumes `volume`."""
    both = (tetrahedra == a).any(axis=1) & (tetrahedra == b).any(axis=1)
    either = np.flatnonzero((tetrahedra == a).any(axis=1) | (tetrahedra == b).any(axis=1))
    signs, v = handedness[either], volume[:, either]
    judged, agree = np.abs(np.nan_to_num(v)) >= HANDED, np.sign(v) == signs
    mirrored = judged & both[either]
    starts, ends = block_spans(state.spans, blocks)
    first, last = np.searchsorted(frames, starts, side="left"), np.searchsorted(frames, ends, side="right")

    def count(flags: np.ndarray) -> np.ndarray:  # the (frame, tetrahedron) flags in each block's frames
        running = np.concatenate([[0], np.cumsum(flags.sum(axis=1))])
        return running[last] - running[first]

    votes = count(mirrored)
    with np.errstate(invalid="ignore", divide="ignore"):  # blocks without votes are not judged
        mirrored_now = (votes >= VOTES) & (count(agree & mirrored) / votes <= FLIPPED)
    if not mirrored_now.any():  # most pairs: then the two exchanged need not be measured
        return []
    exchanged = tracks.copy()
    exchanged[:, [a, b]] = tracks[:, [b, a]]
    w = volumes(exchanged, tetrahedra[either])
    judged_swapped, agree_swapped = np.abs(np.nan_to_num(w)) >= HANDED, np.sign(w) == signs
    seen_swapped = count(judged_swapped)
    with np.errstate(invalid="ignore", divide="ignore"):
        now = count(agree & judged) / count(judged)
        swapped = np.where(seen_swapped > 0, count(agree_swapped & judged_swapped) / seen_swapped, 0.0)
    chosen = mirrored_now & (swapped >= 1 - FLIPPED / 2) & (swapped > now)
    return [block for block, swap in zip(blocks, chosen) if swap]


@njit(cache=True)
def _hold(tracks, holder, points, frames, slots, m, f):  # pragma: no cover - compiled
    """Label m given to fragment f's points at `slots` of `frames`, or over them taken (f = -1)."""
    for i in range(len(frames)):
        t = frames[i]
        for k in range(3):
            tracks[t, m, k] = points[t, slots[i], k] if f >= 0 else np.nan
        holder[t, m] = f


@njit(cache=True)
def _misfit(points, tracks, holder, frames, slots, f, partners, distance, tolerance, ignore, clip,
            min_checks):  # pragma: no cover - compiled
    """`Labelled.misfit`'s costs, in numpy's order: frame by frame, partner by partner (those of
    `partners` that are none, -1, left out), and their mean as np.mean sums them (`_pairwise_sum`),
    so that the value is the same to the bit."""
    cost = np.empty(len(frames) * len(partners))
    seen = np.zeros(len(partners), dtype=np.bool_)
    n = 0
    for i in range(len(frames)):
        t, j = frames[i], slots[i]
        for k in range(len(partners)):
            b = partners[k]
            if b < 0:
                continue
            held = holder[t, b]
            if np.isnan(tracks[t, b, 0]) or held == f or np.isnan(tolerance[k]):
                continue
            ignored = False
            for other in ignore:
                ignored = ignored or held == other
            if ignored:
                continue
            x, y, z = tracks[t, b, 0] - points[t, j, 0], tracks[t, b, 1] - points[t, j, 1], tracks[t, b, 2] - points[t, j, 2]
            score = (np.sqrt((x * x + y * y) + z * z) - distance[k]) / tolerance[k]
            cost[n] = min(score * score, clip)
            n += 1
            seen[k] = True
    if n < min_checks:
        return 0.0, 0
    return _pairwise_sum(cost, 0, n) / n, seen.sum()


@njit(cache=True)
def _pairwise_sum(values, start, n):  # pragma: no cover - compiled
    """The sum of values[start : start + n] as numpy adds a float64 array: halves (multiples of 8)
    down to blocks of at most 128, each summed in 8 lanes (`_block_sum`); left half + right half."""
    starts, counts, combine = np.empty(256, np.int64), np.empty(256, np.int64), np.empty(256, np.bool_)
    sums, n_sums = np.empty(256), 0
    starts[0], counts[0], combine[0], n_tasks = start, n, False, 1
    while n_tasks:
        n_tasks -= 1
        s, c = starts[n_tasks], counts[n_tasks]
        if combine[n_tasks]:
            sums[n_sums - 2] += sums[n_sums - 1]  # left + right
            n_sums -= 1
        elif c <= 128:
            sums[n_sums] = _block_sum(values, s, c)
            n_sums += 1
        else:  # the left half first, then the right, then their sum
            half = c // 2 - (c // 2) % 8
            for s_, c_, combine_ in ((0, 0, True), (s + half, c - half, False), (s, half, False)):
                starts[n_tasks], counts[n_tasks], combine[n_tasks] = s_, c_, combine_
                n_tasks += 1
    return sums[0]


@njit(cache=True)
def _block_sum(values, start, n):  # pragma: no cover - compiled
    if n < 8:
        total = 0.0
        for i in range(n):
            total += values[start + i]
        return total
    lanes = values[start : start + 8].copy()
    for i in range(8, n - n % 8, 8):
        for k in range(8):
            lanes[k] += values[start + i + k]
    total = ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))
    for i in range(n - n % 8, n):
        total += values[start + i]
    return total

@njit(cache=True)
def _own_misfits(points, ids, frames, slots, labels, tracks, holder, partners, distance, tolerance, clip,
                 min_checks):  # pragma: no cover - compiled
    n, k_max = len(labels), partners.shape[1]
    total, count = np.zeros(n), np.zeros(n, dtype=np.int64)
    seen = np.zeros((n, k_max), dtype=np.bool_)
    for i in range(len(ids)):
        f, t, j = ids[i], frames[i], slots[i]
        if labels[f] >= 0:
            m = labels[f]
            for k in range(k_max):
                b = partners[m, k]
                if b < 0 or np.isnan(tolerance[m, k]) or holder[t, b] < 0 or holder[t, b] == f:
                    continue
                d = np.sqrt((points[t, j, 0] - tracks[t, b, 0]) ** 2 + (points[t, j, 1] - tracks[t, b, 1]) ** 2
                            + (points[t, j, 2] - tracks[t, b, 2]) ** 2)
                z = (d - distance[m, k]) / tolerance[m, k]
                total[f] += min(z * z, clip)
                count[f] += 1
                seen[f, k] = True
    cost, judged = np.zeros(n), np.zeros(n, dtype=np.int64)
    for f in range(n):
        if count[f] >= min_checks:
            cost[f] = total[f] / count[f]
            judged[f] = seen[f].sum()
    return cost, judged


@njit(cache=True)
def _index(points, ids, labels, n_markers):  # pragma: no cover - compiled
    """Labelled trajectories `[F, M, 3]`, the fragment holding each label `[F, M]`, and every
    fragment's frames and slots, fragment by fragment (fragment f's from `start[f]` to `start[f + 1]`)."""
    n_frames, n_slots = ids.shape
    tracks = np.full((n_frames, n_markers, 3), np.nan)
    holder = np.full((n_frames, n_markers), -1)
    start = np.zeros(len(labels) + 1, dtype=np.int64)
    for t in range(n_frames):
        for j in range(n_slots):
            f = ids[t, j]
            if f >= 0:
                start[f + 1] += 1
                if labels[f] >= 0:
                    for k in range(3):  # coordinate by coordinate: a row's slice costs as much again as the whole loop
                        tracks[t, labels[f], k] = points[t, j, k]
                    holder[t, labels[f]] = f
    for f in range(len(labels)):
        start[f + 1] += start[f]
    filled = start[:-1].copy()
    frames, slots = np.empty(start[-1], dtype=np.int64), np.empty(start[-1], dtype=np.int64)
    for t in range(n_frames):
        for j in range(n_slots):
            f = ids[t, j]
            if f >= 0:
                frames[filled[f]], slots[filled[f]] = t, j
                filled[f] += 1
    return tracks, holder, frames, slots, start
