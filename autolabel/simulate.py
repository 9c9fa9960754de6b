"""Unlabelled test captures made from labelled trials, and their scoring against the truth."""
from __future__ import annotations

import numpy as np

from autolabel.fill import carried, fill_gaps, regressed, rigid_donors, spline_fill, spline_frames
from autolabel.normalise import centroids, detect_vertical, rotation
from autolabel.trial import Trial


def simulate_capture(
    trial: Trial,
    markers: list[str],
    *,
    occlusion_rate: float = 0.0,
    occlusion_max: float = 0.3,
    ghost_rate: float = 0.0,
    heading: float | None = 0.0,
    enter_leave: float = 0.0,
    seed: int = 0,
) -> tuple[Trial, np.ndarray]:
    """An unlabelled capture of `trial` and its truth: the measured marker positions.

    Occlusions come at `occlusion_rate` per marker per second, each up to `occlusion_max` s.
    Transient ghosts (1-5 frames, near the body) average `ghost_rate` per frame. The subject is
    turned about the vertical by `heading` degrees (None: a random heading). With `enter_leave`
    seconds, markers appear one by one over the first and vanish one by one over the last
    `enter_leave` seconds. Points are shuffled in every frame. The truth is `[F, M, 3]`,
    NaN where the marker is not in the capture.
    """
    rng = np.random.default_rng(seed)
    points = trial.marker_points(markers).copy()
    n_frames, n_markers, _ = points.shape
    vertical = trial.vertical if trial.vertical is not None else detect_vertical(points)
    angle = rng.uniform(0, 2 * np.pi) if heading is None else np.radians(heading)
    centre = np.nanmean(centroids(points), axis=0)
    turn = rotation(vertical, -angle) @ rotation(vertical, 0.0).T
    points = (points - centre) @ turn + centre

    for m in range(n_markers):
        n_gaps = rng.poisson(occlusion_rate * n_frames / trial.rate)
        for start in rng.integers(0, n_frames, n_gaps):
            length = rng.integers(1, max(2, int(occlusion_max * trial.rate) + 1))
            points[start : start + length, m] = np.nan
    if enter_leave > 0:
        span = int(enter_leave * trial.rate)
        first = rng.integers(0, span + 1, n_markers)
        last = n_frames - rng.integers(0, span + 1, n_markers)
        frame = np.arange(n_frames)[:, None]
        points[(frame < first) | (frame >= last)] = np.nan

    ghosts = _ghosts(points, ghost_rate, rng)
    cloud = np.concatenate([points, ghosts], axis=1)
    order = np.argsort(rng.random(cloud.shape[:2]), axis=1)
    shuffled = np.take_along_axis(cloud, order[..., None], axis=1)
    labels = [f"P{i}" for i in range(cloud.shape[1])]
    capture = Trial(labels, shuffled, trial.rate, trial.first_frame, trial.vertical,
                    name=f"{trial.name} (simulated)", subject=trial.subject)
    return capture, points


