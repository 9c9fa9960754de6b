"""Audit of labelled trials: two labels swapped for a whole trial or over part of one.

Manual labels carry mistakes, and a model trained on them learns them. Every trial is checked
against the others. The rigid pairs are learned from all the trials (`geometry.learn`: medians
over trials, so one trial's mistake cannot hide a pair); each trial's distances between rigid
partners are then compared with what the other trials say, the trial left out: the median
distances in the subject's other trials (cross-trial consistency), confirmed by the other trials'
distances scaled to this subject (the segment geometry), which alone judge a subject's only trial.
Two labels are reported as swapped over the frames in which exchanging them mends the distances
of both to their partners: a whole-trial swap shows as the trial's distances matching the other
label's in the subject's other trials, a swap over part of a trial as distance breaks that the
exchange mends. Swaps found are undone in the references and every trial is audited again. Then, subject by
subject, a cluster labelled as its own mirror image (a plate's front and back, or two wrist
markers, whose distances are nearly the same either way) shows as tetrahedra of rigid markers
whose handedness is the opposite of the subject's other trials, over the whole trial or over a
run of its frames: a plate cannot turn into its mirror image. The labels are reported swapped
in the pairs that restore the handedness and keep the distances.
"""
from __future__ import annotations

import dataclasses

import warnings
from dataclasses import dataclass
from itertools import combinations
from typing import TypedDict

import numpy as np
from autolabel.jit import njit

from autolabel.geometry import (CLIP, HANDED, HANDED_FRAMES, SAMPLE, Geometry, Reference, learn, partnered, segments,
                                volumes)
from autolabel.intervals import runs
from autolabel.trial import Trial

# Misfits are mean squared z-scores of distances to rigid partners (clipped, see geometry.CLIP).
SUSPECT = 2.0  # a label misfit above this in a frame is a suspect there
GAIN = 1.5  # exchanging two labels must lower the misfit of their checks by more than this,
CONTRAST = 2.5  # ... to at most 1 / CONTRAST of the misfit as labelled,
GOOD = 1.5  # ... and to at most GOOD, or FLOOR times the misfit of their checks in the rest of the trial
FLOOR = 1.5
MIN_BREAK = 20.0  # mm: ... and their distances as labelled must be this far off somewhere (a pair that the
# partners' distances hardly tell apart, such as two wrist markers, is not judged)
MARGIN = 1.0  # a frame is against the exchange when it raises the misfit by more than this
MIN_FRAMES = 5  # the fewest frames a reported swap covers
MIN_CHECKS = 3  # distances a frame is judged on, at least
SCREENED = 100  # frames, at most, on which the candidates for a suspect's other label are screened
CANDIDATES = 4  # labels tried as the other of a pair, those that fit the breaking label's place best
PASSES = 3  # audits of every trial at most, each against the others as corrected by the one before
SAME_SUBJECT = 3.0  # mm added to the within-trial spread when the subject's other trials are the reference
MIRROR_VOLUME = 0.02  # a tetrahedron's handedness counts where its median normalised volume is at least this
# (a thigh plate with its knee marker: 0.03-0.07 on opencap subjectA)
MIRROR_AGREED = 0.75  # ... and at least this share of the subject's other trials that count (three or more) agree on it
MIRROR_DISTANCE = 5.0  # mm: the swapped labels keep the distances, each pair's median within this of as labelled


class Finding(TypedDict):
    """Two labels that look swapped in a trial over frames `start` to `stop` (0-based,
    exclusive), with the evidence in words and numbers."""

    trial: str
    labels: list[str]
    start: int
    stop: int
    evidence: str


@dataclass(frozen=True)
class Swap:
    """Labels a and b (indices) exchanged over frames start to stop; the mean misfit of their
    checks as labelled and exchanged, the number of checks, the total gain and the largest
    break of a distance (mm)."""

    a: int
    b: int
    start: int
    stop: int
    labelled: float
    exchanged: float
    checks: int
    gain: float
    broken: float


