"""The Labeller: learns marker positions from sensor readings, and labels captures."""
from __future__ import annotations

import dataclasses
import json
import os
import platform
import warnings
import zipfile
from typing import Callable, BinaryIO

import numpy as np

from autolabel import fill, geometry, review, tracking
from autolabel.assignment import pair_frames
from autolabel.intervals import pack, runs
from autolabel.network import MarkerNet, sensor_readings, torch_layers
from autolabel.normalise import body_radius, box, centroids, detect_vertical, on_body, principal_heading, rotation
from autolabel.params import LabelOptions, TrainingParams, check
from autolabel.report import Calibration, FragmentReport, Found, MarkerReport, Report, Section
from autolabel.tracking import Fragments, Labelling
from autolabel.trial import Trial, TrialError

Progress = Callable[[float, str], None]
FORMAT = "autolabel-model/3"  # an npz file: the arrays, and "meta", JSON of everything else
TORCH_FORMAT = "autolabel-model/1"  # before: a torch.save file, which only torch can read
CAPTURE_BOX_FORMAT = "autolabel-model/2"  # before: npz, its network trained in each trial's own sensor box
PREDICT_CHUNK = 2048  # frames per pass through the network: bounds its working memory
MIN_EPOCH = 10_000  # augmented frames per epoch at least, so that small training sets train enough
PROGRESS_STEPS = 10  # training steps between two progress reports (a fraction of a second each)
SCALING_FRAMES = 8192  # augmented frames whose extremes set the input and output scaling
# Ghosts in training: as many as the ghost rate allows, each near a marker. Chosen by hand;
# the spread is a little above that of the ghosts of simulated captures (simulate._ghosts, 50 mm).
TRAINING_GHOSTS = 4
GHOST_SPREAD = 60.0  # mm, standard deviation about the marker
# The heading search (estimate). Headings are tried every 30 degrees: the network is trained
# within heading_jitter (20) of the reference heading, so one candidate lies well inside that.
HEADING_STEP = 30.0  # degrees
# Frames, spread over the capture, that judge each candidate heading. Neighbouring candidates
# often fit about equally (both lie within the training's heading jitter) and the corrections
# below bring either to the same heading: with 40 frames, 1 of 24 simulated captures picked the
# neighbour of the 120-frame choice, and its labels and points came out the same (with 20: 3).
SEARCH_FRAMES = 40
HEADING_FRAMES = 120  # frames, spread over the capture, whose mean shape corrects the heading found
# Procrustes corrections after the search. On five simulated captures the first turned the
# heading by 2-12 degrees, the second by under 0.1 and a third would by under 0.002.
HEADING_CORRECTIONS = 2


class ModelFileError(TrialError):
    """A model file that cannot be loaded (corrupt, or from an incompatible version)."""


class NotFittedError(ValueError, AttributeError):
    """A Labeller used before it was trained (`fit`) or loaded (`load`)."""


def _scale(x, lo, hi):
    return (x - lo) / (hi - lo) * 0.5 + 0.25


def _unscale(y, lo, hi):
    return (y - 0.25) / 0.5 * (hi - lo) + lo


def _mean_shape_angle(shape: np.ndarray, reference: np.ndarray) -> float:
    """Rotation about the vertical (radians) that best maps `shape` onto `reference` (2-D Procrustes)."""
    a, b = shape[:, :2], reference[:, :2]
    return float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))


