"""Unlabelled test captures made from labelled trials, and their scoring against the truth.

A capture is the trial's markers (or, as recorded, every point it holds), turned, disturbed by
the named capture `PROFILES`, and shuffled in every frame. Distances are in the trial's units
(mm: every reader converts to mm); `file_format` writes the capture to a file in metres and
reads it back, so that the metres path of the readers is exercised too.
"""
from __future__ import annotations

import dataclasses
import io
import warnings
from dataclasses import dataclass

import c3d
import numpy as np
from scipy.sparse.csgraph import connected_components

from autolabel.fill import carried, fill_gaps, regressed, rigid_donors, spline_fill, spline_frames
from autolabel.io import read_trial, trial_bytes
from autolabel.intervals import pack
from autolabel.normalise import centroids, detect_vertical, rotation
from autolabel.trial import Trial

# Realistic rates of the named profiles (what `--profile harsh` combines).
SHORT_GHOSTS = 0.3  # transient ghosts (1-5 frames, within ~50 mm of a marker) present per frame, on average
LONG_GHOSTS = 1.0  # ghosts per second that drift near the body for 0.1-0.5 s
LONG_GHOST_LIFE = (0.1, 0.5)  # s
REFLECTIONS = 3  # stationary reflections per capture, 1-5 m from the subject, each seen about half the time
REFLECTION_DISTANCE = (1000.0, 5000.0)  # mm: nearest marker at least 1 m, the subject's centre at most 5 m away
MERGE_DISTANCE = 10.0  # mm: two markers closer than this are seen as one point midway
OCCLUSIONS = 0.3  # occlusions per marker per second, 1 frame to 1 s long (log-uniform)
CLUSTER_OCCLUSIONS = 0.05  # occlusions of a whole cluster per cluster per second, 1 frame to 1 s
OCCLUSION_LONGEST = 1.0  # s
NOISE = (1.0, 2.0)  # mm: the standard deviation of the measurement noise, drawn per capture
CLUSTER_REACH, CLUSTER_SPREAD = 150.0, 2.0  # mm: markers of a cluster lie within reach, their distances steady

PROFILES = ("short-ghosts", "long-ghosts", "reflections", "merges", "occlusions", "noise", "heading")
"""The named capture profiles; `harsh` is all of them."""