def audit(trials: list[Trial]) -> list[Finding]:
    """Suspected swaps in `trials` (labelled; `subject` set where known, else each trial is its
    own subject), trial by trial in the order given."""
    if len(trials) < 2:
        return []
    markers = list(dict.fromkeys(label for trial in trials for label in trial.labels))
    points = [trial.positions(markers) for trial in trials]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pairs of markers that some trials lack
        geometry = learn(points)
    subjects = [trial.subject or f"trial {i}" for i, trial in enumerate(trials)]
    found: list[list[Swap]] = [[] for _ in trials]
    for _ in range(PASSES):
        # the references come from the other trials as corrected by the findings so far
        corrected = [_exchange(p, swaps) for p, swaps in zip(points, found)]
        medians = [_median_distances(p, geometry.partners) for p in corrected]
        before, found = found, []
        for i in range(len(trials)):
            same = [j for j in range(len(trials)) if j != i and subjects[j] == subjects[i]]
            geometric = _scaled(geometry, medians, i)
            reference = _same_subject(geometry, medians, same) if same else geometric
            found.append(_swaps(points[i], reference, geometric if same else None))
        if _pairs(found) == _pairs(before):
            break
    findings = [Finding(trial=trial.name, labels=[markers[swap.a], markers[swap.b]], start=swap.start,
                        stop=swap.stop, evidence=_evidence(markers, swap, subjects[i], subjects.count(subjects[i]) > 1))
                for i, trial in enumerate(trials) for swap in found[i]]
    corrected = [_exchange(p, swaps) for p, swaps in zip(points, found)]
    for i, pairs in enumerate(_mirrors(corrected, subjects, geometry)):
        for a, b, start, stop, evidence in pairs:
            findings.append(Finding(trial=trials[i].name, labels=[markers[a], markers[b]], start=start,
                                    stop=stop, evidence=evidence))
    return findings


Mirrored = tuple[int, int, int, int, str]  # labels a and b swapped from frame start to stop, and why