def _ghosts(points: np.ndarray, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Transient spurious points `[F, G, 3]`: each sits near a marker for 1-5 frames."""
    n_frames, n_markers, _ = points.shape
    durations = np.arange(1, 6)
    starts = rng.poisson(rate / durations.mean(), n_frames)
    events = [(t, rng.choice(durations)) for t in range(n_frames) for _ in range(starts[t])]
    columns: list[int] = []  # the frame at which each ghost column becomes free
    ghosts = np.full((n_frames, 0, 3), np.nan)
    for start, length in events:
        column = next((c for c, free in enumerate(columns) if free <= start), None)
        if column is None:
            ghosts = np.concatenate([ghosts, np.full((n_frames, 1, 3), np.nan)], axis=1)
            columns.append(0)
            column = len(columns) - 1
        columns[column] = start + length
        host = points[start, rng.integers(n_markers)]
        if np.isnan(host[0]):
            host = np.nanmean(points[start], axis=0)
        ghosts[start : start + length, column] = host + rng.normal(0, 50.0, 3)
    return ghosts


def score(labelled: Trial, truth: np.ndarray, markers: list[str]) -> dict:
    """Compare a labelled trial with the truth `[F, M, 3]` (NaN where the marker was not measured).

    A measured marker sample is correct when its label carries exactly its measured position;
    wrong when the label carries another point (or a point where the marker was not measured);
    missing when the label carries nothing measured. `ends` is the share of markers labelled
    correctly in the first and the last frame in which they are seen.
    """
    points = labelled.marker_points(markers)
    filled = labelled.filled[:, [labelled.labels.index(m) for m in markers]] if labelled.filled is not None else False
    measured = ~np.isnan(points[..., 0]) & ~filled
    visible = ~np.isnan(truth[..., 0])
    same = np.all(np.abs(np.nan_to_num(points) - np.nan_to_num(truth)) < 0.01, axis=-1)
    correct = measured & visible & same
    wrong = measured & ~correct
    total = max(int(visible.sum()), 1)
    seen = np.flatnonzero(visible.any(axis=0))
    first, last = visible.argmax(axis=0)[seen], len(visible) - 1 - visible[::-1].argmax(axis=0)[seen]
    return {
        "samples": int(visible.sum()),
        "correct": float(correct.sum() / total),
        "wrong": float(wrong.sum() / total),
        "missing": float((visible & ~correct & ~wrong).sum() / total),
        "markers": len(seen),
        "ends": float((correct[first, seen] & correct[last, seen]).mean()) if len(seen) else 1.0,
    }


def evaluate(model, trials: list[Trial], *, seed: int = 0, **capture_options) -> list[dict]:
    """Label a simulated capture of every trial with `model`; one score per trial (see `score`).

    `capture_options` go to `simulate_capture`; trial i uses seed `seed + i`. Markers of the
    model that a trial lacks are left out of its score.
    """
    results = []
    for i, trial in enumerate(trials):
        markers = [m for m in model.markers_ if m in trial.labels]
        capture, truth = simulate_capture(trial, markers, seed=seed + i, **capture_options)
        labelled, _ = model.label(capture)
        results.append({"trial": trial.name, **score(labelled, truth, markers)})
    return results


def overall(results: list[dict]) -> dict:
    """Totals of per-trial scores, weighted by samples (`ends` by markers)."""
    samples, markers = sum(r["samples"] for r in results), sum(r["markers"] for r in results)
    total = {key: sum(r[key] * r["samples"] for r in results) / max(samples, 1) for key in ("correct", "wrong", "missing")}
    ends = sum(r["ends"] * r["markers"] for r in results) / max(markers, 1)
    return {"trial": "overall", "samples": samples, **total, "markers": markers, "ends": ends}


def score_gap_fill(trials: list[Trial], lengths: list[float], *, per_marker: int = 2, seed: int = 0) -> list[dict]:
    """Hide stretches of real trajectories, fill them, and score against the truth.

    For every gap length (s), each marker of each trial loses `per_marker` random stretches,
    one at a time. Each is filled by every method (`regression`, `rigid`, `spline`) and by the
    choice that labelling makes (`chosen`). Returns rows of length, method, gaps, RMSE and p95
    error (mm).
    """
    rng = np.random.default_rng(seed)
    errors: dict[tuple[float, str], list[np.ndarray]] = {}
    for trial in trials:
        points = trial.points
        ranking = rigid_donors(points)
        for length in lengths:
            frames = max(1, int(round(length * trial.rate)))
            if len(points) < frames + 12:
                continue
            for m in range(points.shape[1]):
                for start in rng.integers(6, len(points) - frames - 6, per_marker):
                    stop = start + frames
                    truth = points[start:stop, m]
                    hidden = points.copy()
                    hidden[start:stop, m] = np.nan
                    results = {
                        "regression": regressed(hidden, m, ranking, start, stop),
                        "rigid": carried(hidden, m, ranking, start, stop),
                        "spline": spline_fill(hidden[:, m], start, stop),
                        "chosen": fill_gaps(hidden, frames, spline_frames(trial.rate), ranking)[0][start:stop, m],
                    }
                    for method, values in results.items():
                        if values is not None and not np.isnan(values).any() and not np.isnan(truth).any():
                            errors.setdefault((length, method), []).append(np.linalg.norm(values - truth, axis=-1))
    rows = []
    for (length, method), parts in sorted(errors.items()):
        e = np.concatenate(parts)
        rows.append({"length": length, "method": method, "gaps": len(parts),
                     "rmse": float(np.sqrt(np.mean(e**2))), "p95": float(np.percentile(e, 95))})
    return rows
