"""The subject's rigid geometry: marker pairs that keep their distance decide the network's labels.

Markers of one segment or cluster plate keep their distance in any movement. Training learns
those pairs (`learn`); labelling calibrates them to the subject from its own labelling
(`calibrate`) and re-decides every fragment against them (`decide`): the network proposes, the
geometry disposes.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from autolabel.tracking import Fragments, Labelling, overlapping_blocks

RIGID_SPREAD = 8.0  # mm: a pair is rigid when its distance varies at most this much (sd) in the median training trial
MAX_DISTANCE = 500.0  # mm: farther pairs carry too little about one marker's place
PARTNERS = 8  # rigid partners kept per marker, the steadiest first
SAMPLE = 400  # training frames per trial that the pairs are measured on
CLIP = 9.0  # a check's cost is its squared z-score, clipped at 3 sd so that one outlier cannot dominate
MIN_CHECKS = 3  # a fragment is judged on at least this many (frame, partner) distances
HANDED = 0.15  # a tetrahedron of rigid markers has a handedness when its normalised volume is at least this
FLIPPED = 0.2  # two labels are swapped when at most this share of their tetrahedra keep their handedness
VOTES = 20  # ... judged on at least this many (frame, tetrahedron) volumes
CANDIDATES = 4  # labels a fragment is judged for: those the network finds nearest
MOVE_FRAMES = 10  # fragments shorter than this are left to the calibrated check (ghosts, mostly)


@dataclass(frozen=True)
class Geometry:
    """Each marker's rigid partners `[M, K]` (-1: none), their mean distance, its spread between
    training subjects and within a trial (mm); and tetrahedra `[T, 4]` of mutually rigid
    markers with their handedness `[T]` (+1 or -1, see `volumes`), the same in every training
    trial: a cluster plate's front and back."""

    partners: np.ndarray
    distance: np.ndarray
    between: np.ndarray
    within: np.ndarray
    tetrahedra: np.ndarray
    handedness: np.ndarray

    def prior(self, scale: float = 1.0) -> "Reference":
        """Distances as the training subjects have them, times the subject's `scale`, with a
        tolerance for a new subject."""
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
        with np.errstate(invalid="ignore"):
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
                    tetrahedra, handedness)


def volumes(points: np.ndarray, tetrahedra: np.ndarray) -> np.ndarray:
    """Normalised signed volumes `[F, T]` of tetrahedra `[T, 4]` (a, b, c, d) in `[F, M, 3]`:
    det(b - a, c - a, d - a) / (|b - a| |c - a| |d - a|), in [-1, 1]; NaN where one is missing."""
    a, b, c, d = (points[:, tetrahedra[:, k]] for k in range(4))
    u, v, w = b - a, c - a, d - a
    det = np.einsum("ftk,ftk->ft", np.cross(u, v), w)
    with np.errstate(invalid="ignore", divide="ignore"):
        return det / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1) * np.linalg.norm(w, axis=-1))