def _mirrors(points: list[np.ndarray], subjects: list[str], geometry: Geometry) -> list[list[Mirrored]]:
    """Per trial, the label pairs (a, b, start, stop, evidence) of clusters labelled as their
    mirror image, in the whole trial or in runs of frames (`_mirrored_runs`): the swaps, within
    the markers of the tetrahedra whose handedness is the opposite of the subject's other
    trials, that give every tetrahedron among those markers the handedness of the others and
    keep the distances of the rigid pairs among them (`MIRROR_DISTANCE`)."""
    rigid = partnered(geometry.partners)
    mutual = rigid & rigid.T
    tetrahedra = np.array(sorted({q for group in segments(geometry.partners) for q in combinations(sorted(group), 4)}),
                          dtype=np.int64).reshape(-1, 4)  # every four mutual partners lie in one segment
    sampled = [volumes(p[:: max(1, len(p) // SAMPLE)], tetrahedra).reshape(-1, len(tetrahedra)) for p in points]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # markers a trial lacks
        handedness = np.array([np.nanmedian(v, axis=0) for v in sampled]).reshape(len(points), len(tetrahedra))
    distances = [_typical_distances(p) for p in points]
    clear = np.abs(np.nan_to_num(handedness)) >= MIRROR_VOLUME
    sign = np.sign(np.nan_to_num(handedness)) * clear
    # frame by frame, a tetrahedron keeps its trial's handedness clearly (geometry.HANDED) in all
    # but HANDED_FRAMES of the frames that see it: a forearm's elbow and wrist markers, not a trunk's
    steady = np.array([((np.abs(np.nan_to_num(v)) >= HANDED) & (np.sign(v) == s)).sum(axis=0)
                       >= (1 - HANDED_FRAMES) * (~np.isnan(v)).sum(axis=0) for v, s in zip(sampled, sign)])
    out: list[list[Mirrored]] = []
    for i, subject in enumerate(subjects):
        others = [j for j in range(len(points)) if j != i and subjects[j] == subject]
        counted, votes = clear[others].sum(axis=0), sign[others].sum(axis=0)
        majority = (counted + np.abs(votes)) / 2  # the trials of the more common handedness
        agreed = (counted >= 3) & (majority >= MIRROR_AGREED * counted)
        expected = np.sign(votes) * agreed
        odd = agreed & clear[i] & (sign[i] == -expected)
        steady_agreed = (steady[others] & (sign[others] == expected)).sum(axis=0)
        framewise = agreed & (steady_agreed >= MIRROR_AGREED * counted)  # judged frame by frame too
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # pairs that the other trials lack
            typical = np.nanmedian([distances[j] for j in others], axis=0) if others else None
        found: list[Mirrored] = []
        stretches = [(0, len(points[i]), odd, "")] if odd.any() else []
        stretches += _mirrored_runs(points[i], tetrahedra, np.where(framewise & ~odd, expected, 0))
        for start, stop, flipped, where in stretches:
            near = np.isin(tetrahedra, tetrahedra[flipped].ravel()).sum(axis=1) >= 3  # and those sharing a face with them
            cluster = sorted(set(tetrahedra[near].ravel().tolist()))
            if where:  # part of a trial: its distances and clear handedness as in the rest of the trial
                rest = np.delete(points[i], np.arange(start, stop), axis=0)
                swaps = _mirror_swaps(points[i][start:stop], cluster, tetrahedra, expected, mutual,
                                      _typical_distances(rest), HANDED)
            else:
                swaps = _mirror_swaps(points[i], cluster, tetrahedra, expected, mutual, typical)
            evidence = (f"{where}the handedness of {int(flipped.sum())} tetrahedra of rigid markers is the opposite of "
                        f"subject {subject}'s other trials (a plate cannot turn into its mirror image); swapped, it "
                        f"agrees and no rigid distance moves more than {MIRROR_DISTANCE:.0f} mm farther from "
                        f"{'the rest of the trial' if where else 'those trials'}'")
            found += [(a, b, start, stop, evidence) for a, b in swaps
                      if not any(f[:2] == (a, b) and f[2] < stop and start < f[3] for f in found)]
        out.append(found)
    return out


def _mirrored_runs(points: np.ndarray, tetrahedra: np.ndarray,
                   expected: np.ndarray) -> list[tuple[int, int, np.ndarray, str]]:
    """Runs of MIN_FRAMES frames or more (start, stop, the tetrahedra flipped `[T]`, in words) in
    which tetrahedra of an `expected` handedness (+1 or -1; 0: none) have the other, frame by
    frame, where their normalised volume is at least `geometry.HANDED`: two labels swapped over
    part of a trial (opencap subjectA's radial and ulnar styloids, in a third of a drop jump).
    Frames that judge neither way (a marker missing, a thin volume) do not break a run."""
    judged = np.flatnonzero(expected != 0)
    if not len(judged):
        return []
    volume = volumes(points, tetrahedra[judged])
    clear = np.abs(np.nan_to_num(volume)) >= HANDED
    vote = np.where(clear, np.where(np.sign(volume) == expected[judged], 1, -1), 0)  # [F, T]: +1 agrees, -1 flipped
    out = []
    for k, t in enumerate(judged):
        frames = np.flatnonzero(vote[:, k])
        for start, stop in zip(*runs(vote[frames, k] < 0)):  # runs among the frames that judge
            first, last = frames[start], frames[stop - 1] + 1
            if stop - start >= MIN_FRAMES and (first > 0 or last < len(points)):
                flipped = np.zeros(len(tetrahedra), dtype=bool)
                flipped[t] = True
                out.append((int(first), int(last), flipped, f"in frames {first}-{last - 1}, "))
    return out


def _mirror_swaps(points: np.ndarray, cluster: list[int], tetrahedra: np.ndarray, expected: np.ndarray,
                  mutual: np.ndarray, typical: np.ndarray, thin: float = 0.0) -> list[tuple[int, int]]:
    """The fewest disjoint swaps among the `cluster`'s labels after which every tetrahedron of
    its markers has the `expected` handedness (where known; those whose median normalised volume
    is under `thin` are not judged) and no rigid pair among them lies more than MIRROR_DISTANCE
    farther from its `typical` distance than as labelled (a mirror image keeps the distances);
    none if no such swaps exist."""
    inside = np.isin(tetrahedra, cluster).all(axis=1) & (expected != 0)
    pairs = [(a, b) for a, b in combinations(cluster, 2)]
    sample = points[:: max(1, len(points) // SAMPLE)]
    rigid = mutual[np.ix_(cluster, cluster)]

    def judge(order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tetrahedra's median volumes and the rigid pairs' distance from `typical`, labels in `order`."""
        swapped = sample[:, order]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            volume = np.nanmedian(volumes(swapped, tetrahedra[inside]), axis=0)
            d = np.nanmedian(np.linalg.norm(swapped[:, cluster, None] - swapped[:, None, cluster], axis=-1), axis=0)
        return volume, np.abs(d - typical[np.ix_(cluster, cluster)])[rigid]

    allowed = np.nan_to_num(judge(np.arange(points.shape[1]))[1]) + MIRROR_DISTANCE
    for n in range(1, len(cluster) // 2 + 1):
        for swaps in combinations(pairs, n):
            if len({m for pair in swaps for m in pair}) < 2 * n:
                continue  # not disjoint
            order = np.arange(points.shape[1])
            for a, b in swaps:
                order[a], order[b] = b, a
            volume, off = judge(order)
            judged = ~(np.abs(volume) < thin)  # NaN, a marker missing, is judged: and fails
            if (np.sign(volume) == expected[inside])[judged].all() and not (off > allowed).any():
                return [(int(a), int(b)) for a, b in swaps]
    return []


def corrected(trial: Trial, findings: list[Finding]) -> Trial:
    """The trial with the two labels of each of its findings exchanged over the finding's frames."""
    points = trial.points.copy()
    index = {label: i for i, label in enumerate(trial.labels)}
    for finding in findings:
        if finding["trial"] == trial.name:
            a, b = (index[label] for label in finding["labels"])
            points[finding["start"] : finding["stop"], [a, b]] = points[finding["start"] : finding["stop"], [b, a]]
    return dataclasses.replace(trial, points=points)


def _pairs(found: list[list[Swap]]) -> list[list[tuple[int, int, int, int]]]:
    return [[(s.a, s.b, s.start, s.stop) for s in swaps] for swaps in found]


def _exchange(points: np.ndarray, swaps: list[Swap]) -> np.ndarray:
    """The positions with each swap undone."""
    points = points.copy()
    for s in swaps:
        points[s.start : s.stop, [s.a, s.b]] = points[s.start : s.stop, [s.b, s.a]]
    return points


def _distances(points: np.ndarray, partners: np.ndarray) -> np.ndarray:
    """Each marker's distance to each of its partners `[F, M, K]` (NaN: none or missing)."""
    d = np.linalg.norm(points[:, :, None] - points[:, np.maximum(partners, 0)], axis=-1)
    d[:, partners < 0] = np.nan
    return d


def _typical_distances(points: np.ndarray) -> np.ndarray:
    """The median distance between every two markers `[M, M]` over SAMPLE frames of `points`."""
    sample = points[:: max(1, len(points) // SAMPLE)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # markers the trial lacks
        return np.nanmedian(np.linalg.norm(sample[:, :, None] - sample[:, None], axis=-1), axis=0)


def _median_distances(points: np.ndarray, partners: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # markers the trial lacks
        return np.nanmedian(_distances(points[:: max(1, len(points) // SAMPLE)], partners), axis=0)


def _same_subject(geometry: Geometry, medians: list[np.ndarray], same: list[int]) -> Reference:
    """What a trial's partner distances should be by the subject's other trials `same`: their medians."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pairs no other trial has
        distance = np.nanmedian([medians[j] for j in same], axis=0)
    return Reference(geometry.partners, distance, geometry.within + SAME_SUBJECT)


def _scaled(geometry: Geometry, medians: list[np.ndarray], i: int) -> Reference:
    """What trial i's partner distances should be by all the other trials: their medians, scaled
    to trial i (its median ratio to them), with the tolerance for another subject."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        others = np.nanmedian([m for j, m in enumerate(medians) if j != i], axis=0)
        scale = float(np.nanmedian(medians[i] / others))
    scale = scale if np.isfinite(scale) else 1.0
    return Reference(geometry.partners, scale * others, geometry.prior(scale).tolerance)


def _misfits(points: np.ndarray, reference: Reference, rows: np.ndarray, order: np.ndarray | None = None) -> np.ndarray:
    """Clipped squared z-scores `[F, len(rows), K]` of the rows' distances to their partners (NaN:
    none, or not judged); `order[m]` is the point that label m stands for (default: its own)."""
    at = np.arange(points.shape[1]) if order is None else order
    return np.minimum(_squared_z(points, at, rows, reference.partners, reference.distance, reference.tolerance),
                      CLIP)


@njit(cache=True)
def _squared_z(points, at, rows, partners, distance, tolerance):  # pragma: no cover - compiled
    out = np.full((points.shape[0], len(rows), partners.shape[1]), np.nan)
    for f in range(points.shape[0]):
        for i in range(len(rows)):
            m = rows[i]
            p = points[f, at[m]]
            for k in range(partners.shape[1]):
                b = partners[m, k]
                if b >= 0:
                    q = points[f, at[b]]
                    d = np.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2)
                    out[f, i, k] = ((d - distance[m, k]) / tolerance[m, k]) ** 2
    return out


def _swaps(points: np.ndarray, reference: Reference, check: Reference | None) -> list[Swap]:
    """Every swap found against `reference`, in order of start; each found, the clearest first,
    is undone before the next is looked for. With `check`, a second reference, a swap is kept
    only where exchanging the two does not fit that one worse."""
    found: list[Swap] = []
    now, everyone = points, np.arange(points.shape[1])
    own = _own_misfits(now, reference, everyone)
    for _ in range(points.shape[1]):
        swaps = [s for a, b in _candidate_pairs(now, reference, own) for s in _swapped_runs(now, reference, a, b)]
        swaps = [s for s in swaps if check is None or _confirmed(now[s.start : s.stop], check, s.a, s.b)]
        if not swaps:
            break
        found.append(max(swaps, key=lambda s: s.gain))
        now = _exchange(points, found)
        own[found[-1].start : found[-1].stop] = _own_misfits(now[found[-1].start : found[-1].stop], reference, everyone)
    return sorted(found, key=lambda s: (s.start, s.a, s.b))


def _own_misfits(points: np.ndarray, reference: Reference, rows: np.ndarray) -> np.ndarray:
    """Each label's mean misfit `[F, len(rows)]` to its partners, as labelled."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # labels not judged
        return np.nanmean(_misfits(points, reference, rows), axis=2)


def _candidate_pairs(points: np.ndarray, reference: Reference, own: np.ndarray) -> set[tuple[int, int]]:
    """Pairs (a, b), a < b: one is a suspect (`own` misfit above SUSPECT) in MIN_FRAMES frames or
    more, and the other is among the CANDIDATES labels whose points fit its partners best in
    those frames, better than its own."""
    pairs = set()
    for a in np.flatnonzero((own > SUSPECT).sum(axis=0) >= MIN_FRAMES):
        keep = (reference.partners[a] >= 0) & ~np.isnan(reference.tolerance[a])
        suspect = own[:, a] > SUSPECT
        frames = np.flatnonzero(suspect)
        sample = points[frames[:: max(1, len(frames) // SCREENED)]]  # [T, M, 3]: each point tried as label a
        partners = reference.partners[a, keep]
        d = np.linalg.norm(sample[:, :, None] - sample[:, None, partners], axis=-1)  # [T, M, K]
        mine = partners[None] == np.arange(points.shape[1])[:, None]  # point b tried as a: its partner b is at a's point
        d[:, mine] = np.linalg.norm(sample[:, partners] - sample[:, [a]], axis=-1)[:, np.nonzero(mine)[1]]
        z = np.minimum(((d - reference.distance[a, keep]) / reference.tolerance[a, keep]) ** 2, CLIP)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            fit = np.nan_to_num(np.nanmean(z, axis=(0, 2)), nan=np.inf)
        fit[a] = np.inf
        for b in np.argsort(fit, kind="stable")[:CANDIDATES]:
            if fit[b] < own[suspect, a].mean():
                pairs.add((int(min(a, b)), int(max(a, b))))
    return pairs


def _pair_misfits(points: np.ndarray, reference: Reference, a: int, b: int) -> tuple[np.ndarray, ...]:
    """Per frame, the number of checks that involve label a or b (their distances to their
    partners, and their partners' to them) and the sums of their misfits as labelled and with
    the two exchanged; frames missing either are not judged."""
    partners = reference.partners
    rows = np.flatnonzero(np.isin(np.arange(len(partners)), (a, b)) | np.isin(partners, (a, b)).any(axis=1))
    involved = np.isin(rows, (a, b))[:, None] | np.isin(partners[rows], (a, b))  # [R, K]
    exchanged = np.arange(points.shape[1])
    exchanged[[a, b]] = b, a
    as_labelled, swapped = _misfits(points, reference, rows), _misfits(points, reference, rows, exchanged)
    valid = involved[None] & ~np.isnan(as_labelled) & ~np.isnan(swapped)
    valid &= ~np.isnan(points[:, [a, b], 0]).any(axis=1)[:, None, None]
    total = lambda m: np.where(valid, m, 0).sum(axis=(1, 2))  # noqa: E731
    return valid.sum(axis=(1, 2)), total(as_labelled), total(swapped)


def _swapped_runs(points: np.ndarray, reference: Reference, a: int, b: int) -> list[Swap]:
    """The runs of frames in which exchanging labels a and b mends the checks that involve them:
    exchanged they fit the reference far better (by GAIN, and CONTRAST times) and well (at most
    GOOD, or FLOOR times what the two labels' checks cost in the rest of the trial). A run is a
    stretch without a frame that the exchange makes clearly worse (by MARGIN), trimmed to the
    frames it makes better: where the two pass close by, exchanging them changes little."""
    count, lab, swp = _pair_misfits(points, reference, a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.where(count >= MIN_CHECKS, (lab - swp) / count, 0.0)
    out = []
    for start, stop in zip(*runs(gain >= -MARGIN)):
        better = np.flatnonzero(gain[start:stop] > 0)
        if not len(better):
            continue
        start, stop = start + better[0], start + better[-1] + 1
        n = count[start:stop].sum()
        labelled, fixed = lab[start:stop].sum() / n, swp[start:stop].sum() / n
        rest = np.r_[0:start, stop:len(count)]
        floor = lab[rest].sum() / count[rest].sum() if count[rest].sum() >= MIN_FRAMES * MIN_CHECKS else 0.0
        if (stop - start >= MIN_FRAMES and labelled - fixed > GAIN and fixed <= labelled / CONTRAST
                and fixed <= max(GOOD, FLOOR * floor)
                and (broken := _broken(points[start:stop], reference, a, b)) >= MIN_BREAK):
            out.append(Swap(a, b, int(start), int(stop), float(labelled), float(fixed), int(n),
                            float(lab[start:stop].sum() - swp[start:stop].sum()), broken))
    return out


def _confirmed(points: np.ndarray, check: Reference, a: int, b: int) -> bool:
    """Whether exchanging a and b fits `check` no worse than as labelled over these frames."""
    _, lab, swp = _pair_misfits(points, check, a, b)
    return swp.sum() <= lab.sum()


def _broken(points: np.ndarray, reference: Reference, a: int, b: int) -> float:
    """The largest break (mm, median over the frames) of a's or b's distances to their partners."""
    rows = np.array([a, b])
    partners = reference.partners[rows]
    d = np.linalg.norm(points[:, rows, None] - points[:, np.maximum(partners, 0)], axis=-1)
    d[:, partners < 0] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        off = np.abs(np.nanmedian(d, axis=0) - reference.distance[rows])
    off[np.isnan(reference.tolerance[rows])] = np.nan
    return float(np.nanmax(off)) if np.isfinite(off).any() else 0.0


def _evidence(markers: list[str], swap: Swap, subject: str, same: bool) -> str:
    source = f"subject {subject}'s other trials" if same else "the other trials, scaled to this subject"
    return (f"{markers[swap.a]} and {markers[swap.b]} fit {source} only exchanged: as labelled their distances "
            f"to their rigid partners are off by up to {swap.broken:.0f} mm; misfit {swap.labelled:.1f} as "
            f"labelled, {swap.exchanged:.1f} exchanged (mean squared z of {swap.checks} distances)")
