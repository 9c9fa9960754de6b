"""Autotracking: fragments by frame-to-frame rectification, sections and seeds, fragment labels."""
from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.spatial.distance import cdist

UNREACHABLE = 1e9


def motion_guess(points: np.ndarray, estimates: np.ndarray) -> np.ndarray:
    """Displacement to the next frame `[F, N, 3]` guessed for every point slot.

    It is the motion of the network estimate nearest to the point: the estimates err by much
    more than their frame-to-frame motion does, so a fragment that has just begun can still
    predict where it goes next.
    """
    motion = np.diff(estimates, axis=0, append=estimates[-1:])
    nearest = np.zeros(points.shape[:2], dtype=np.int64)
    for lo in range(0, len(points), 4096):
        nearest[lo : lo + 4096] = _distances(points[lo : lo + 4096], estimates[lo : lo + 4096]).argmin(axis=2)
    return np.take_along_axis(motion, nearest[..., None], axis=1)


def _distances(points: np.ndarray, estimates: np.ndarray) -> np.ndarray:
    """Distances `[F, N, M]` from every point to every marker estimate (inf for absent points)."""
    d = torch.cdist(torch.as_tensor(np.nan_to_num(points, nan=1e12)), torch.as_tensor(estimates)).numpy()
    return d


def link(points: np.ndarray, guess: np.ndarray, gate: float, guess_gate: float, margin: float) -> np.ndarray:
    """Join points frame to frame into fragments; returns the fragment id of every slot `[F, N]`.

    Each fragment predicts its next position from its own motion (its last displacement),
    or, when it has just begun, from `guess` (a per-slot displacement per frame taken from the
    network's estimates). Links are an optimal assignment within the gate; a link is not made
    when another point or fragment lies within twice its distance plus `margin` (once its
    distance for a guessed motion, which errs more), so fragments end rather than swap.
    Distances are in mm.
    """
    n_frames = len(points)
    valid = ~np.isnan(points[..., 0])
    fragment = np.full(valid.shape, -1, dtype=np.int64)
    next_id = 0
    ids = np.empty(0, dtype=np.int64)
    pos = vel = np.empty((0, 3))
    gates = np.empty(0)
    for t in range(n_frames):
        slots = np.flatnonzero(valid[t])
        q = points[t, slots]
        new = np.full(len(slots), -1, dtype=np.int64)
        new_vel = guess[t, slots]
        new_gates = np.full(len(slots), guess_gate)
        if len(ids) and len(slots):
            d = cdist(pos + vel, q)
            cost = np.where(d < gates[:, None], d, UNREACHABLE)
            rows, cols = linear_sum_assignment(cost)
            dist = d[rows, cols]
            keep = dist < gates[rows]
            clear = np.where(gates[rows] == gate, 2 * dist, dist) + margin
            if d.shape[1] > 1:
                keep &= np.partition(d, 1, axis=1)[rows, 1] > clear
            if d.shape[0] > 1:
                keep &= np.partition(d, 1, axis=0)[1, cols] > clear
            rows, cols = rows[keep], cols[keep]
            new[cols] = ids[rows]
            new_vel[cols] = q[cols] - pos[rows]
            new_gates[cols] = gate
        born = new < 0
        new[born] = np.arange(next_id, next_id + born.sum())
        next_id += int(born.sum())
        fragment[t, slots] = new
        ids, pos, vel, gates = new, q, np.nan_to_num(new_vel), new_gates
    return fragment


def fragment_costs(points: np.ndarray, fragment: np.ndarray, estimates: np.ndarray, reach: float) -> np.ndarray:
    """Mean cost `[fragments, M]` of giving each fragment each label: min(d/reach, 1)^2 per frame."""
    n_fragments = int(fragment.max()) + 1
    total = np.zeros((n_fragments, estimates.shape[1]))
    for lo in range(0, len(points), 4096):
        frag = fragment[lo : lo + 4096]
        d = _distances(points[lo : lo + 4096], estimates[lo : lo + 4096])
        valid = frag >= 0
        cost = np.minimum(d[valid] / reach, 1.0) ** 2
        ones = np.ones(len(cost))
        member = csr_matrix((ones, (frag[valid], np.arange(len(cost)))), shape=(n_fragments, len(cost)))
        total += member @ cost
    length = np.bincount(fragment[fragment >= 0], minlength=n_fragments)
    return total / np.maximum(length, 1)[:, None]


def spans(fragment: np.ndarray) -> np.ndarray:
    """First and last frame `[fragments, 2]` of every fragment."""
    n_fragments = int(fragment.max()) + 1
    frames = np.broadcast_to(np.arange(len(fragment))[:, None], fragment.shape)
    valid = fragment >= 0
    first = np.full(n_fragments, len(fragment))
    last = np.full(n_fragments, -1)
    np.minimum.at(first, fragment[valid], frames[valid])
    np.maximum.at(last, fragment[valid], frames[valid])
    return np.stack([first, last], axis=1)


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
    hit = np.concatenate([[False], counts == target, [False]])
    edges = np.flatnonzero(np.diff(hit.astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    best = np.argmax(stops - starts)
    return int((starts[best] + stops[best] - 1) // 2)


def assign_labels(costs: np.ndarray, span: np.ndarray, seeds: list[np.ndarray], n_frames: int,
                  threshold: float) -> np.ndarray:
    """A label for every fragment (-1: none) with no label on two fragments at once.

    First, at each seed frame, the fragments alive there are assigned optimally (Hungarian);
    then every other fragment, longest first, takes its cheapest label free over its span.
    A fragment whose cheapest free label costs more than `threshold` stays unlabelled.
    """
    n_fragments, n_markers = costs.shape
    label = np.full(n_fragments, -1)
    decided = np.zeros(n_fragments, dtype=bool)
    occupied = np.zeros((n_markers, n_frames), dtype=bool)

    def free(f: int) -> np.ndarray:
        return ~occupied[:, span[f, 0] : span[f, 1] + 1].any(axis=1)

    def take(f: int, m: int) -> None:
        label[f] = m
        occupied[m, span[f, 0] : span[f, 1] + 1] = True

    for alive in seeds:
        todo = alive[~decided[alive]]
        if not len(todo):
            continue
        cost = np.array([np.where(free(f), costs[f], UNREACHABLE) for f in todo])
        padded = np.hstack([cost, np.full((len(todo), len(todo)), threshold)])
        rows, cols = linear_sum_assignment(padded)
        for r, c in zip(rows, cols):
            if c < n_markers and cost[r, c] <= threshold:
                take(todo[r], c)
        decided[todo] = True
    lengths = span[:, 1] - span[:, 0]
    for f in np.argsort(-lengths, kind="stable"):
        if decided[f]:
            continue
        cost = np.where(free(f), costs[f], UNREACHABLE)
        m = int(np.argmin(cost))
        if cost[m] <= threshold:
            take(f, m)
    return label