def profile_names(text: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """The profiles named in "a,b" (or a list of names); `harsh` stands for all of them."""
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    chosen = set()
    for name in filter(None, names):
        if name == "harsh":
            chosen.update(PROFILES)
        elif name in PROFILES:
            chosen.add(name)
        else:
            raise ValueError(f"unknown capture profile {name!r} (known: harsh, {', '.join(PROFILES)})")
    return tuple(p for p in PROFILES if p in chosen)


@dataclass
class Simulated:
    """A simulated capture and its truth.

    `truth` `[F, M, 3]` is where each of the scored markers was measured (NaN: not in the
    capture); `extras` `[F, E, 3]` is where the trial's other points were (as recorded only).
    """

    capture: Trial
    truth: np.ndarray
    extras: np.ndarray


def simulate(
    trial: Trial,
    markers: list[str],
    *,
    profiles: str | tuple[str, ...] = (),
    as_recorded: bool = False,
    file_format: str | None = None,
    occlusion_rate: float = 0.0,
    occlusion_max: float = 0.3,
    ghost_rate: float = 0.0,
    heading: float | None = 0.0,
    enter_leave: float = 0.0,
    seed: int = 0,
) -> Simulated:
    """An unlabelled capture of `trial`, scored on `markers`.

    `profiles`: names of `PROFILES` ("harsh" for all), each drawn from its own random stream, so
    that adding one leaves the others' disturbances as they were. `as_recorded`: the capture holds
    every point of the trial, the points of labels not in `markers` included. `file_format`
    ("trc" or "c3d"): the capture makes a round trip through such a file in metres.
    Occlusions come at `occlusion_rate` per marker per second, each up to `occlusion_max` s.
    Transient ghosts (1-5 frames, near the body) average `ghost_rate` per frame. The subject is
    turned about the vertical by `heading` degrees (None, or the `heading` profile: a random
    heading). With `enter_leave` seconds, markers appear one by one over the first and vanish
    one by one over the last `enter_leave` seconds. Points are shuffled in every frame.
    """
    chosen = profile_names(profiles)
    streams = {name: np.random.default_rng([seed, i + 1]) for i, name in enumerate(PROFILES)}
    rng = np.random.default_rng(seed)
    others = [label for label in trial.labels if label not in markers] if as_recorded else []
    points = trial.marker_points(markers + others).copy()
    n_frames, n_points, _ = points.shape
    vertical = trial.vertical if trial.vertical is not None else detect_vertical(points)
    groups = clusters(points) if "occlusions" in chosen else []
    random_heading = heading is None or "heading" in chosen
    angle = rng.uniform(0, 2 * np.pi) if random_heading else np.radians(heading)
    centre = np.nanmean(centroids(points), axis=0)
    turn = rotation(vertical, -angle) @ rotation(vertical, 0.0).T
    points = (points - centre) @ turn + centre
    if "noise" in chosen:
        points += streams["noise"].normal(0, streams["noise"].uniform(*NOISE), points.shape)
    merges = merged(points) if "merges" in chosen else np.full((n_frames, 0, 3), np.nan)

    occlude(points, [[m] for m in range(n_points)], occlusion_rate, occlusion_max * trial.rate, rng, trial.rate)
    if "occlusions" in chosen:
        longest = OCCLUSION_LONGEST * trial.rate
        occlude(points, [[m] for m in range(n_points)], OCCLUSIONS, longest, streams["occlusions"], trial.rate,
                log_uniform=True)
        occlude(points, groups, CLUSTER_OCCLUSIONS, longest, streams["occlusions"], trial.rate, log_uniform=True)
    if enter_leave > 0:
        span = int(enter_leave * trial.rate)
        first = rng.integers(0, span + 1, n_points)
        last = n_frames - rng.integers(0, span + 1, n_points)
        frame = np.arange(n_frames)[:, None]
        points[(frame < first) | (frame >= last)] = np.nan

    spurious = [_ghosts(points, ghost_rate, rng), merges]
    if "short-ghosts" in chosen:
        spurious.append(_ghosts(points, SHORT_GHOSTS, streams["short-ghosts"]))
    if "long-ghosts" in chosen:
        spurious.append(drifting_ghosts(points, LONG_GHOSTS / trial.rate, trial.rate, streams["long-ghosts"]))
    if "reflections" in chosen:
        spurious.append(reflections(points, vertical, REFLECTIONS, streams["reflections"]))
    cloud = np.concatenate([points, *spurious], axis=1)
    order = np.argsort(rng.random(cloud.shape[:2]), axis=1)
    shuffled = np.take_along_axis(cloud, order[..., None], axis=1)
    labels = [f"P{i}" for i in range(cloud.shape[1])]
    capture = Trial(labels, shuffled, trial.rate, trial.first_frame, trial.vertical,
                    name=f"{trial.name} (simulated)", subject=trial.subject)
    if file_format is not None:
        capture = in_metres(capture, file_format)
    return Simulated(capture, points[:, : len(markers)], points[:, len(markers) :])


def simulate_capture(trial: Trial, markers: list[str], **options) -> tuple[Trial, np.ndarray]:
    """The capture and the truth of `simulate(trial, markers, **options)`."""
    simulated = simulate(trial, markers, **options)
    return simulated.capture, simulated.truth


def in_metres(capture: Trial, file_format: str) -> Trial:
    """The capture after a round trip through a TRC or C3D file whose units are metres."""
    name = f"capture.{file_format}"
    if file_format == "trc":
        metres = dataclasses.replace(capture, points=capture.points / 1000.0, name=name)
        head, body = trial_bytes(metres, "trc").split(b"\nFrame#", 1)
        data = head.replace(b"\tmm\t", b"\tm\t", 1) + b"\nFrame#" + body
    elif file_format == "c3d":
        # The writer keeps the units of the trial's source file: an empty one in metres.
        writer = c3d.Writer(point_rate=capture.rate, point_units="m   ")
        writer.add_frames([(np.zeros((capture.points.shape[1], 5)), np.zeros((0, 0)))] * capture.n_frames)
        writer.set_point_labels(capture.labels)
        source = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no analog data"
            writer.write(source)
        data = trial_bytes(dataclasses.replace(capture, source=source.getvalue()), "c3d")
    else:
        raise ValueError(f"unknown file format {file_format!r} (expected 'trc' or 'c3d')")
    return dataclasses.replace(read_trial(name, data), name=capture.name, subject=capture.subject,
                               vertical=capture.vertical)


def clusters(points: np.ndarray) -> list[list[int]]:
    """Groups of marker columns that stay close and rigid: connected through pairs whose median
    distance is under `CLUSTER_REACH` and whose distance varies by less than `CLUSTER_SPREAD`."""
    step = points[:: max(1, len(points) // 200)]
    distance = np.linalg.norm(step[:, :, None] - step[:, None], axis=-1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pairs never seen together: not a cluster
        close = (np.nanmedian(distance, axis=0) < CLUSTER_REACH) & (np.nanstd(distance, axis=0) < CLUSTER_SPREAD)
    np.fill_diagonal(close, False)
    _, component = connected_components(close, directed=False)
    groups = [np.flatnonzero(component == c).tolist() for c in np.unique(component)]
    return [g for g in groups if len(g) > 1]


def occlude(points: np.ndarray, groups: list[list[int]], rate: float, longest: float, rng: np.random.Generator,
            frame_rate: float, *, log_uniform: bool = False) -> None:
    """Hide each group of columns at once, `rate` times per second on average, for 1 to
    `longest` frames (uniform, or log-uniform); in place."""
    n_frames = len(points)
    for group in groups:
        n_gaps = rng.poisson(rate * n_frames / frame_rate)
        for start in rng.integers(0, n_frames, n_gaps):
            if log_uniform:
                length = int(np.exp(rng.uniform(0, np.log(max(longest, 1)))))
            else:
                length = rng.integers(1, max(2, int(longest) + 1))
            points[start : start + length, group] = np.nan


def merged(points: np.ndarray) -> np.ndarray:
    """Markers closer than `MERGE_DISTANCE` are seen as one point midway between them: both are
    hidden (in place) and the merged points are returned, one column per pair `[F, P, 3]`."""
    square = np.einsum("fik,fik->fi", points, points)
    with np.errstate(invalid="ignore"):
        close = square[:, :, None] + square[:, None] - 2 * np.einsum("fik,fjk->fij", points, points) < MERGE_DISTANCE**2
    close &= np.triu(np.ones(close.shape[1:], bool), 1)
    pairs = np.argwhere(close.any(axis=0))
    out = np.full((len(points), len(pairs), 3), np.nan)
    for column, (a, b) in enumerate(pairs):
        frames = close[:, a, b]
        out[frames, column] = (points[frames, a] + points[frames, b]) / 2
    for a, b in pairs:
        frames = close[:, a, b]
        points[frames, a] = points[frames, b] = np.nan
    return out


def _ghosts(points: np.ndarray, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Transient spurious points `[F, G, 3]`: each sits near a marker for 1-5 frames."""
    n_frames, n_markers, _ = points.shape
    durations = np.arange(1, 6)
    starts = rng.poisson(rate / durations.mean(), n_frames)
    events = [(t, rng.choice(durations)) for t in range(n_frames) for _ in range(starts[t])]
    ghosts = _columns(n_frames, events)
    for (start, length), column in zip(events, _packed(events)):
        host = points[start, rng.integers(n_markers)]
        if np.isnan(host[0]):
            host = np.nanmean(points[start], axis=0)
        ghosts[start : start + length, column] = host + rng.normal(0, 50.0, 3)
    return ghosts


def drifting_ghosts(points: np.ndarray, rate: float, frame_rate: float, rng: np.random.Generator) -> np.ndarray:
    """Ghosts `[F, G, 3]` that follow a marker at 20-80 mm, drifting by about 2 mm a frame, for
    `LONG_GHOST_LIFE` s; `rate` new ones per frame on average."""
    n_frames = len(points)
    lo, hi = (max(1, int(round(s * frame_rate))) for s in LONG_GHOST_LIFE)
    events = [(t, int(rng.integers(lo, hi + 1))) for t in range(n_frames) for _ in range(rng.poisson(rate))]
    ghosts = _columns(n_frames, events)
    for (start, length), column in zip(events, _packed(events)):
        stop = min(start + length, n_frames)
        host = points[start:stop, rng.integers(points.shape[1])]
        if np.isnan(host).all():
            continue
        host = _held(host)
        direction = rng.normal(size=3)
        offset = direction / np.linalg.norm(direction) * rng.uniform(20.0, 80.0)
        drift = np.cumsum(rng.normal(0, 2.0, (stop - start, 3)), axis=0)
        ghosts[start:stop, column] = host + offset + drift
    return ghosts


def reflections(points: np.ndarray, vertical: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` stationary points `[F, count, 3]`, each at least 1 m from every marker and at most
    5 m from the subject's centre in every frame, flickering (seen in runs of ~8 frames, about
    half the time) from the first frame to the last."""
    n_frames = len(points)
    centre = centroids(points)
    centre = _held(centre)
    middle = np.nanmean(centre, axis=0)
    floor = np.nanmin(points[..., vertical])
    out = np.full((n_frames, count, 3), np.nan)
    near, far = REFLECTION_DISTANCE
    for column in range(count):
        for _ in range(1000):
            position = middle + rotation(vertical, rng.uniform(0, 2 * np.pi))[:, 0] * rng.uniform(near, far)
            position[vertical] = floor + rng.uniform(0.0, 2500.0)
            nearest = np.nanmin(np.linalg.norm(points - position, axis=-1))
            farthest = np.nanmax(np.linalg.norm(centre - position, axis=-1))
            if nearest >= near and farthest <= far:
                break
        else:
            continue  # a subject that fills the volume: no room for a reflection
        seen = _flicker(n_frames, 8.0, rng)
        out[seen, column] = position
    return out


def _flicker(n_frames: int, mean_run: float, rng: np.random.Generator) -> np.ndarray:
    """Frames seen `[F]` bool: alternating runs, seen and not, of geometric length (`mean_run`)."""
    runs = rng.geometric(1.0 / mean_run, n_frames)
    edges = np.cumsum(runs)
    edges = edges[: np.searchsorted(edges, n_frames) + 1]
    run = np.searchsorted(edges, np.arange(n_frames), side="right")
    return (run + rng.integers(2)) % 2 == 0


def _held(points: np.ndarray) -> np.ndarray:
    """Points `[F, ..., 3]` with each NaN frame holding the last (or else the next) valid value."""
    valid = ~np.isnan(points.reshape(len(points), -1)[:, 0])
    index = np.maximum.accumulate(np.where(valid, np.arange(len(points)), 0))
    index = np.where(valid[index], index, np.argmax(valid))
    return points[index]


def _columns(n_frames: int, events: list[tuple[int, int]]) -> np.ndarray:
    """NaN columns `[F, C, 3]` enough to hold `events` (start, length) packed by `_packed`."""
    return np.full((n_frames, max(_packed(events), default=-1) + 1, 3), np.nan)


def _packed(events: list[tuple[int, int]]) -> list[int]:
    """A column for every (start, length) event, reusing columns that are free (`intervals.pack`)."""
    return list(pack([start for start, _ in events], [start + length for start, length in events]))


def score(labelled: Trial, truth: np.ndarray, markers: list[str], report: dict | None = None,
          extras: np.ndarray | None = None) -> dict:
    """Compare a labelled trial with the truth `[F, M, 3]` (NaN where the marker was not measured).

    A measured marker sample is correct when its label carries exactly its measured position;
    wrong when the label carries another point (or a point where the marker was not measured);
    missing when the label carries nothing measured. `ends` is the share of markers labelled
    correctly in the first and the last frame in which they are seen. With the labelling
    `report`: `review_recall`, the share of wrong samples in its `doubtful_frames` ranges, and
    `flagged`, the share of frames in them. With `extras` `[F, E, 3]` (points of the capture that
    are no marker of the set): `extra_labelled`, how many of their samples carry a label.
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
    result = {
        "samples": int(visible.sum()),
        "correct": float(correct.sum() / total),
        "wrong": float(wrong.sum() / total),
        "missing": float((visible & ~correct & ~wrong).sum() / total),
        "markers": len(seen),
        "ends": float((correct[first, seen] & correct[last, seen]).mean()) if len(seen) else 1.0,
        "frames": len(points),
        "wrong_samples": int(wrong.sum()),
    }
    if report is not None:
        flagged = np.zeros(len(points), bool)
        for start, stop in report["doubtful_frames"]:
            flagged[start:stop] = True
        caught = int((wrong & flagged[:, None]).sum())
        result["review_recall"] = caught / result["wrong_samples"] if result["wrong_samples"] else 1.0
        result["flagged"] = float(flagged.mean())
    if extras is not None:
        carried_extra = np.all(np.abs(points[:, :, None] - extras[:, None]) < 0.01, axis=-1) & measured[:, :, None]
        result["extra_labelled"] = int(carried_extra.any(axis=1).sum())
    return result


def evaluate(model, trials: list[Trial], *, seed: int = 0, static: Trial | None = None,
             **capture_options) -> list[dict]:
    """Label a simulated capture of every trial with `model`; one score per trial (see `score`).

    `capture_options` go to `simulate`; trial i uses seed `seed + i`. Markers of the model
    that a trial lacks are left out of its score. With the subject's `static` trial, a capture
    of it (seed `seed + len(trials)`) is labelled first and calibrates the subject for every trial.
    """
    calibration = None
    if static is not None:
        markers = [m for m in model.markers_ if m in static.labels]
        calibration = model.label(simulate(static, markers, seed=seed + len(trials), **capture_options).capture)[0]
    results = []
    for i, trial in enumerate(trials):
        markers = [m for m in model.markers_ if m in trial.labels]
        simulated = simulate(trial, markers, seed=seed + i, **capture_options)
        labelled, report = model.label(simulated.capture, static=calibration)
        extras = simulated.extras if capture_options.get("as_recorded") else None
        results.append({"trial": trial.name, **score(labelled, simulated.truth, markers, report, extras)})
    return results


def overall(results: list[dict], name: str = "overall") -> dict:
    """Totals of per-trial scores: shares weighted by samples (`ends` by markers, `flagged` by
    frames, `review_recall` by wrong samples), counts summed."""
    samples, markers = sum(r["samples"] for r in results), sum(r["markers"] for r in results)
    frames, wrong = sum(r["frames"] for r in results), sum(r["wrong_samples"] for r in results)
    total = {key: sum(r[key] * r["samples"] for r in results) / max(samples, 1) for key in ("correct", "wrong", "missing")}
    ends = sum(r["ends"] * r["markers"] for r in results) / max(markers, 1)
    out = {"trial": name, "samples": samples, **total, "markers": markers, "ends": ends, "frames": frames,
           "wrong_samples": wrong}
    if results and all("review_recall" in r for r in results):
        out["review_recall"] = sum(r["review_recall"] * r["wrong_samples"] for r in results) / wrong if wrong else 1.0
        out["flagged"] = sum(r["flagged"] * r["frames"] for r in results) / max(frames, 1)
    if results and all("extra_labelled" in r for r in results):
        out["extra_labelled"] = sum(r["extra_labelled"] for r in results)
    return out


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
