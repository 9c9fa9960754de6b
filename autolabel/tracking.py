"""Autotracking: fragments by frame-to-frame rectification, sections and seeds, fragment labels."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from autolabel.jit import njit

from autolabel.assignment import linear_sum_assignment
from autolabel.intervals import runs
from autolabel.normalise import centroids

UNREACHABLE = 1e9


@dataclass(frozen=True)
class Fragments:
    """A capture's points `[F, N, 3]` joined into fragments: the fragment id of every slot
    `[F, N]` (-1: no point) and every fragment's first and last frame `spans` `[fragments, 2]`."""

    points: np.ndarray
    ids: np.ndarray
    spans: np.ndarray

    def trajectories(self, labelling: "Labelling", n_markers: int) -> np.ndarray:
        """Marker trajectories `[F, M, 3]` from the fragments' labels (NaN where a marker has no point)."""
        return _trajectories(self.points, self.ids, labelling.labels, n_markers)


@dataclass(frozen=True)
class Labelling:
    """A label for every fragment (-1: none) and how sure it is (0-1)."""

    labels: np.ndarray
    confidence: np.ndarray

    def floored(self, level: float) -> "Labelling":
        """The labelling without the labels whose confidence is below `level`."""
        return Labelling(np.where(self.confidence >= level, self.labels, -1), self.confidence)


@dataclass(frozen=True)
class Seeding:
    """The capture's sections (stop exclusive), each section's seed frame, and the frames
    `trusted` `[F]` that are about as complete as the network's training frames."""

    sections: list[tuple[int, int]]
    seeds: list[int]
    trusted: np.ndarray

    def alive(self, fragments: Fragments, counts: np.ndarray) -> list[np.ndarray]:
        """The fragments alive at each trusted seed, the fullest seed frame first."""
        order = sorted((seed for seed in self.seeds if self.trusted[seed]), key=lambda seed: -counts[seed])
        return [np.unique(fragments.ids[seed][fragments.ids[seed] >= 0]) for seed in order]


def track(points: np.ndarray, estimates: np.ndarray, gate: float, margin: float) -> Fragments:
    """The capture's fragments: `link` with `gate`, twice that for guessed motion."""
    ids = link(points, estimates, gate, 2 * gate, margin)
    return Fragments(points, ids, spans(ids))


def seeding(counts: np.ndarray, n_markers: int, hide_fraction: float) -> Seeding:
    """Sections at minima of the point count `[F]`, their seeds, and the trusted frames.

    The network is trusted in frames with at least (1 - `hide_fraction`) of the markers' points,
    the completeness it was trained on; if no seed is such a frame, in every frame.
    """
    parts = sections(counts)
    seeds = [start + seed_frame(counts[start:stop], n_markers) for start, stop in parts]
    trusted = counts >= (1 - hide_fraction) * n_markers
    if not trusted[seeds].any():
        trusted[:] = True
    return Seeding(parts, seeds, trusted)


def label_from_network(fragments: Fragments, costs: np.ndarray, seeds: Seeding, counts: np.ndarray,
                       sure_frames: float, threshold: float) -> Labelling:
    """The first labelling, from the network's estimates alone (`costs`, see `fragment_costs`).

    The fragments alive at the trusted seeds are assigned there; then the fragments seen in at
    least `sure_frames` trusted frames, longest first (`assign_labels`).
    """
    in_trusted = fragments.ids[seeds.trusted]
    seen = np.bincount(in_trusted[in_trusted >= 0], minlength=len(fragments.spans))
    return assign_labels(costs, fragments, seeds.alive(fragments, counts), threshold, seen >= sure_frames)


