"""The Labeller: learns marker positions from sensor readings, and labels captures."""
from __future__ import annotations

import platform
from typing import Callable, BinaryIO

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from autolabel import fill, tracking
from autolabel.network import MarkerNet, sensor_readings
from autolabel.normalise import box, centroids, detect_vertical, principal_heading, rotation
from autolabel.trial import Trial, TrialError

Progress = Callable[[float, str], None]
FORMAT = "autolabel-model/1"
MIN_EPOCH = 10_000  # augmented frames per epoch at least, so that small training sets train enough


class ModelFileError(TrialError):
    """A model file that cannot be loaded (corrupt, or from an incompatible version)."""


def _scale(x, lo, hi):
    return (x - lo) / (hi - lo) * 0.5 + 0.25


def _unscale(y, lo, hi):
    return (y - 0.25) / 0.5 * (hi - lo) + lo


def _mean_shape_angle(shape: np.ndarray, reference: np.ndarray) -> float:
    """Rotation about the vertical (radians) that best maps `shape` onto `reference` (2-D Procrustes)."""
    a, b = shape[:, :2], reference[:, :2]
    return float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))


class Labeller:
    """Autolabeller for one marker set, after Holzreiter (2005), in the style of scikit-learn.

    Parameters are stored as given; `fit` learns the network (attributes ending in `_`),
    `label` labels a capture, `save`/`load` round-trip everything through one file.
    """

    def __init__(
        self,
        markers: list[str] | None = None,
        vertical: int | None = None,
        grid: tuple[int, int, int] = (6, 4, 6),
        hidden: tuple[int, ...] = (256, 256),
        epochs: int = 60,
        batch_size: int = 256,
        learning_rate: float = 2e-3,
        heading_jitter: float = 20.0,
        scale_jitter: float = 0.05,
        noise: float = 2.0,
        hide_fraction: float = 0.2,
        ghost_rate: float = 0.5,
        box_quantile: float = 0.01,
        max_acceleration: float = 300.0,
        reach: float = 300.0,
        reject_cost: float = 0.8,
        sure_length: float = 0.06,
        near_reach: float = 45.0,
        min_confidence: float = 0.0,
        review_confidence: float = 0.3,
        recheck_confidence: float = 0.5,
        max_gap: float = 0.2,
        seed: int = 0,
    ):
        self.markers = markers
        self.vertical = vertical
        self.grid = grid
        self.hidden = hidden
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.heading_jitter = heading_jitter
        self.scale_jitter = scale_jitter
        self.noise = noise
        self.hide_fraction = hide_fraction
        self.ghost_rate = ghost_rate
        self.box_quantile = box_quantile
        self.max_acceleration = max_acceleration
        self.reach = reach
        self.reject_cost = reject_cost
        self.sure_length = sure_length
        self.near_reach = near_reach
        self.min_confidence = min_confidence
        self.review_confidence = review_confidence
        self.recheck_confidence = recheck_confidence
        self.max_gap = max_gap
        self.seed = seed

    def get_params(self) -> dict:
        """The constructor parameters, as given."""
        names = self.__init__.__code__.co_varnames[1 : self.__init__.__code__.co_argcount]
        return {name: getattr(self, name) for name in names}

    # ----------------------------------------------------------------------------- training
    def fit(self, trials: list[Trial], progress: Progress | None = None) -> "Labeller":
        """Learn the marker set's network from labelled trials; returns self."""
        if not trials:
            raise TrialError("no training trials given")
        markers = list(self.markers) if self.markers else _common_labels(trials)
        if len(markers) < 3:
            raise TrialError("the training trials share fewer than 3 marker labels")
        torch.manual_seed(self.seed)
        shapes, boxes, reference = [], [], None
        for trial in trials:
            points = trial.marker_points(markers)
            vertical = self._vertical(trial, points)
            centred = points - centroids(points)[:, None]
            flat = centred @ rotation(vertical, 0.0)
            mean_shape = np.nanmean(flat, axis=0)
            if reference is None:
                heading = principal_heading(flat)
                reference = mean_shape @ rotation(2, heading)
            else:
                heading = -_mean_shape_angle(np.nan_to_num(mean_shape), np.nan_to_num(reference))
            body = flat @ rotation(2, heading)
            lo, hi = box(body, self.box_quantile)
            shapes.append(body)
            boxes.append(np.broadcast_to(np.stack([lo, hi]), (len(body), 2, 3)))
        self.markers_ = markers
        self.reference_shape_ = np.nanmean(np.concatenate(shapes), axis=0)
        pool = torch.as_tensor(np.concatenate(shapes), dtype=torch.float32)
        pool_box = torch.as_tensor(np.concatenate(boxes), dtype=torch.float32)
        self.scaling_ = self._fit_scaling(pool, pool_box)
        self.net_ = MarkerNet(int(np.prod(self.grid)), 3 * len(markers), tuple(self.hidden))
        loss = self._train(pool, pool_box, progress)
        self.metrics_ = {
            "training_loss": loss,
            "training_frames": int(len(pool)),
            "training_trials": len(trials),
        }
        self.versions_ = _versions()
        return self

    def _vertical(self, trial: Trial, points: np.ndarray) -> int:
        if self.vertical is not None:
            return self.vertical
        if trial.vertical is not None:
            return trial.vertical
        return detect_vertical(points)

    def _augment(self, pool, pool_box, index, generator):
        """Inputs (scaled sensor readings) and targets (box units) for a batch of pool frames."""
        markers = pool[index]
        lo, hi = pool_box[index, 0], pool_box[index, 1]
        b, m, _ = markers.shape
        angle = (torch.rand(b, generator=generator) * 2 - 1) * np.radians(self.heading_jitter)
        cos, sin = torch.cos(angle), torch.sin(angle)
        x = cos[:, None] * markers[..., 0] - sin[:, None] * markers[..., 1]
        y = sin[:, None] * markers[..., 0] + cos[:, None] * markers[..., 1]
        markers = torch.stack([x, y, markers[..., 2]], dim=-1)
        markers = markers * (1 + (torch.rand(b, 1, 3, generator=generator) * 2 - 1) * self.scale_jitter)
        seen = markers + torch.randn(markers.shape, generator=generator) * self.noise
        hide = torch.rand(b, m, generator=generator) < torch.rand(b, 1, generator=generator) * self.hide_fraction
        seen = torch.where(hide[..., None] | torch.isnan(seen), torch.nan, seen)
        n_ghosts = 4
        host = torch.randint(0, m, (b, n_ghosts), generator=generator)
        ghosts = torch.gather(torch.nan_to_num(markers), 1, host[..., None].expand(-1, -1, 3))
        ghosts = ghosts + torch.randn(ghosts.shape, generator=generator) * 60.0
        present = torch.rand(b, n_ghosts, generator=generator) < self.ghost_rate / n_ghosts
        ghosts = torch.where(present[..., None], ghosts, torch.nan)
        cloud = torch.cat([seen, ghosts], dim=1)
        centre = torch.nanmean(cloud, dim=1, keepdim=True)
        grid = torch.tensor(self.grid, dtype=torch.float32)
        to_box = lambda p: (p - centre - lo[:, None]) / (hi - lo)[:, None] * grid  # noqa: E731
        return sensor_readings(to_box(cloud), self.grid), to_box(markers)

    def _fit_scaling(self, pool, pool_box) -> dict:
        generator = torch.Generator().manual_seed(self.seed)
        index = torch.randint(0, len(pool), (8192,), generator=generator)
        inputs, targets = self._augment(pool, pool_box, index, generator)
        targets = targets.flatten(1)
        return {
            "in_lo": inputs.amin(0), "in_hi": inputs.amax(0) + 1e-6,
            "out_lo": torch.nan_to_num(targets, nan=0).amin(0), "out_hi": torch.nan_to_num(targets, nan=0).amax(0) + 1e-6,
        }

    def _train(self, pool, pool_box, progress: Progress | None) -> float:
        from tqdm import tqdm

        generator = torch.Generator().manual_seed(self.seed + 1)
        steps_per_epoch = int(np.ceil(max(len(pool), MIN_EPOCH) / self.batch_size))
        total = self.epochs * steps_per_epoch
        optimiser = torch.optim.AdamW(self.net_.parameters(), lr=self.learning_rate, weight_decay=1e-4)
        schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=self.learning_rate, total_steps=total)
        s = self.scaling_
        self.net_.train()
        running = 0.0
        bar = tqdm(range(total), desc="training", unit="step", disable=None, leave=False)
        for step in bar:
            index = torch.randint(0, len(pool), (self.batch_size,), generator=generator)
            inputs, targets = self._augment(pool, pool_box, index, generator)
            targets = _scale(targets.flatten(1), s["out_lo"], s["out_hi"])
            known = ~torch.isnan(targets)
            output = self.net_(_scale(inputs, s["in_lo"], s["in_hi"]))
            loss = ((output - torch.nan_to_num(targets)) ** 2 * known).sum() / known.sum()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            running = 0.98 * running + 0.02 * loss.item() if step else loss.item()
            if progress and step % steps_per_epoch == 0:
                progress(step / total, f"training epoch {step // steps_per_epoch + 1}/{self.epochs}")
        self.net_.eval()
        return running

    # ---------------------------------------------------------------------------- estimation
    def _predict(self, centred: np.ndarray, turn: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Estimated marker positions `[F, M, 3]` for centred points `[F, N, 3]` (world axes, mm).

        `turn` takes world axes to the body frame (body = world @ turn), whose box is `lo`-`hi`.
        """
        grid = np.asarray(self.grid, dtype=np.float64)
        to_units = torch.as_tensor(grid / (hi - lo), dtype=torch.float32)
        origin = torch.as_tensor(lo, dtype=torch.float32)
        forward = torch.as_tensor(turn, dtype=torch.float32)
        s = self.scaling_
        out = []
        with torch.no_grad():
            for chunk in torch.split(torch.as_tensor(centred, dtype=torch.float32), 2048):
                units = (chunk @ forward - origin) * to_units
                readings = _scale(sensor_readings(units, self.grid), s["in_lo"], s["in_hi"])
                body = _unscale(self.net_(readings), s["out_lo"], s["out_hi"]).reshape(len(chunk), -1, 3)
                out.append((body / to_units + origin) @ forward.T)
        return torch.cat(out).double().numpy()

    def estimate(self, points: np.ndarray, vertical: int) -> tuple[np.ndarray, float]:
        """Network estimates `[F, M, 3]` (world mm) for anonymous points, and the heading used.

        The heading is searched: the network is asked under every candidate heading and the
        one whose estimates best match the measured points wins.
        """
        centre = centroids(points)
        centred = points - centre[:, None]
        frames = np.flatnonzero(~np.isnan(centre[:, 0]))
        sample = centred[frames[np.linspace(0, len(frames) - 1, min(len(frames), 120)).astype(int)]]
        box_sample = centred[frames[np.linspace(0, len(frames) - 1, min(len(frames), 2000)).astype(int)]]

        def misfit(heading: float) -> float:
            turn = rotation(vertical, heading)
            est = self._predict(sample, turn, *box(sample @ turn, self.box_quantile))
            d = np.linalg.norm(est[:, :, None] - sample[:, None], axis=-1)  # [F, M, N]
            d = np.minimum(np.nan_to_num(d, nan=1e9), 150.0)
            return float(d.min(axis=2).mean() + d.min(axis=1).mean())

        candidates = np.radians(np.arange(0, 360, 30.0))
        heading = min(candidates, key=misfit)
        for _ in range(3):
            heading += self._heading_correction(sample, rotation(vertical, heading))
        turn = rotation(vertical, heading)
        est = self._predict(centred, turn, *box(box_sample @ turn, self.box_quantile))
        return est + centre[:, None], float(heading)

    def _heading_correction(self, centred: np.ndarray, turn: np.ndarray) -> float:
        """Angle that turns the body frame `turn` onto the training shape, after pairing points with estimates.

        The paired points give the subject's mean shape, whose Procrustes angle to the mean
        shape of the training trials corrects a heading known only roughly.
        """
        body = centred @ turn
        est = self._predict(centred, turn, *box(body, self.box_quantile)) @ turn
        paired = np.full_like(est, np.nan)
        for f in range(len(body)):
            valid = np.flatnonzero(~np.isnan(body[f, :, 0]))
            cost = np.linalg.norm(est[f][:, None] - body[f, valid][None], axis=-1)
            rows, cols = linear_sum_assignment(cost)
            paired[f, rows] = body[f, valid[cols]]
        shape = np.nanmean(paired, axis=0)
        known = ~np.isnan(shape[:, 0])
        return -_mean_shape_angle(shape[known], self.reference_shape_[known])

    # ------------------------------------------------------------------------------ labelling
    def label(self, trial: Trial, progress: Progress | None = None) -> tuple[Trial, dict]:
        """Label a capture: the full autotracking procedure. Returns the labelled trial and a report.

        The labelled trial has one point per marker of the marker set, in order, then the
        points that took no label as `*0`, `*1`, ...; `filled` marks interpolated samples.
        """
        step = progress or (lambda fraction, message: None)
        points = np.ascontiguousarray(trial.points)  # frame by frame, as every stage reads it
        valid = ~np.isnan(points[..., 0])
        if not valid.any():
            raise TrialError(f"{trial.name}: the capture holds no valid points")
        n_frames, n_markers = len(points), len(self.markers_)
        vertical = self._vertical(trial, points)
        step(0.0, "estimating marker positions")
        estimates, heading = self.estimate(points, vertical)
        dt = 1.0 / trial.rate
        gate = self.max_acceleration * 1000.0 * dt * dt + 2 * self.noise + 1.0
        step(0.2, "tracking")
        fragment = tracking.link(points, estimates, gate, 2 * gate, 2 * self.noise)
        span = tracking.spans(fragment)
        counts = valid.sum(axis=1)
        parts = tracking.sections(counts)
        seeds = [start + tracking.seed_frame(counts[start:stop], n_markers) for start, stop in parts]
        # The network is trusted in frames about as complete as those it was trained on; the
        # rest (a subject entering or leaving the volume) are left to the rigid check below.
        trusted = counts >= (1 - self.hide_fraction) * n_markers
        if not trusted[seeds].any():
            trusted[:] = True
        order = sorted((seed for seed in seeds if trusted[seed]), key=lambda seed: -counts[seed])
        alive = [np.unique(fragment[seed][fragment[seed] >= 0]) for seed in order]
        # Long fragments are labelled first, from the network's estimates over their whole life.
        in_trusted = fragment[trusted]
        seen = np.bincount(in_trusted[in_trusted >= 0], minlength=len(span))
        long = seen >= self.sure_length * trial.rate
        costs = tracking.fragment_costs(points, fragment, estimates, self.reach)
        labels, confidence = tracking.assign_labels(costs, span, alive, n_frames, self.reject_cost, long)
        labels = tracking.repair_swaps(points, fragment, labels, span, estimates)
        step(0.6, "checking fragments")
        sure = (labels >= 0) & np.isin(np.arange(len(span)), np.concatenate(alive))
        known = tracking.trajectories(points, fragment, labels, n_markers)
        # Fragments labelled at a seed frame are sure, but a close call among them is checked
        # against where the other markers' rigid donors carry each label.
        doubt = sure & (confidence < self.recheck_confidence)
        ranking = fill.rigid_donors(known)
        labels, confidence = _recheck(points, fragment, labels, confidence, span, known, ranking, doubt,
                                      self.near_reach, self.reject_cost)
        if (~sure).any():
            # The rest (markers seen again after a gap, ghosts, markers seen briefly) are
            # decided against where the sure markers' rigid neighbours carry each missing
            # marker; without such support they stay unlabelled, since a wrong label costs
            # more than a missing one.
            unsure = ~sure[fragment] & (fragment >= 0)
            near = fill.rigid_predictions(known, unsure.any(axis=1), ranking)
            costs = tracking.fragment_costs(points, fragment, near, self.near_reach, ~sure)
            decided = labels >= 0
            labels, again = tracking.assign_labels(costs, span, [], n_frames, self.reject_cost, ~sure, labels)
            confidence = np.where(decided, confidence, again)
        labels = np.where(confidence >= self.min_confidence, labels, -1)
        step(0.8, "filling gaps")
        measured = tracking.trajectories(points, fragment, labels, n_markers)
        markers, filled, gap_report = fill.fill_gaps(measured, int(round(self.max_gap * trial.rate)),
                                                     fill.spline_frames(trial.rate), ranking)
        extra = _unlabelled(points, fragment, labels, span)
        doubtful = self._doubtful(markers, estimates, filled) | _low_confidence(fragment, labels, confidence,
                                                                                  self.review_confidence)
        report = {
            "file": trial.name,
            "frames": n_frames,
            "first_frame": trial.first_frame,
            "rate": trial.rate,
            "vertical_axis": "xyz"[vertical],
            "heading_degrees": round(float(np.degrees(heading)) % 360, 1),
            "point_counts": counts.tolist(),
            "sections": [{"start": int(a), "stop": int(b), "seed": int(s) if trusted[s] else None}
                         for (a, b), s in zip(parts, seeds)],
            "markers": {
                name: {
                    "labelled": round(float((~np.isnan(measured[:, m, 0])).mean()), 6),
                    "gaps_filled": [list(g) for g in gap_report[m]["filled"]],
                    "gaps_left": [list(g) for g in gap_report[m]["left"]],
                }
                for m, name in enumerate(self.markers_)
            },
            "fragments": [
                {"label": self.markers_[labels[f]], "start": int(span[f, 0]), "stop": int(span[f, 1]) + 1,
                 "confidence": round(float(confidence[f]), 3)}
                for f in np.flatnonzero(labels >= 0)
            ],
            "unlabelled_fragments": int((labels < 0).sum()),
            "doubtful_frames": _ranges(doubtful),
        }
        step(1.0, "labelled")
        names = self.markers_ + [f"*{i}" for i in range(extra.shape[1])]
        all_filled = np.concatenate([filled, np.zeros(extra.shape[:2], dtype=bool)], axis=1)
        out = Trial(names, np.concatenate([markers, extra], axis=1), trial.rate, trial.first_frame, vertical,
                    trial.name, trial.subject, all_filled, trial.source)
        return out, report

    def _doubtful(self, labelled: np.ndarray, estimates: np.ndarray, filled: np.ndarray) -> np.ndarray:
        """Frames where a measured label lies farther than `reach` from the network's estimate."""
        far = ((labelled - estimates) ** 2).sum(axis=-1) > self.reach**2
        return (far & ~filled).any(axis=1)

    # ---------------------------------------------------------------------------- persistence
    def save(self, file: str | BinaryIO) -> None:
        """Write the whole model (weights, marker set, normalisation, metrics, versions) to one file."""
        torch.save(
            {
                "format": FORMAT,
                "params": self.get_params(),
                "markers": self.markers_,
                "scaling": self.scaling_,
                "reference_shape": torch.as_tensor(self.reference_shape_),
                "weights": self.net_.state_dict(),
                "metrics": self.metrics_,
                "versions": self.versions_,
            },
            file,
        )

    @classmethod
    def load(cls, file: str | BinaryIO) -> "Labeller":
        """Read a model written by `save`; a file that is not one gives ModelFileError."""
        name = file if isinstance(file, str) else getattr(file, "name", "model")
        try:
            state = torch.load(file, weights_only=True)
        except Exception as error:  # torch raises many types for a bad file
            raise ModelFileError(f"{name}: not an autolabel model file ({error.__class__.__name__})") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise ModelFileError(f"{name}: not an autolabel model file of format {FORMAT}")
        model = cls(**state["params"])
        model.markers_ = state["markers"]
        model.scaling_ = state["scaling"]
        model.reference_shape_ = state["reference_shape"].numpy()
        model.net_ = MarkerNet(int(np.prod(model.grid)), 3 * len(model.markers_), tuple(model.hidden))
        model.net_.load_state_dict(state["weights"])
        model.net_.eval()
        model.metrics_ = state["metrics"]
        model.versions_ = state["versions"]
        return model


def _recheck(points, fragment, labels, confidence, span, known, ranking, doubtful, reach, threshold):
    """Labels and confidences of the `doubtful` fragments, checked against the other markers' rigid donors.

    With the fragment left out of `known` (the labelled trajectories), the donors of its own
    label and of every label free over its span carry each across the fragment's frames;
    the label carried closest wins, if it costs at most `threshold`. With no rigid support
    the label stays. `known` is updated; `ranking` ranks each marker's donors.
    """
    labels, confidence = labels.copy(), confidence.copy()
    for f in np.flatnonzero(doubtful):
        own, start, stop = labels[f], span[f, 0], span[f, 1] + 1
        frames, slots = np.nonzero(fragment[start:stop] == f)
        pick = np.linspace(0, len(frames) - 1, min(len(frames), 20)).astype(int)  # a few frames suffice
        frames, slots = frames[pick] + start, slots[pick]
        taken = labels[(span[:, 0] < stop) & (span[:, 1] >= start) & (labels >= 0)]
        row = np.full(known.shape[1], np.inf)
        for m in np.flatnonzero(~np.isin(np.arange(len(row)), taken[taken != own])):
            present = np.flatnonzero(~np.isnan(known[:, m, 0]))
            ends = [present[present < start][-1:], present[present >= stop][:1]]
            window = known[np.concatenate([ends[0], frames, ends[1]])]
            window[len(ends[0]) : len(ends[0]) + len(frames), own] = np.nan  # the fragment left out
            carried = fill.carried(window, m, ranking, len(ends[0]), len(ends[0]) + len(frames))
            if carried is not None:
                row[m] = np.mean(np.minimum(np.linalg.norm(points[frames, slots] - carried, axis=-1) / reach, 1) ** 2)
        best = int(np.argmin(row))
        if best != own and row[best] <= threshold:
            labels[f] = best
            confidence[f] = float(np.clip(1 - row[best] / max(min(threshold, np.delete(row, best).min()), 1e-9), 0, 1))
            whole = fragment == f
            known[whole.any(axis=1), own] = np.nan
            known[whole.any(axis=1), best] = points[whole]
    return labels, confidence


def _unlabelled(points: np.ndarray, fragment: np.ndarray, labels: np.ndarray, span: np.ndarray) -> np.ndarray:
    """The points of unlabelled fragments `[F, U, 3]`, packed into as few columns as never overlap."""
    column = _pack(span, labels < 0)
    frames, slots = np.nonzero(fragment >= 0)
    keep = labels[fragment[frames, slots]] < 0
    extra = np.full((len(points), int(column.max()) + 1 if (column >= 0).any() else 0, 3), np.nan)
    extra[frames[keep], column[fragment[frames[keep], slots[keep]]]] = points[frames[keep], slots[keep]]
    return extra


def _low_confidence(fragment: np.ndarray, labels: np.ndarray, confidence: np.ndarray, level: float) -> np.ndarray:
    """Frames `[F]` holding a labelled fragment whose confidence is below `level`."""
    doubtful = (labels >= 0) & (confidence < level)
    return (np.where(fragment >= 0, doubtful[np.maximum(fragment, 0)], False)).any(axis=1)


def _pack(span: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Columns for the chosen fragments so that none overlap in time (-1 for the others)."""
    column = np.full(len(span), -1)
    ends: list[int] = []
    for f in np.flatnonzero(chosen)[np.argsort(span[chosen, 0], kind="stable")]:
        c = next((i for i, end in enumerate(ends) if end < span[f, 0]), len(ends))
        if c == len(ends):
            ends.append(0)
        ends[c] = span[f, 1]
        column[f] = c
    return column


def _ranges(flags: np.ndarray) -> list[list[int]]:
    """Runs of True as `[[start, stop], ...]`, stop exclusive."""
    edge = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return [[int(a), int(b)] for a, b in zip(np.flatnonzero(edge == 1), np.flatnonzero(edge == -1))]


def _common_labels(trials: list[Trial]) -> list[str]:
    """Labels present in every trial, in the first trial's order."""
    shared = set(trials[0].labels).intersection(*(t.labels for t in trials[1:]))
    return [label for label in trials[0].labels if label in shared]


def _versions() -> dict:
    import scipy

    from autolabel import __version__

    return {"autolabel": __version__, "torch": str(torch.__version__), "numpy": np.__version__,
            "scipy": scipy.__version__, "python": platform.python_version()}