class Labeller(TrainingParams):
    """Autolabeller for one marker set, after Holzreiter (2005), in the style of scikit-learn.

    The training parameters (`TrainingParams`, keyword-only) are stored as given and checked
    by `fit`, which learns the network (attributes ending in `_`); `label` labels a capture
    with `LabelOptions`; `save`/`load` round-trip everything through one file.
    """

    # ----------------------------------------------------------------------------- training
    def fit(self, trials: list[Trial], progress: Progress | None = None) -> "Labeller":
        """Learn the marker set's network from labelled trials; returns self."""
        import torch

        self.validate_params()
        if not trials:
            raise TrialError("no training trials given")
        markers = list(self.markers) if self.markers else _common_labels(trials)
        if len(markers) < 3:
            raise TrialError("the training trials share fewer than 3 marker labels")
        unseen = [m for m in markers if not any(m in trial.labels for trial in trials)]
        if unseen:
            raise TrialError(f"no training trial labels {', '.join(unseen)}")
        tracks = [trial.positions(markers) for trial in trials]  # a marker a trial lacks: hidden throughout
        torch.manual_seed(self.seed)
        self.geometry_ = geometry.learn(tracks)
        shapes, units, sizes, reference, radii = [], [], [], None, []
        for trial, points in zip(trials, tracks):
            vertical = self._vertical(trial, points)
            centred = points - centroids(points)[:, None]
            radii.append(body_radius(centred))
            flat = centred @ rotation(vertical, 0.0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a marker the trial lacks: all NaN
                mean_shape = np.nanmean(flat, axis=0)
            if reference is None:
                heading = principal_heading(flat)
                reference = mean_shape @ rotation(2, heading)
            else:
                heading = -_mean_shape_angle(np.nan_to_num(mean_shape), np.nan_to_num(reference))
            body = flat @ rotation(2, heading)
            sizes.append(geometry.relative_size(self.geometry_, points))
            units.append(np.stack(box(body, self.box_quantile)) / sizes[-1])
            shapes.append(body)
        self.box_ = np.mean(units, axis=0)  # the training subjects' sensor box at size 1, whatever they did
        boxes = [np.broadcast_to(self.box_ * size, (len(body), 2, 3)) for body, size in zip(shapes, sizes)]
        self.markers_ = markers
        self.body_radius_ = max(radii)
        self.reference_shape_ = np.nanmean(np.concatenate(shapes), axis=0)
        pool = torch.as_tensor(np.concatenate(shapes), dtype=torch.float32)
        pool_box = torch.as_tensor(np.concatenate(boxes), dtype=torch.float32)
        self.scaling_ = self._fit_scaling(pool, pool_box)
        layers = torch_layers(int(np.prod(self.grid)), 3 * len(markers), self.hidden)
        loss = self._train(layers, pool, pool_box, progress)
        self.net_ = MarkerNet.from_torch(layers)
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
        """Inputs (sensor readings) and targets (box units) for a batch of pool frames."""
        import torch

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
        host = torch.randint(0, m, (b, TRAINING_GHOSTS), generator=generator)
        ghosts = torch.gather(torch.nan_to_num(markers), 1, host[..., None].expand(-1, -1, 3))
        ghosts = ghosts + torch.randn(ghosts.shape, generator=generator) * GHOST_SPREAD
        present = torch.rand(b, TRAINING_GHOSTS, generator=generator) < self.ghost_rate / TRAINING_GHOSTS
        ghosts = torch.where(present[..., None], ghosts, torch.nan)
        cloud = torch.cat([seen, ghosts], dim=1)
        centre = torch.nanmean(cloud, dim=1, keepdim=True)
        grid = torch.tensor(self.grid, dtype=torch.float32)
        to_box = lambda p: (p - centre - lo[:, None]) / (hi - lo)[:, None] * grid  # noqa: E731
        return torch.from_numpy(sensor_readings(to_box(cloud).numpy(), self.grid)), to_box(markers)

    def _fit_scaling(self, pool, pool_box) -> dict[str, np.ndarray]:
        """Input and output ranges `[S]`, `[3M]` (float32) that scale both to 0.25-0.75."""
        import torch

        generator = torch.Generator().manual_seed(self.seed)
        index = torch.randint(0, len(pool), (SCALING_FRAMES,), generator=generator)
        inputs, targets = self._augment(pool, pool_box, index, generator)
        targets = torch.nan_to_num(targets.flatten(1), nan=0)
        ranges = {"in_lo": inputs.amin(0), "in_hi": inputs.amax(0) + 1e-6,
                  "out_lo": targets.amin(0), "out_hi": targets.amax(0) + 1e-6}
        return {name: value.numpy() for name, value in ranges.items()}

    def _train(self, net, pool, pool_box, progress: Progress | None) -> float:
        import torch
        from tqdm import tqdm

        generator = torch.Generator().manual_seed(self.seed + 1)
        steps_per_epoch = int(np.ceil(max(len(pool), MIN_EPOCH) / self.batch_size))
        total = self.epochs * steps_per_epoch
        optimiser = torch.optim.AdamW(net.parameters(), lr=self.learning_rate, weight_decay=1e-4)
        schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=self.learning_rate, total_steps=total)
        s = {name: torch.from_numpy(value) for name, value in self.scaling_.items()}
        net.train()
        running = 0.0
        bar = tqdm(range(total), desc="training", unit="step", disable=None, leave=False)
        for step in bar:
            index = torch.randint(0, len(pool), (self.batch_size,), generator=generator)
            inputs, targets = self._augment(pool, pool_box, index, generator)
            targets = _scale(targets.flatten(1), s["out_lo"], s["out_hi"])
            known = ~torch.isnan(targets)
            output = net(_scale(inputs, s["in_lo"], s["in_hi"]))
            loss = ((output - torch.nan_to_num(targets)) ** 2 * known).sum() / known.sum()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            running = 0.98 * running + 0.02 * loss.item() if step else loss.item()
            if progress and step % PROGRESS_STEPS == 0:  # often: a cancelled job stops at its next report
                progress(step / total, f"training epoch {step // steps_per_epoch + 1}/{self.epochs}")
        return running

    # ---------------------------------------------------------------------------- estimation
    def _predict(self, centred: np.ndarray, turn: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 centre: np.ndarray | None = None) -> np.ndarray:
        """Estimated marker positions `[F, M, 3]` for centred points `[F, N, 3]` (world axes, mm),
        relative to the centre: `centre` `[F, 3]`, where given, is what centres the points (taken
        off chunk by chunk: no capture-sized copy).

        `turn` takes world axes to the body frame (body = world @ turn), whose box is `lo`-`hi`.
        """
        self._check_is_fitted()
        to_units = (np.asarray(self.grid, dtype=np.float64) / (hi - lo)).astype(np.float32)
        origin, forward = lo.astype(np.float32), turn.astype(np.float32)
        s = self.scaling_
        out = np.empty((len(centred), len(self.markers_), 3))
        # the box's origin and scale repeated for every point and every marker, to work on whole
        # frames (flat): numpy's loops over three values at a time took four times as long
        points_origin, points_units = np.tile(origin, centred.shape[1]), np.tile(to_units, centred.shape[1])
        markers_origin, markers_units = np.tile(origin, len(self.markers_)), np.tile(to_units, len(self.markers_))
        for start in range(0, len(centred), PREDICT_CHUNK):
            chunk = centred[start : start + PREDICT_CHUNK]
            if centre is not None:
                chunk = chunk - centre[start : start + PREDICT_CHUNK, None]
            chunk = chunk.astype(np.float32)
            units = ((chunk @ forward).reshape(len(chunk), -1) - points_origin) * points_units
            readings = _scale(sensor_readings(units.reshape(chunk.shape), self.grid), s["in_lo"], s["in_hi"])
            body = _unscale(self.net_(readings), s["out_lo"], s["out_hi"]) / markers_units + markers_origin
            out[start : start + len(chunk)] = body.reshape(len(chunk), -1, 3) @ forward.T
        return out

    def estimate(self, points: np.ndarray, vertical: int) -> tuple[np.ndarray, float]:
        """Network estimates `[F, M, 3]` (world mm) for anonymous points, and the heading used.

        The heading is searched: the network is asked under every candidate heading, its
        estimates label the points frame by frame, and the heading whose labelling best keeps
        the training subjects' rigid distances wins. (The estimates' plain distance to the
        points cannot tell a standing body's front from its back: a static pose in a running
        model faced backwards.) The sensor box is the training subjects' (`box_`), scaled to this
        subject's size as that labelling finds it (`geometry.relative_size`), not the capture's
        own extent: a drop jump's raised arms and deep landing made its box a tenth taller than
        walking's, and a walking model labelled one marker along down both legs.
        """
        centre = centroids(points)
        frames = np.flatnonzero(~np.isnan(centre[:, 0]))

        def spread(n: int) -> np.ndarray:  # n frames spread over the capture, centred
            chosen = frames[np.linspace(0, len(frames) - 1, min(len(frames), n)).astype(int)]
            return points[chosen] - centre[chosen, None]

        search, sample = spread(SEARCH_FRAMES), spread(HEADING_FRAMES)

        candidates = np.radians(np.arange(0, 360, HEADING_STEP))
        heading = min(candidates, key=lambda h: geometry.shape_misfit(
            self.geometry_, self._paired(search, rotation(vertical, h))))
        for _ in range(HEADING_CORRECTIONS):
            correction, paired = self._heading_correction(sample, rotation(vertical, heading))
            heading += correction
        # the last correction's pairing, under a heading a tenth of a degree or less from the final one
        size = geometry.relative_size(self.geometry_, paired)
        est = self._predict(points, rotation(vertical, heading), *(self.box_ * size), centre=centre)
        est += centre[:, None]  # in place: one capture-sized array fewer
        return est, float(heading)

    def _heading_correction(self, centred: np.ndarray, turn: np.ndarray) -> tuple[float, np.ndarray]:
        """Angle that turns the body frame `turn` onto the training shape, and the points paired
        with the estimates under `turn` (`_paired`) that gave it.

        The paired points give the subject's mean shape, whose Procrustes angle to the mean
        shape of the training trials corrects a heading known only roughly.
        """
        paired = self._paired(centred, turn)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker the capture lacks: never paired
            shape = np.nanmean(paired @ turn, axis=0)
        known = ~np.isnan(shape[:, 0])
        return -_mean_shape_angle(shape[known], self.reference_shape_[known]), paired

    def _paired(self, centred: np.ndarray, turn: np.ndarray) -> np.ndarray:
        """The points `[F, M, 3]` paired one to one with the network's estimates under the body
        frame `turn` (in the training subjects' box), frame by frame (optimal assignment): a
        labelling of the frames."""
        est = self._predict(centred, turn, *self.box_)
        slots = pair_frames(est, centred)  # [F, M], -1: none
        paired = centred[np.arange(len(centred))[:, None], np.maximum(slots, 0)]
        paired[slots < 0] = np.nan
        return paired

    # ------------------------------------------------------------------------------ labelling
    def label(self, trial: Trial, progress: Progress | None = None, *,
              options: LabelOptions | None = None, static: Trial | None = None) -> tuple[Trial, Report]:
        """Label a capture: the full autotracking procedure. Returns the labelled trial and a report.

        The labelled trial has one point per marker of the marker set, in order, then the
        points that took no label as `*0`, `*1`, ...; `filled` marks interpolated samples.
        `static`, a labelled trial of the same subject (its static trial, labelled first),
        calibrates the subject's geometry; without it the capture calibrates itself.
        """
        step = progress or (lambda fraction, message: None)
        options = options or LabelOptions()
        self._check_is_fitted()
        points = np.ascontiguousarray(trial.points)  # frame by frame, as every stage reads it
        body = on_body(points, self.body_radius_)  # far points (reflections) neither estimate nor seed
        counts = (~np.isnan(body[..., 0])).sum(axis=1)
        if not counts.any():
            raise TrialError(f"{trial.name}: the capture holds no valid points")
        n_markers = len(self.markers_)
        vertical = self._vertical(trial, body)
        step(0.0, "estimating marker positions")
        estimates, heading = self.estimate(body, vertical)
        del body  # capture-sized, as the estimates are: each freed when the stages that read it are done
        step(0.2, "tracking")
        gate = options.max_acceleration * 1000.0 / trial.rate**2 + 2 * self.noise + 1.0
        fragments = tracking.track(points, estimates, gate, 2 * self.noise)
        seeds = tracking.seeding(counts, n_markers, self.hide_fraction)
        network_costs = tracking.fragment_costs(fragments, estimates, options.reach)
        labelling = tracking.label_from_network(fragments, network_costs, seeds, counts,
                                                options.sure_length * trial.rate, options.reject_cost)
        labelling = tracking.repair_swaps(fragments, labelling, estimates)
        fragments, labelling, network_costs = tracking.hand_over(fragments, labelling, network_costs, estimates,
                                                                 options.reach, options.reject_cost)
        del estimates
        step(0.6, "checking fragments")
        ranking = fill.rigid_donors(fragments.trajectories(labelling, n_markers), tracking.distance_moments)
        seeded = np.isin(np.arange(len(fragments.spans)), np.concatenate(seeds.alive(fragments, counts)))
        sure = (labelling.labels >= 0) & seeded
        labelling = _recheck(fragments, labelling, ranking, sure & (labelling.confidence < options.recheck_confidence),
                             options.near_reach, options.reject_cost)
        labelling = _check_unsure(fragments, labelling, ~sure, ranking, options.near_reach, options.reject_cost)
        # The network proposes; the subject's rigid geometry disposes.
        subject = None if static is None else geometry.calibration(self.geometry_, static.positions(self.markers_))
        decided = geometry.decide(fragments, labelling, network_costs, self.geometry_, options.reject_cost, subject)
        fragments, decided = geometry.take_over(fragments, decided, network_costs, self.geometry_, options.reject_cost)
        labelling = decided.floored(options.min_confidence)
        step(0.8, "filling gaps")
        measured = fragments.trajectories(labelling, n_markers)
        markers, filled, gap_report = fill.fill_gaps(measured, int(round(options.max_gap * trial.rate)),
                                                     fill.spline_frames(trial.rate), ranking)
        doubtful = review.doubtful(fragments, decided, labelling, measured, self.geometry_,
                                   options.sure_length * trial.rate, options.review_confidence, self.noise)
        report = Report(
            file=trial.name, frames=len(points), first_frame=trial.first_frame, rate=trial.rate,
            vertical_axis="xyz"[vertical], heading_degrees=round(float(np.degrees(heading)) % 360, 1),
            point_counts=counts.tolist(),
            sections=[Section(start=int(a), stop=int(b), seed=int(s) if seeds.trusted[s] else None)
                      for (a, b), s in zip(seeds.sections, seeds.seeds)],
            markers={name: MarkerReport(labelled=round(float((~np.isnan(measured[:, m, 0])).mean()), 6),
                                        gaps_filled=gap_report[m]["filled"], gaps_left=gap_report[m]["left"])
                     for m, name in enumerate(self.markers_)},
            fragments=[FragmentReport(label=self.markers_[labelling.labels[f]], start=int(fragments.spans[f, 0]),
                                      stop=int(fragments.spans[f, 1]) + 1,
                                      confidence=round(float(labelling.confidence[f]), 3))
                       for f in np.flatnonzero(labelling.labels >= 0)],
            unlabelled_fragments=int((labelling.labels < 0).sum()),
            doubtful_frames=_ranges(doubtful),
            calibration=_calibration_report(static, subject),
            found=self._found(trial, seeds),
        )
        step(1.0, "labelled")
        extra = _unlabelled(fragments, labelling)
        names = self.markers_ + [f"*{i}" for i in range(extra.shape[1])]
        all_filled = np.concatenate([filled, np.zeros(extra.shape[:2], dtype=bool)], axis=1)
        out = Trial(names, np.concatenate([markers, extra], axis=1), trial.rate, trial.first_frame, vertical,
                    trial.name, trial.subject, all_filled, trial.source)
        return out, report

    def _found(self, trial: Trial, seeds: tracking.Seeding) -> Found:
        """How `label` found the vertical, the heading, the sections and their seeds."""
        vertical = ("given by the model" if self.vertical is not None else "given by the file"
                    if trial.vertical is not None else "the axis along which the body's points spread most")
        trusted = int(np.count_nonzero(seeds.trusted[seeds.seeds]))
        return Found(vertical=vertical,
                     heading=f"of {int(360 / HEADING_STEP)} headings tried, the one whose network labelling best keeps "
                             f"the training distances, then {HEADING_CORRECTIONS} corrections from the subject's mean shape",
                     sections=f"{len(seeds.sections)} between minima of the visible point count",
                     seeds=f"the middle of each section's longest run of its fullest frames; {trusted} of "
                           f"{len(seeds.seeds)} as complete as the training frames")

    def _check_is_fitted(self) -> None:
        if not hasattr(self, "net_"):
            raise NotFittedError("this Labeller is not trained: call `fit`, or `Labeller.load` a model file")

    # ---------------------------------------------------------------------------- persistence
    def save(self, file: str | os.PathLike | BinaryIO) -> None:
        """Write the whole model (weights, marker set, normalisation, metrics, versions) to one
        npz file: plain arrays and a JSON "meta" entry; `load` reads it without torch."""
        self._check_is_fitted()
        meta = {"format": FORMAT, "params": self.get_params(), "markers": self.markers_,
                "metrics": self.metrics_, "versions": self.versions_}
        arrays = {"reference_shape": self.reference_shape_, "body_radius": np.array(self.body_radius_), "box": self.box_,
                  **{f"scaling_{k}": v for k, v in self.scaling_.items()},
                  **{f"geometry_{k}": v for k, v in dataclasses.asdict(self.geometry_).items()}}
        for i, (weight, bias) in enumerate(zip(self.net_.weights, self.net_.biases)):
            arrays[f"weight_{i}"], arrays[f"bias_{i}"] = weight, bias
        if isinstance(file, (str, os.PathLike)):  # np.savez would add ".npz" to the name
            with open(file, "wb") as handle:
                np.savez(handle, meta=np.array(json.dumps(meta)), **arrays)
        else:
            np.savez(file, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, file: str | os.PathLike | BinaryIO) -> "Labeller":
        """Read a model written by `save`; a file that is not one gives ModelFileError."""
        name = str(file) if isinstance(file, (str, os.PathLike)) else getattr(file, "name", "model")
        try:
            with np.load(file, allow_pickle=False) as npz:
                arrays = {key: npz[key] for key in npz.files}
            meta = json.loads(str(arrays.pop("meta")))
        except FileNotFoundError:
            raise ModelFileError(f"{name}: no such file") from None
        except (OSError, EOFError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile) as error:
            if _is_torch_file(file):
                raise _outdated(name, f"{TORCH_FORMAT} (torch)") from None
            raise ModelFileError(f"{name}: not an autolabel model file ({error.__class__.__name__})") from None
        if isinstance(meta, dict) and meta.get("format") == CAPTURE_BOX_FORMAT:
            raise _outdated(name, CAPTURE_BOX_FORMAT)
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ModelFileError(f"{name}: not an autolabel model file of format {FORMAT}")
        try:
            model = cls(**{key: check(TrainingParams, key, value) for key, value in meta["params"].items()})
            layers = range(len(model.hidden) + 1)
            model.net_ = MarkerNet(tuple(arrays[f"weight_{i}"] for i in layers),
                                   tuple(arrays[f"bias_{i}"] for i in layers))
            model.scaling_ = {k: arrays[f"scaling_{k}"] for k in ("in_lo", "in_hi", "out_lo", "out_hi")}
            model.reference_shape_ = arrays["reference_shape"]
            model.body_radius_ = float(arrays["body_radius"])
            model.box_ = arrays["box"]
            model.geometry_ = geometry.Geometry(**{field.name: arrays[f"geometry_{field.name}"]
                                                   for field in dataclasses.fields(geometry.Geometry)})
            model.markers_, model.metrics_, model.versions_ = meta["markers"], meta["metrics"], meta["versions"]
        except (KeyError, TypeError, TrialError) as error:
            raise ModelFileError(f"{name}: an incomplete autolabel model file ({error})") from None
        return model