def link(points: np.ndarray, estimates: np.ndarray, gate: float, guess_gate: float, margin: float) -> np.ndarray:
    """Join points frame to frame into fragments; returns the fragment id of every slot `[F, N]`.

    A fragment predicts its next position from its own motion (its last displacement) or,
    when it has just begun, from the motion of the network estimate nearest to it (the
    estimates err by much more than their frame-to-frame motion does), within `gate` or
    `guess_gate`. A link joins a prediction and a point that are each other's nearest, and
    only when no other point or prediction lies within twice the link's distance plus
    `margin` (once its distance for a guessed motion, which errs more): fragments end rather
    than swap. Such links are what an optimal assignment would choose, so none is needed.
    Then the same rule runs backwards in time, joining a fragment to one that ends just before
    it, so that a marker first followed from the network's motion is traced back to the frame
    in which it appeared. Distances are in mm.
    """
    sample = points[:: max(1, len(points) // 100)]
    axis = int(np.nanargmax(np.nanstd((sample - centroids(sample)[:, None]).reshape(-1, 3), axis=0)))
    order = np.argsort(points[..., axis], axis=1)  # NaN last
    return _join_backwards(points, _link(points, estimates, gate, guess_gate, margin, axis, order), gate, margin)


@njit(cache=True)
def _link(points, estimates, gate, guess_gate, margin, axis, order):  # pragma: no cover - compiled
    n_frames, n_slots, _ = points.shape
    # Pairs farther apart than `reach` cannot link, nor stop a link: only pairs whose
    # coordinates along `axis` lie within `reach` of each other are measured: a sweep over
    # the points in `order` (sorted along `axis`) and the predictions, kept sorted likewise.
    reach = max(2 * gate, guess_gate) + margin
    rows = np.arange(n_slots)
    fragment = np.full((n_frames, n_slots), -1, dtype=np.int64)
    predicted = np.full((n_slots, 3), np.nan)  # where each slot of the frame before goes next
    moving = np.zeros(n_slots, dtype=np.bool_)
    new_moving = np.zeros(n_slots, dtype=np.bool_)
    source_of = np.full(n_slots, -1)
    # nearest and second-nearest squared distances: per prediction (row) and per point (column)
    row_best, row_first, row_second = np.empty(n_slots, np.int64), np.empty(n_slots), np.empty(n_slots)
    col_best, col_first, col_second = np.empty(n_slots, np.int64), np.empty(n_slots), np.empty(n_slots)
    next_id = 0
    for t in range(n_frames):
        row_best[:], row_first[:], row_second[:] = -1, np.inf, np.inf
        col_best[:], col_first[:], col_second[:] = -1, np.inf, np.inf
        _sort(predicted[:, axis], rows)
        low = 0
        for j in order[t]:
            x = points[t, j, axis]
            if np.isnan(x):
                break
            while low < n_slots and predicted[rows[low], axis] < x - reach:
                low += 1
            for k in range(low, n_slots):
                i = rows[k]
                if not predicted[i, axis] <= x + reach:  # also stops at NaN
                    break
                d = _squared(predicted[i], points[t, j])
                if d < row_first[i]:
                    row_best[i], row_second[i], row_first[i] = j, row_first[i], d
                elif d < row_second[i]:
                    row_second[i] = d
                if d < col_first[j]:
                    col_best[j], col_second[j], col_first[j] = i, col_first[j], d
                elif d < col_second[j]:
                    col_second[j] = d
        for j in range(n_slots):
            new_moving[j] = False
            if np.isnan(points[t, j, 0]):
                continue
            source = col_best[j]
            if source >= 0 and row_best[source] == j:
                best = np.sqrt(col_first[j])
                clear = ((2 * best if moving[source] else best) + margin) ** 2
                limit = gate if moving[source] else guess_gate
                if best < limit and col_second[j] > clear and row_second[source] > clear:
                    fragment[t, j] = fragment[t - 1, source]
                    new_moving[j] = True
                    source_of[j] = source
            if fragment[t, j] < 0:
                fragment[t, j] = next_id
                next_id += 1
        for j in range(n_slots):  # component by component: no temporary arrays in the frame loop
            if np.isnan(points[t, j, 0]):
                predicted[j] = np.nan
            elif new_moving[j]:
                for k in range(3):
                    predicted[j, k] = 2 * points[t, j, k] - points[t - 1, source_of[j], k]
            elif t + 1 < n_frames:
                m = _nearest(points[t, j], estimates[t])  # the estimate's motion to the next frame
                for k in range(3):
                    predicted[j, k] = points[t, j, k] + (estimates[t + 1, m, k] - estimates[t, m, k])
        moving[:] = new_moving
        rows[:] = order[t]  # nearly the order of the next frame's predictions
    return fragment


@njit(cache=True)
def _join_backwards(points, fragment, gate, margin):  # pragma: no cover - compiled
    """Fragment ids after joining each fragment to the one that ends just before it begins,
    where its own motion, run backwards, leads to that one's last point: the link's rule in
    reverse (nearest, within `gate`, and clear of other points and other fragments)."""
    n_frames, n_slots = fragment.shape
    n = fragment.max() + 1
    first_t, first_j = np.full(n, n_frames), np.full(n, -1)
    second_j, last_t = np.full(n, -1), np.full(n, -1)
    for t in range(n_frames):
        for j in range(n_slots):
            f = fragment[t, j]
            if f < 0:
                continue
            if first_t[f] == n_frames:
                first_t[f], first_j[f] = t, j
            elif last_t[f] == first_t[f]:
                second_j[f] = j
            last_t[f] = t
    root = np.arange(n)
    starts = np.argsort(first_t)
    hi = n - 1
    for t in range(n_frames - 1, 0, -1):
        while hi >= 0 and first_t[starts[hi]] > t:
            hi -= 1
        lo = hi
        while lo > 0 and first_t[starts[lo - 1]] == t:
            lo -= 1
        if hi < 0 or first_t[starts[hi]] != t:
            continue
        back = np.full((hi - lo + 1, 3), np.nan)  # where each fragment starting at t was at t - 1
        for k in range(lo, hi + 1):
            a = starts[k]
            if second_j[a] >= 0:
                back[k - lo] = 2 * points[t, first_j[a]] - points[t + 1, second_j[a]]
        for k in range(lo, hi + 1):
            if np.isnan(back[k - lo, 0]):
                continue
            best, second, chosen = np.inf, np.inf, -1
            for j in range(n_slots):
                if not np.isnan(points[t - 1, j, 0]):
                    d = _squared(back[k - lo], points[t - 1, j])
                    if d < best:
                        best, second, chosen = d, best, j
                    elif d < second:
                        second = d
            if chosen < 0 or best >= gate**2:
                continue
            b = fragment[t - 1, chosen]
            clear = (2 * np.sqrt(best) + margin) ** 2
            if last_t[b] != t - 1 or second <= clear:
                continue
            for other in range(hi - lo + 1):
                if other != k - lo and not np.isnan(back[other, 0]) and _squared(back[other], points[t - 1, chosen]) <= clear:
                    b = -1
            if b >= 0:
                root[starts[k]] = b
                if first_t[b] == t - 1:
                    second_j[b] = first_j[starts[k]]
    out = np.full((n_frames, n_slots), -1, dtype=np.int64)
    renumbered = np.full(n, -1)
    next_id = 0
    for t in range(n_frames):
        for j in range(n_slots):
            f = fragment[t, j]
            if f >= 0:
                while root[f] != f:
                    f = root[f]
                if renumbered[f] < 0:
                    renumbered[f] = next_id
                    next_id += 1
                out[t, j] = renumbered[f]
    return out


@njit(cache=True)
def _nearest(point, estimates):  # pragma: no cover - compiled
    """The index of the estimate nearest to `point` (the first of equals)."""
    nearest, best = 0, np.inf
    for m in range(len(estimates)):
        d = _squared(point, estimates[m])
        if d < best:
            nearest, best = m, d
    return nearest


@njit(cache=True)
def _sort(values, order):  # pragma: no cover - compiled
    """Insertion-sort `order` in place by `values[order]`, NaN last (fast on nearly sorted orders)."""
    for k in range(1, len(order)):
        item = order[k]
        value = values[item]
        m = k - 1
        while m >= 0 and (np.isnan(values[order[m]]) and not np.isnan(value) or values[order[m]] > value):
            order[m + 1] = order[m]
            m -= 1
        order[m + 1] = item


@njit(cache=True, inline="always")
def _squared(a, b):  # pragma: no cover - compiled
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2


def fragment_costs(fragments: Fragments, estimates: np.ndarray, reach: float,
                   among: np.ndarray | None = None) -> np.ndarray:
    """Mean cost `[fragments, M]` of giving each fragment each label: min(d/reach, 1)^2 per frame.

    `d` is the distance to the marker's estimate; a frame where the estimate is NaN (nothing
    known) costs 1. With `among` (a mask of fragments), the others are skipped (cost 0).
    """
    among = np.ones(len(fragments.spans), dtype=bool) if among is None else among
    return _fragment_costs(fragments.points, fragments.ids, estimates, reach, among)


@njit(cache=True)
def _fragment_costs(points, fragment, estimates, reach, among):  # pragma: no cover - compiled
    n_fragments, n_markers = len(among), estimates.shape[1]
    total = np.zeros((n_fragments, n_markers))  # less than 1 per frame: what the frame saves
    length = np.zeros(n_fragments)
    known = np.empty(n_markers, dtype=np.int64)
    x, y, z = np.empty(n_markers), np.empty(n_markers), np.empty(n_markers)  # the known estimates
    saved = np.empty(n_markers)
    scale = 1.0 / reach**2
    for t in range(points.shape[0]):
        n_known = 0
        for m in range(n_markers):
            if not np.isnan(estimates[t, m, 0]):
                known[n_known] = m
                x[n_known], y[n_known], z[n_known] = estimates[t, m, 0], estimates[t, m, 1], estimates[t, m, 2]
                n_known += 1
        for j in range(points.shape[1]):
            f = fragment[t, j]
            if f < 0 or not among[f]:
                continue
            length[f] += 1
            px, py, pz = points[t, j, 0], points[t, j, 1], points[t, j, 2]
            for k in range(n_known):  # as _squared and _clipped count it, in a loop that vectorises
                saved[k] = 1.0 - min(((px - x[k]) ** 2 + (py - y[k]) ** 2 + (pz - z[k]) ** 2) * scale, 1.0)
            for k in range(n_known):
                total[f, known[k]] += saved[k]
    for f in range(n_fragments):
        for m in range(n_markers):
            total[f, m] = 1.0 - total[f, m] / max(length[f], 1.0) if length[f] > 0 else 0.0
    return total


def clipped_cost(points: np.ndarray, targets: np.ndarray, reach: float) -> float:
    """Mean cost of giving the points `[n, 3]` the label whose positions are `targets` `[n, 3]`:
    min(d/reach, 1)^2 per point, as `fragment_costs` counts it."""
    return _mean_clipped(points, targets, 1.0 / reach**2)


@njit(cache=True)
def _mean_clipped(points, targets, scale):  # pragma: no cover - compiled
    total = 0.0
    for i in range(len(points)):
        total += _clipped(_squared(points[i], targets[i]) * scale)
    return total / len(points)


@njit(cache=True, inline="always")
def _clipped(scaled):  # pragma: no cover - compiled
    """The cost of one point at squared distance `scaled` (in units of reach^2): at most 1."""
    return min(scaled, 1.0)


@njit(cache=True)
def _trajectories(points, fragment, labels, n_markers):  # pragma: no cover - compiled
    out = np.full((points.shape[0], n_markers, 3), np.nan)
    for t in range(points.shape[0]):
        for j in range(points.shape[1]):
            if fragment[t, j] >= 0 and labels[fragment[t, j]] >= 0:
                m = labels[fragment[t, j]]
                out[t, m, 0], out[t, m, 1], out[t, m, 2] = points[t, j, 0], points[t, j, 1], points[t, j, 2]
    return out


def spans(fragment: np.ndarray) -> np.ndarray:
    """First and last frame `[fragments, 2]` of every fragment (of the slots' ids `[F, N]`, -1: none)."""
    return _spans(np.ascontiguousarray(fragment, dtype=np.int64))


@njit(cache=True)
def _spans(fragment):  # pragma: no cover - compiled
    out = np.empty((fragment.max() + 1, 2), dtype=np.int64)
    out[:, 0], out[:, 1] = len(fragment), -1
    for t in range(len(fragment)):
        for f in fragment[t]:
            if f >= 0:
                out[f, 0] = min(out[f, 0], t)
                out[f, 1] = t
    return out


def sections(counts: np.ndarray) -> list[tuple[int, int]]:
    """Split frames at local minima of the point count: `[(start, stop), ...]`, stop exclusive.

    A minimum is a run of equal counts lower than the runs on both sides; the split falls in
    the middle of the run.
    """
    change = np.flatnonzero(np.diff(counts)) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(counts)]])
    values = counts[starts]
    cuts = [
        (starts[i] + stops[i]) // 2
        for i in range(1, len(values) - 1)
        if values[i] < values[i - 1] and values[i] < values[i + 1]
    ]
    bounds = [0, *cuts, len(counts)]
    return list(zip(bounds[:-1], bounds[1:]))


