"""The compiled assignment gives scipy's pairs, ties included (scipy stays a test dependency)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment as scipys

from autolabel.assignment import linear_sum_assignment, pair_frames


def _matrices(kind: str, rng: np.random.Generator):
    for _ in range(500):
        rows, cols = rng.integers(1, 12, 2)
        if kind == "random":
            yield rng.random((rows, cols)) * 100
        elif kind == "small integers":  # many equal costs and equally good assignments
            yield rng.integers(0, 3, (rows, cols)).astype(float)
        elif kind == "padded":  # as assign_labels pads: a column per row at the rejection threshold
            yield np.hstack([rng.random((rows, cols)), np.full((rows, rows), 0.5)])
        else:  # all equal, some unreachable
            cost = np.ones((rows, cols))
            cost[rng.random((rows, cols)) < 0.3] = 1e9
            yield cost


@pytest.mark.parametrize("kind", ["random", "small integers", "padded", "constant"])
def test_the_assignment_is_scipys_on_wide_tall_and_tied_matrices(kind):
    for cost in _matrices(kind, np.random.default_rng(len(kind))):
        rows, cols = linear_sum_assignment(cost)
        want_rows, want_cols = scipys(cost)
        assert np.array_equal(rows, want_rows) and np.array_equal(cols, want_cols), cost


def test_a_constant_matrix_pairs_each_row_with_its_own_column():
    rows, cols = linear_sum_assignment(np.zeros((3, 5)))
    assert rows.tolist() == [0, 1, 2] and cols.tolist() == [0, 1, 2]


def test_pairing_frames_skips_absent_points_and_leaves_unpaired_estimates_at_minus_one():
    rng = np.random.default_rng(3)
    estimates, points = rng.normal(0, 100, (30, 6, 3)), rng.normal(0, 100, (30, 9, 3))
    points[:10, 2:] = np.nan  # 2 points for 6 estimates: 4 stay unpaired
    points[10:, [0, 4]] = np.nan
    points[5] = np.nan  # a frame without points
    slots = pair_frames(estimates, points)
    for f in range(30):
        valid = np.flatnonzero(~np.isnan(points[f, :, 0]))
        want = np.full(6, -1)
        if len(valid):
            distances = np.linalg.norm(estimates[f][:, None] - points[f][valid][None], axis=-1)
            rows, cols = scipys(distances)
            want[rows] = valid[cols]
        assert slots[f].tolist() == want.tolist()
    assert (slots[:10] >= 0).sum() == 2 * 9 and (slots[5] == -1).all()


def test_pairing_frames_is_scipys_where_estimates_crowd_the_same_points():
    """Row reduction starts most rows paired; the pairs must still be the optimal ones."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        n_estimates, n_points = rng.integers(1, 45), rng.integers(1, 50)
        estimates = rng.normal(0, 300, (4, n_estimates, 3))
        near = estimates[:, rng.integers(0, n_estimates, n_points)]  # points near a few estimates each
        points = near + rng.normal(0, rng.choice([1.0, 30.0, 300.0]), near.shape)
        points[rng.random(points.shape[:2]) < 0.1] = np.nan
        slots = pair_frames(estimates, points)
        for f in range(4):
            valid = np.flatnonzero(~np.isnan(points[f, :, 0]))
            want = np.full(n_estimates, -1)
            if len(valid):
                rows, cols = scipys(np.linalg.norm(estimates[f][:, None] - points[f][valid][None], axis=-1))
                want[rows] = valid[cols]
            assert slots[f].tolist() == want.tolist()