def _outdated(name: str, file_format: str) -> ModelFileError:
    return ModelFileError(f"{name}: a model file of format {file_format}, which this version no longer reads: "
                          "train the model again (`autolabel train`, or POST /marker-sets/{id}/models)")


def _is_torch_file(file: str | os.PathLike | BinaryIO) -> bool:
    """Whether `file` is a zip archive as torch.save writes it (one folder holding data.pkl)."""
    try:
        if not isinstance(file, (str, os.PathLike)):
            file.seek(0)
        with zipfile.ZipFile(file) as archive:
            return any(entry.endswith("/data.pkl") for entry in archive.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def _calibration_report(static: Trial | None, subject: geometry.Calibration | None) -> Calibration:
    """Which calibration decided the labels, for the report."""
    if subject is not None:
        return Calibration(source="static trial", file=static.name,
                           checks=len(subject.tetrahedra) + len(subject.orders), note="")
    note = "" if static is None else "the static trial's labels break the training distances: not used"
    return Calibration(source="own frames", file=None if static is None else static.name, checks=None, note=note)


def _recheck(fragments: Fragments, labelling: Labelling, ranking: np.ndarray, doubtful: np.ndarray,
             reach: float, threshold: float) -> Labelling:
    """The labelling with the `doubtful` fragments checked against the other markers' rigid donors.

    With the fragment left out of the labelled trajectories, the donors (`ranking`, see
    `fill.rigid_donors`) of its own label and of every label free over its span carry each
    across the fragment's frames; the label carried closest wins, if it costs at most
    `threshold`. With no rigid support the label stays.
    """
    points, ids, span = fragments.points, fragments.ids, fragments.spans
    labels, confidence = labelling.labels.copy(), labelling.confidence.copy()
    known = fragments.trajectories(labelling, len(ranking))
    for f in np.flatnonzero(doubtful):
        own, start, stop = labels[f], span[f, 0], span[f, 1] + 1
        frames, slots = np.nonzero(ids[start:stop] == f)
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
                row[m] = tracking.clipped_cost(points[frames, slots], carried, reach)
        best = int(np.argmin(row))
        if best != own and row[best] <= threshold:
            labels[f] = best
            confidence[f] = tracking.label_confidence(row, best, threshold)
            whole = ids == f
            known[whole.any(axis=1), own] = np.nan
            known[whole.any(axis=1), best] = points[whole]
    return Labelling(labels, confidence)


def _check_unsure(fragments: Fragments, labelling: Labelling, unsure: np.ndarray, ranking: np.ndarray,
                  reach: float, threshold: float) -> Labelling:
    """The labelling with the `unsure` fragments (not labelled at a seed frame: markers seen again
    after a gap, ghosts, markers seen briefly) decided against where the labelled markers' rigid
    donors carry each missing marker. Without such support they stay unlabelled, since a wrong
    label costs more than a missing one."""
    if not unsure.any():
        return labelling
    in_unsure = unsure[fragments.ids] & (fragments.ids >= 0)
    near = fill.rigid_predictions(fragments.trajectories(labelling, len(ranking)), in_unsure.any(axis=1), ranking)
    costs = tracking.fragment_costs(fragments, near, reach, unsure)
    return tracking.assign_labels(costs, fragments, [], threshold, unsure, labelling)


def _unlabelled(fragments: Fragments, labelling: Labelling) -> np.ndarray:
    """The points of unlabelled fragments `[F, U, 3]`, packed into as few columns as never overlap."""
    span, unlabelled = fragments.spans, labelling.labels < 0
    column = np.full(len(span), -1)
    column[unlabelled] = pack(span[unlabelled, 0], span[unlabelled, 1] + 1)
    # the trajectories of the unlabelled fragments, each labelled with its column
    return fragments.trajectories(Labelling(column, labelling.confidence), int(column.max()) + 1)


def _ranges(flags: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True as `[(start, stop), ...]`, stop exclusive."""
    return [(int(a), int(b)) for a, b in zip(*runs(flags))]


def _common_labels(trials: list[Trial]) -> list[str]:
    """Labels present in every trial, in the first trial's order."""
    shared = set(trials[0].labels).intersection(*(t.labels for t in trials[1:]))
    return [label for label in trials[0].labels if label in shared]


def _versions() -> dict:
    import scipy
    import torch

    from autolabel import __version__

    return {"autolabel": __version__, "torch": str(torch.__version__), "numpy": np.__version__,
            "scipy": scipy.__version__, "python": platform.python_version()}