def seed_frame(counts: np.ndarray, n_markers: int) -> int:
    """The middle frame of the longest run of complete frames (count == n_markers).

    With no complete frame, the middle of the longest run of the highest count.
    """
    target = n_markers if (counts == n_markers).any() else counts.max()
    starts, stops = runs(counts == target)
    best = np.argmax(stops - starts)
    return int((starts[best] + stops[best] - 1) // 2)


def assign_labels(costs: np.ndarray, fragments: Fragments, seeds: list[np.ndarray], threshold: float,
                  among: np.ndarray, fixed: Labelling | None = None) -> Labelling:
    """A label for every fragment (-1: none), with no label on two fragments at once, and its confidence.

    Only the fragments `among` (a mask) are decided. Fragments labelled in `fixed` keep their
    label and confidence and hold the label against the others. Then, at each seed frame, the fragments
    alive there are assigned optimally (Hungarian); then every other fragment, longest first,
    takes its cheapest label free over its whole span. A fragment whose cheapest free label
    costs more than `threshold` stays unlabelled. Confidence is 1 - cost / (next free cost),
    the next free cost being at most `threshold`.
    """
    n_fragments, n_markers = costs.shape
    span = fragments.spans
    label = np.full(n_fragments, -1) if fixed is None else fixed.labels.copy()
    confidence = np.zeros(n_fragments) if fixed is None else np.where(label >= 0, fixed.confidence, 0.0)
    decided = (label >= 0) | ~among
    occupied = np.zeros((n_markers, len(fragments.points)), dtype=bool)

    def free(f: int) -> np.ndarray:
        return ~occupied[:, span[f, 0] : span[f, 1] + 1].any(axis=1)

    def take(f: int, m: int, row: np.ndarray) -> None:
        label[f] = m
        confidence[f] = label_confidence(row, m, threshold)
        occupied[m, span[f, 0] : span[f, 1] + 1] = True

    for f in np.flatnonzero(label >= 0):
        occupied[label[f], span[f, 0] : span[f, 1] + 1] = True
    for alive in seeds:
        todo = alive[~decided[alive]]
        if not len(todo):
            continue
        cost = np.array([np.where(free(f), costs[f], UNREACHABLE) for f in todo])
        padded = np.hstack([cost, np.full((len(todo), len(todo)), threshold)])
        # each fragment weighs by the log of its length: a marker's fragment outweighs a short ghost
        # beside it (which left whole-trial markers unlabelled), yet a poor fit cannot buy a label by length
        rows, cols = linear_sum_assignment(padded * np.log1p(span[todo, 1] - span[todo, 0] + 1)[:, None])
        for r, c in zip(rows, cols):
            if c < n_markers and cost[r, c] <= threshold:
                take(todo[r], c, cost[r])
        decided[todo] = True
    lengths = span[:, 1] - span[:, 0]
    for f in np.argsort(-lengths, kind="stable"):
        if decided[f]:
            continue
        cost = np.where(free(f), costs[f], UNREACHABLE)
        m = int(np.argmin(cost))
        if cost[m] <= threshold:
            take(f, m, cost)
    return Labelling(label, confidence)


def label_confidence(row: np.ndarray, m: int, threshold: float) -> float:
    """How clearly label `m` wins in the cost `row` (0-1): 1 - its cost / the next one's, that
    next cost taken at most `threshold`."""
    runner_up = min(threshold, row[:m].min(initial=np.inf), row[m + 1 :].min(initial=np.inf))
    return float(min(max(1 - row[m] / max(runner_up, 1e-9), 0.0), 1.0))


HAND_OVER = 3  # frames: a marker's new fragment may begin this many frames before its old one ends
# (a ghost or a merged point beside the marker at the hand-over carries the old fragment on)


def hand_over(fragments: Fragments, labelling: Labelling, costs: np.ndarray, estimates: np.ndarray,
              reach: float, threshold: float) -> tuple[Fragments, Labelling, np.ndarray]:
    """Give an unlabelled fragment its cheapest label (within `threshold`) where that label's
    holders overlap it by at most `HAND_OVER` frames at its ends: those frames are cut from the
    holders as new, unlabelled fragments. Without it a marker seen again a frame before its
    last fragment ends stayed unlabelled for as long as it was seen. Returns the fragments, the
    labelling and the `costs` (`fragment_costs` with `reach`) with the cut pieces added."""
    ids, spans_, n_fragments = fragments.ids.copy(), fragments.spans, len(labelling.labels)
    length = spans_[:, 1] - spans_[:, 0] + 1
    best = np.argmin(costs, axis=1)
    wanting = (labelling.labels < 0) & (length > 2 * HAND_OVER) & (costs[np.arange(n_fragments), best] <= threshold)
    # room for the cut pieces (unlabelled): at most 2 HAND_OVER frames of holders per fragment handed over
    labels = np.concatenate([labelling.labels, np.full(int(wanting.sum()) * 2 * HAND_OVER, -1)])
    confidence = labelling.confidence.copy()
    cuts = n_fragments
    for g in sorted(np.flatnonzero(wanting), key=lambda g: -length[g]):
        m = int(best[g])
        a, b = spans_[g]
        window = ids[a : b + 1]
        held = (window >= 0) & (labels[np.maximum(window, 0)] == m)  # [frames, slots]: the points holding m
        inside = np.flatnonzero(held.any(axis=1))
        if not len(inside) or len(inside) > 2 * HAND_OVER:
            continue
        if not ((inside < HAND_OVER) | (inside >= len(window) - HAND_OVER)).all():
            continue
        for frame in inside:  # each overlapping frame of a holder becomes a fragment of its own
            window[frame, np.flatnonzero(held[frame])[0]] = cuts
            cuts += 1
        labels[g], confidence[g] = m, label_confidence(costs[g], m, threshold)
    if cuts == n_fragments:
        return fragments, labelling, costs
    cut = Fragments(fragments.points, ids, spans(ids))
    new = np.arange(cuts) >= n_fragments
    costs = np.vstack([costs, fragment_costs(cut, estimates, reach, new)[n_fragments:]])
    return cut, Labelling(labels[:cuts], np.concatenate([confidence, np.zeros(cuts - n_fragments)])), costs


# Swap repair (repair_swaps). Chosen by hand when it was written (commit 3064bcb), not tuned:
SWAP_NEAR = 200.0  # mm: markers of one cluster, or a left and a right one, lie this close
SWAP_CLEAR = 0.5  # a swap must halve the misfit: an even trade keeps the labels as they are
SWAP_SAMPLE = 200  # frames of the estimates whose median distance decides who are neighbours


def repair_swaps(fragments: Fragments, labelling: Labelling, estimates: np.ndarray,
                 near: float = SWAP_NEAR, clear: float = SWAP_CLEAR) -> Labelling:
    """Swap two markers' labels where the swap explains their relative position better.

    The network may misplace two neighbours (markers of one cluster, or a left and a right
    one) by much the same amount; the difference between them it gets right far more often.
    For every two markers whose estimates lie within `near` mm, the fragments carrying either
    label form blocks of overlapping time; in each block, the differences of their points are
    compared with the differences of the two estimates, as labelled and swapped, and the
    labels are swapped when that costs less than `clear` times as much.
    """
    labels, span = labelling.labels.copy(), fragments.spans
    # marker by marker `[M, F, 3]`: a pair's costs read two markers' frames in a row
    tracks = _by_marker(fragments.trajectories(labelling, estimates.shape[1]))
    expected = _by_marker(np.ascontiguousarray(estimates, dtype=np.float64))
    sample = estimates[:: max(1, len(estimates) // SWAP_SAMPLE)]
    first, second = np.triu_indices(estimates.shape[1], k=1)  # every two markers once
    distance = frame_distances(sample)[:, first, second]
    close = distance.min(axis=0) < near  # the pairs that could be: a median is at least the least value
    close[close] = medians(distance[:, close], skip_nan=False) < near
    for a, b in zip(first[close], second[close]):
        blocks = overlapping_blocks(span, np.flatnonzero((labels == a) | (labels == b)))
        if not blocks:
            continue
        starts, last = block_spans(span, blocks)
        stops = last + 1
        direct, swapped = _pair_costs(tracks[a], tracks[b], expected[a], expected[b], starts, stops)
        for i in np.flatnonzero(swapped < clear * direct):  # blocks never share frames: each on its own
            labels[blocks[i]] = np.where(labels[blocks[i]] == a, b, a)
            tracks[[a, b], starts[i] : stops[i]] = tracks[[b, a], starts[i] : stops[i]]
    return Labelling(labels, labelling.confidence)


@njit(cache=True)
def _by_marker(values):  # pragma: no cover - compiled
    """`values` `[F, M, 3]` marker by marker, `[M, F, 3]`, read in order (a third of the time of
    numpy's transposed copy, which reads it in the order it writes)."""
    out = np.empty((values.shape[1], values.shape[0], 3))
    for t in range(values.shape[0]):
        for m in range(values.shape[1]):
            for k in range(3):
                out[m, t, k] = values[t, m, k]
    return out


@njit(cache=True)
def _pair_costs(track_a, track_b, expected_a, expected_b, starts, stops):  # pragma: no cover - compiled
    """Squared misfit of markers a and b's relative position `[F, 3]` to their estimates', as
    labelled and swapped, over the frames of each block (`starts`, `stops`)."""
    direct, swapped = np.zeros(len(starts)), np.zeros(len(starts))
    for i in range(len(starts)):
        for t in range(starts[i], stops[i]):
            for k in range(3):
                relative = track_a[t, k] - track_b[t, k]  # NaN where either is missing
                offset = expected_a[t, k] - expected_b[t, k]
                if not np.isnan(relative):
                    direct[i] += (relative - offset) ** 2
                    swapped[i] += (relative + offset) ** 2
    return direct, swapped


def medians(values: np.ndarray, skip_nan: bool) -> np.ndarray:
    """np.median(values, axis=0) (NaN where a column holds one), or np.nanmedian with `skip_nan`
    (NaN where it holds no value), to the bit: the mean of the two middle values, or the middle
    one. The columns are sorted whole (numpy's vectorised sort, NaN last: a quarter of the time
    of a selection per column); a middle value is the same whichever way it is found, but for
    the sign of a zero, which the distances and misfits given here never have."""
    return _sorted_medians(_sorted_columns(values), skip_nan).reshape(values.shape[1:])


def medians_and_deviations(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`medians(values, skip_nan=True)` and the median absolute deviations from them,
    `medians(np.abs(values - median), skip_nan=True)`, to the bit, from one sort: a sorted
    column's deviations are two sorted runs, either side of its median, merged here."""
    columns = _sorted_columns(values)
    median = _sorted_medians(columns, True)
    return median.reshape(values.shape[1:]), _sorted_deviations(columns, median).reshape(values.shape[1:])


def _sorted_columns(values: np.ndarray) -> np.ndarray:
    """The columns of `values` `[N, ...]` as rows, each sorted ascending, NaN last."""
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(len(values), int(np.prod(values.shape[1:])))
    columns = flat.T.copy()  # one row per column, contiguous
    columns.sort(axis=1)
    return columns


@njit(cache=True)
def _valid(row):  # pragma: no cover - compiled
    """The number of values of a row sorted ascending, NaN last."""
    n = len(row)
    while n and np.isnan(row[n - 1]):
        n -= 1
    return n


@njit(cache=True)
def _sorted_medians(rows, skip_nan):  # pragma: no cover - compiled
    """The median of every row of values sorted ascending, NaN last."""
    out = np.full(len(rows), np.nan)
    for c in range(len(rows)):
        n = _valid(rows[c])
        if n and (skip_nan or n == rows.shape[1]):
            half = n >> 1
            out[c] = rows[c, half] if n & 1 else (rows[c, half - 1] + rows[c, half]) / 2
    return out


@njit(cache=True)
def _sorted_deviations(rows, centres):  # pragma: no cover - compiled
    """The median of |value - centre| for every row of values sorted ascending, NaN last: the
    deviations below the centre, from it down, and those above, from it up, taken in turn by size."""
    out = np.full(len(rows), np.nan)
    for c in range(len(rows)):
        n, m = _valid(rows[c]), centres[c]
        if not n:
            continue
        above = 0  # the first value at the centre or above
        while rows[c, above] < m:
            above += 1
        below, previous, current = above - 1, 0.0, 0.0
        for _ in range((n >> 1) + 1):  # the deviations up to the middle one, smallest first
            previous = current
            if below >= 0 and (above == n or m - rows[c, below] <= rows[c, above] - m):
                current = m - rows[c, below]  # |v - m| to the bit: v - m rounds as -(m - v)
                below -= 1
            else:
                current = rows[c, above] - m
                above += 1
        out[c] = current if n & 1 else (previous + current) / 2
    return out


def frame_distances(points: np.ndarray) -> np.ndarray:
    """Distances `[F, M, M]` between the points `[F, M, 3]` of every frame, NaN where either is
    missing (np.linalg.norm's to the bit, without its `[F, M, M, 3]` temporary)."""
    return _frame_distances(np.ascontiguousarray(points, dtype=np.float64))


@njit(cache=True)
def _frame_distances(points):  # pragma: no cover - compiled
    out = np.empty((points.shape[0], points.shape[1], points.shape[1]))
    for t in range(points.shape[0]):
        for i in range(points.shape[1]):
            for j in range(points.shape[1]):
                x, y = points[t, i, 0] - points[t, j, 0], points[t, i, 1] - points[t, j, 1]
                z = points[t, i, 2] - points[t, j, 2]
                out[t, i, j] = np.sqrt((x * x + y * y) + z * z)
    return out


def distance_moments(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`fill.distance_moments`, compiled and to the bit, without its `[F, M, M]` distances."""
    return _distance_moments(np.ascontiguousarray(points, dtype=np.float64))


@njit(cache=True)
def _distance_moments(points):  # pragma: no cover - compiled
    n = points.shape[1]
    together, total, squares = np.zeros((n, n), dtype=np.int64), np.zeros((n, n)), np.zeros((n, n))
    for t in range(points.shape[0]):
        for i in range(n):
            for j in range(n):
                x, y = points[t, i, 0] - points[t, j, 0], points[t, i, 1] - points[t, j, 1]
                z = points[t, i, 2] - points[t, j, 2]
                d = np.sqrt((x * x + y * y) + z * z)
                if not np.isnan(d):
                    together[i, j] += 1
                    total[i, j] += d
                    squares[i, j] += d * d
    return together, total, squares


def block_spans(span: np.ndarray, blocks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last frame of each block of fragments (see `overlapping_blocks`)."""
    if not blocks:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    members, first = np.concatenate(blocks), np.cumsum([0] + [len(block) for block in blocks[:-1]])
    return np.minimum.reduceat(span[members, 0], first), np.maximum.reduceat(span[members, 1], first)


def overlapping_blocks(span: np.ndarray, members: np.ndarray) -> list[np.ndarray]:
    """The members (fragment ids) grouped into blocks whose spans chain together in time, by
    start: a block ends where the next member starts after every member so far has ended."""
    if not len(members):
        return []
    order = members[np.argsort(span[members, 0], kind="stable")]
    ended = np.maximum.accumulate(span[order, 1])
    bounds = [0, *(np.flatnonzero(span[order[1:], 0] > ended[:-1]) + 1).tolist(), len(order)]
    return [order[a:b] for a, b in zip(bounds[:-1], bounds[1:])]  # a third of np.split's time
