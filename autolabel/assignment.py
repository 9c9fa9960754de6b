"""The optimal one-to-one assignment (linear sum assignment), compiled: the heading search solves
one per frame for some 840 frames, where a Python loop over scipy.optimize's costs about as much
again as the solving, and labelling need not import scipy.optimize."""
from __future__ import annotations

import numpy as np
from autolabel.jit import njit


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the least total cost pairing of a finite cost matrix `[R, C]` (each row
    or each column used once, whichever are fewer), rows ascending: the pairs, ties included,
    that scipy.optimize.linear_sum_assignment gives."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if not cost.size:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return _assignment(cost)


@njit(cache=True)
def _assignment(cost):  # pragma: no cover - compiled
    # _columns is called from compiled code only: once, after edits to this file, a cached
    # _columns that Python called too could not return its array (numba: "'descr' is NULL")
    if len(cost) <= cost.shape[1]:
        return np.arange(len(cost)), _columns(cost)
    rows = _columns(np.ascontiguousarray(cost.T))  # the row of every column
    order = np.argsort(rows)
    return rows[order], order


def pair_frames(estimates: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The point paired with every estimate `[F, M, 3]` among the points `[F, N, 3]` of its frame
    (NaN: absent) by the least total distance: `linear_sum_assignment` of every frame's distance
    matrix; a slot per estimate `[F, M]`, -1 where there are fewer points than estimates."""
    return _pair_frames(np.ascontiguousarray(estimates, dtype=np.float64), np.ascontiguousarray(points, dtype=np.float64))


@njit(cache=True)
def _pair_frames(estimates, points):  # pragma: no cover - compiled
    n_frames, n_rows, _ = estimates.shape
    out = np.full((n_frames, n_rows), -1)
    for f in range(n_frames):
        valid = np.flatnonzero(~np.isnan(points[f, :, 0]))
        if not len(valid):
            continue
        seen = np.ascontiguousarray(points[f][valid].T)  # [3, N]: the inner loop runs along contiguous values
        cost = np.empty((n_rows, len(valid)))
        for m in range(n_rows):
            x, y, z = estimates[f, m, 0], estimates[f, m, 1], estimates[f, m, 2]
            for k in range(len(valid)):
                cost[m, k] = np.sqrt((x - seen[0, k]) ** 2 + (y - seen[1, k]) ** 2 + (z - seen[2, k]) ** 2)
        if n_rows <= len(valid):
            out[f] = valid[_columns(cost, True)]
        else:
            out[f, _columns(np.ascontiguousarray(cost.T), True)] = valid
    return out


@njit(cache=True)
def _columns(cost, reduce_rows=False):  # pragma: no cover - compiled
    """The column of every row of `cost` `[R, C]`, R <= C: shortest augmenting paths (Crouse 2016,
    "On implementing 2D rectangular assignment algorithms"), one row at a time. Columns are
    scanned from the last, and of equally short paths the first found that ends at a free column
    wins, as in scipy, so that ties resolve alike (a constant matrix: the identity).

    `reduce_rows` starts from `_reduce_rows`' pairs, so that few rows search for paths. The least
    total is the same, and so are the pairs wherever one assignment is the best (distances
    between points); where several tie, they may differ from scipy's."""
    n_rows, n_cols = cost.shape
    reduced = cost - cost.min()
    u, v = np.zeros(n_rows), np.zeros(n_cols)  # the dual variables of rows and columns
    col_of, row_of = np.full(n_rows, -1), np.full(n_cols, -1)
    if reduce_rows:
        _reduce_rows(reduced, u, v, col_of, row_of)
    path = np.full(n_cols, -1)  # the row each column is reached from
    shortest = np.empty(n_cols)
    row_seen = np.empty(n_rows, dtype=np.bool_)
    remaining, seen = np.empty(n_cols, dtype=np.int64), np.empty(n_cols, dtype=np.int64)  # columns not reached, reached
    for start in range(n_rows):
        if col_of[start] >= 0:
            continue
        row_seen[:] = False
        for k in range(n_cols):
            remaining[k], shortest[k] = n_cols - 1 - k, np.inf
        n_remaining, n_seen, i, low, sink = n_cols, 0, start, 0.0, -1
        while sink < 0:
            row_seen[i] = True
            lowest, index, u_i, row = np.inf, -1, u[i], reduced[i]
            for k in range(n_remaining):  # two passes without branches: a tenth less time than three
                j = remaining[k]
                r, s = low + row[j] - u_i - v[j], shortest[j]
                better = r < s
                s = r if better else s
                shortest[j] = s
                path[j] = i if better else path[j]
                lowest = s if s < lowest else lowest
            for k in range(n_remaining):  # the first column at the lowest, or the last free one there
                j = remaining[k]
                if shortest[j] == lowest and (index < 0 or row_of[j] < 0):
                    index = k
            if lowest == np.inf:
                raise ValueError("the cost matrix allows no assignment")
            low = lowest
            j = remaining[index]
            if row_of[j] < 0:
                sink = j
            else:
                i = row_of[j]
            seen[n_seen] = j
            n_seen += 1
            n_remaining -= 1
            remaining[index] = remaining[n_remaining]
        u[start] += low
        for r in range(n_rows):
            if row_seen[r] and r != start:
                u[r] += low - shortest[col_of[r]]
        for k in range(n_seen):
            v[seen[k]] -= low - shortest[seen[k]]
        j = sink
        while True:  # the path's columns pass one row along
            i = path[j]
            row_of[j] = i
            col_of[i], j = j, col_of[i]
            if i == start:
                break
    return col_of


@njit(cache=True)
def _reduce_rows(reduced, u, v, col_of, row_of):  # pragma: no cover - compiled
    """Augmenting row reduction (Jonker and Volgenant 1987, "A shortest augmenting path algorithm
    for dense and sparse linear assignment problems"): each row in turn takes its column of least
    cost less the column's dual `v`, whose dual drops to the row's second least, so that the row
    keeps it (tied, the row takes the second); a row it displaces goes on in turn, at most 4 R
    placements in all. Every paired row's dual `u` is its least: an optimal start, with the
    columns' duals at most 0 (and 0 where free), as the paths' search keeps them."""
    n_rows, n_cols = reduced.shape
    queue = np.arange(n_rows)  # the rows to place, a ring: a row waits only while unpaired
    head, waiting = 0, n_rows
    for _ in range(4 * n_rows):
        if not waiting:
            break
        i = queue[head % n_rows]
        head, waiting = head + 1, waiting - 1
        least, second, j_least, j_second = np.inf, np.inf, -1, -1
        for j in range(n_cols):
            c = reduced[i, j] - v[j]
            if c < least:
                second, j_second, least, j_least = least, j_least, c, j
            elif c < second:
                second, j_second = c, j
        j = j_least
        if least < second < np.inf:
            v[j] -= second - least
        elif row_of[j] >= 0 and j_second >= 0:
            j = j_second
        displaced = row_of[j]
        if displaced >= 0:
            col_of[displaced] = -1
            queue[(head + waiting) % n_rows] = displaced
            waiting += 1
        col_of[i], row_of[j] = j, i
    for i in range(n_rows):
        if col_of[i] >= 0:
            u[i] = reduced[i, col_of[i]] - v[col_of[i]]