def _handed(trials: list[np.ndarray], partners: np.ndarray, rigid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedra of a marker and three of its partners, all mutually rigid, whose handedness is
    clear (|volume| >= HANDED) and the same in every training trial that has them (two at least)."""
    found = set()
    for m, row in enumerate(partners):
        for b, c, d in combinations(row[row >= 0], 3):
            if rigid[b, c] and rigid[b, d] and rigid[c, d]:
                found.add(tuple(sorted((m, int(b), int(c), int(d)))))
    tetrahedra = np.array(sorted(found), dtype=np.int64).reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        medians = np.array([np.nanmedian(volumes(points[:: max(1, len(points) // SAMPLE)], tetrahedra), axis=0)
                            for points in trials]).reshape(len(trials), len(tetrahedra))
    seen = ~np.isnan(medians)
    sign = np.sign(np.nan_to_num(medians))
    clear = np.where(seen, np.abs(np.nan_to_num(medians)) >= HANDED, True).all(axis=0)
    agreed = (np.abs(np.where(seen, sign, 0).sum(axis=0)) == seen.sum(axis=0)) & (seen.sum(axis=0) >= 2)
    keep = clear & agreed
    return tetrahedra[keep], np.where(seen, sign, 0).sum(axis=0)[keep].clip(-1, 1).astype(np.int64)


def calibrate(geometry: Geometry, tracks: np.ndarray) -> Reference:
    """The pairs' distances in this subject, from its labelled trajectories `[F, M, 3]`.

    A pair is calibrated when it is about as steady as in training and within the training
    subjects' range; the others are not judged on (NaN).
    """
    sample = tracks[:: max(1, len(tracks) // 1000)]
    distance, tolerance = np.full(geometry.distance.shape, np.nan), np.full(geometry.distance.shape, np.nan)
    for m, k in zip(*np.nonzero(geometry.partners >= 0)):
        d = np.linalg.norm(sample[:, m] - sample[:, geometry.partners[m, k]], axis=-1)
        d = d[~np.isnan(d)]
        if len(d) < 20:
            continue
        median = float(np.median(d))
        spread = 1.4826 * float(np.median(np.abs(d - median)))
        steady = spread <= 2 * geometry.within[m, k] + 2.0
        usual = abs(median - geometry.distance[m, k]) <= 3 * geometry.between[m, k] + 10.0
        if steady and usual:
            distance[m, k] = median
            tolerance[m, k] = max(1.5 * spread, geometry.within[m, k], 2.0) + 1.0
    return Reference(geometry.partners, distance, tolerance)


class Labelled:
    """The labelled trajectories `[F, M, 3]` and which fragment holds each label in each frame."""

    def __init__(self, fragments: Fragments, labels: np.ndarray, n_markers: int):
        self.points = points = fragments.points
        self.tracks = np.full((len(points), n_markers, 3), np.nan)
        self.holder = np.full((len(points), n_markers), -1)
        frames, slots = np.nonzero(fragments.ids >= 0)
        self.where = {}  # fragment -> (frames, slots)
        ids = fragments.ids[frames, slots]
        order = np.argsort(ids, kind="stable")
        bounds = np.flatnonzero(np.diff(ids[order])) + 1
        for chunk in np.split(order, bounds):
            if len(chunk):
                self.where[int(ids[chunk[0]])] = (frames[chunk], slots[chunk])
        for f in np.flatnonzero(labels >= 0):
            self.put(f, int(labels[f]))

    def put(self, f: int, m: int) -> None:
        frames, slots = self.where[f]
        self.tracks[frames, m] = self.points[frames, slots]
        self.holder[frames, m] = f

    def take(self, f: int, m: int) -> None:
        frames, _ = self.where[f]
        self.tracks[frames, m] = np.nan
        self.holder[frames, m] = -1

    def misfit(self, f: int, m: int, reference: Reference, ignore: tuple[int, ...] = (),
               within: tuple[int, int] | None = None, sample: int = 40) -> tuple[float, int]:
        """Mean clipped squared z-score of fragment f's distances to marker m's partners, and the
        number of partners it was measured against (0 with fewer than MIN_CHECKS distances).

        Partners held by the fragments `ignore` (and by f itself) are left out; `within`
        (start, stop) limits the frames.
        """
        frames, slots = self.where[f]
        if within is not None:
            keep = (frames >= within[0]) & (frames < within[1])
            frames, slots = frames[keep], slots[keep]
            if not len(frames):
                return 0.0, 0
        pick = np.linspace(0, len(frames) - 1, min(len(frames), sample)).astype(int)
        frames, slots = frames[pick], slots[pick]
        partners = reference.partners[m]
        keep = partners >= 0
        partners = partners[keep]
        if not len(partners):
            return 0.0, 0
        others = self.tracks[frames][:, partners]  # [T, K, 3]
        held = self.holder[frames][:, partners]
        valid = ~np.isnan(others[..., 0]) & ~np.isin(held, (f, *ignore)) & ~np.isnan(reference.tolerance[m, keep])
        d = np.linalg.norm(others - self.points[frames, slots][:, None], axis=-1)
        z = (d - reference.distance[m, keep]) / reference.tolerance[m, keep]
        cost = np.minimum(z[valid] ** 2, CLIP)
        if len(cost) < MIN_CHECKS:
            return 0.0, 0
        return float(cost.mean()), int(valid.any(axis=0).sum())


BAD = 4.0  # mean squared z-score above which a fragment's label breaks the subject's geometry
GOOD = 1.5  # ... and below which a label fits it


def decide(fragments: Fragments, labelling: Labelling, costs: np.ndarray, geometry: Geometry,
           reject: float) -> Labelling:
    """The labelling re-decided against the subject's rigid geometry.

    First, a label held by a fragment that the training subjects' distances fit much worse than
    an unlabelled fragment seen at the same time (a marker the set lacks, a lingering ghost)
    passes to that one. Then the pairs are calibrated to this subject, and a fragment whose
    label breaks them takes a free label that fits, or none; an unlabelled fragment takes the
    one free label that fits it, when the network finds it plausible (cost within `reject`).
    Where the geometry can judge a labelled fragment, its fit is the fragment's confidence.
    """
    labels, confidence, span = labelling.labels.copy(), labelling.confidence.copy(), fragments.spans
    state = Labelled(fragments, labels, geometry.partners.shape[0])
    length = span[:, 1] - span[:, 0]

    def free(f: int, m: int, apart: int = -1) -> bool:
        frames = state.where[f][0]
        return bool(np.isin(state.holder[frames, m], (-1, f, apart)).all())

    def move(f: int, m: int) -> None:
        if labels[f] >= 0:
            state.take(f, int(labels[f]))
        labels[f] = m
        if m >= 0:
            state.put(f, m)

    own_subject = calibrate(geometry, state.tracks)
    ratio = own_subject.distance / geometry.distance
    prior = geometry.prior(float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else 1.0)
    nearest = np.argsort(costs, axis=1, kind="stable")[:, :CANDIDATES]
    # the best move first: one that fits well may free the label another needs
    for _ in range(geometry.partners.shape[0]):
        moves = []
        for g in np.flatnonzero(length + 1 >= MOVE_FRAMES):
            for m in nearest[g][(costs[g, nearest[g]] <= reject) & (nearest[g] != labels[g])]:
                fit, n = state.misfit(g, m, prior)
                if n < 2 or fit >= GOOD:
                    continue
                now = BAD  # what g's present state costs: unlabelled, or its label's misfit
                if labels[g] >= 0:
                    now, n_now = state.misfit(g, int(labels[g]), prior)
                    if n_now < 2 or now <= GOOD or fit >= 0.5 * now:
                        continue
                holders = np.unique(state.holder[state.where[g][0], m])
                holders = holders[holders >= 0]
                if len(holders) > 1:
                    continue
                loss = 0.0
                if len(holders):  # the label is held: only a holder that breaks the geometry gives it up
                    f = int(holders[0])
                    common = (max(span[f, 0], span[g, 0]), min(span[f, 1], span[g, 1]) + 1)
                    held, n_held = state.misfit(f, m, prior, (g,), common)
                    if n_held < 2 or held <= GOOD or fit >= held / 4 or not free(g, m, f):
                        continue
                    loss = -held
                moves.append((now - fit - loss, int(g), m, int(holders[0]) if len(holders) else -1))
        if not moves:
            break
        _, g, m, f = max(moves)
        if f >= 0:
            move(f, -1)
        move(g, m)
    for a, b in _handed_pairs(geometry):  # a whole-trial swap keeps every distance but flips handedness
        members = np.flatnonzero((labels == a) | (labels == b))
        for block in overlapping_blocks(span, members):
            if _flipped(state, geometry, a, b, span[block, 0].min(), span[block, 1].max() + 1):
                for f in block:
                    state.take(f, int(labels[f]))
                labels[block] = np.where(labels[block] == a, b, a)
                for f in block:
                    state.put(f, int(labels[f]))
    for _ in range(2):
        reference = calibrate(geometry, state.tracks)
        for f in np.argsort(-length, kind="stable"):
            m = labels[f]
            if m >= 0:
                cost, n = state.misfit(f, m, reference)
                if not n or cost <= BAD:
                    continue
                move(f, -1)
            best = _best_label(state, f, reference, nearest[f][costs[f, nearest[f]] <= reject], free)
            if best is not None:
                move(f, best)
        reference = calibrate(geometry, state.tracks)
    for f in np.flatnonzero(labels >= 0):
        cost, n = state.misfit(f, int(labels[f]), reference)
        if n and cost > BAD:  # it breaks the calibrated geometry still: better missing than wrong
            move(f, -1)
        elif n:  # where the geometry can judge, its fit is the confidence
            confidence[f] = float(np.clip(1 - cost / BAD, 0, 1))
    return Labelling(labels, confidence)


def _best_label(state: Labelled, f: int, reference: Reference, candidates: np.ndarray, free) -> int | None:
    """The one free label among `candidates` that fits fragment f (misfit at most GOOD, any other
    over BAD), or None."""
    fits = []
    for m in candidates:
        if free(f, m):
            cost, n = state.misfit(f, int(m), reference)
            if n:
                fits.append((cost, int(m)))
    fits.sort()
    if fits and fits[0][0] <= GOOD and (len(fits) == 1 or fits[1][0] > BAD):
        return fits[0][1]
    return None


def _handed_pairs(geometry: Geometry) -> list[tuple[int, int]]:
    """The label pairs that share a tetrahedron of known handedness."""
    pairs = {(int(t[i]), int(t[j])) for t in geometry.tetrahedra for i, j in combinations(range(4), 2)}
    return sorted(pairs)


def _flipped(state: Labelled, geometry: Geometry, a: int, b: int, start: int, stop: int) -> bool:
    """Whether labels a and b are swapped over `[start, stop)`: the tetrahedra that hold them
    lose their handedness as labelled and keep it with the two exchanged."""
    both = (geometry.tetrahedra == a).any(axis=1) & (geometry.tetrahedra == b).any(axis=1)
    either = np.flatnonzero((geometry.tetrahedra == a).any(axis=1) | (geometry.tetrahedra == b).any(axis=1))
    frames = np.unique(np.linspace(start, stop - 1, min(stop - start, 100)).astype(int))
    tracks = state.tracks[frames]
    exchanged = tracks.copy()
    exchanged[:, [a, b]] = tracks[:, [b, a]]

    def kept(points: np.ndarray) -> tuple[float, float]:
        v = volumes(points, geometry.tetrahedra[either])
        judged = np.abs(np.nan_to_num(v)) >= HANDED / 2
        agree = np.sign(v) == geometry.handedness[either]
        mirrored = judged & both[either]
        return (agree[mirrored].mean() if mirrored.sum() >= VOTES else 1.0), (agree[judged].mean() if judged.any() else 0.0)

    as_labelled, now = kept(tracks)
    _, swapped = kept(exchanged)
    return bool(as_labelled <= FLIPPED and swapped >= 1 - FLIPPED / 2 and swapped > now)
