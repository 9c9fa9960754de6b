"""Every production job kind and its handler, registered in `HANDLERS`.

Other modules may register more kinds with `handles`; a worker process imports those its
settings name in `worker_handler_modules` (the tests add theirs, in `tests/job_kinds.py`).

A handler takes a `JobContext`, does the work (calling `context.progress` now and then, which
raises if the job must stop) and returns a `Save`: a function that writes its results, called in
the transaction that marks the job succeeded, after the lease is checked. `None` means no result.
"""
from __future__ import annotations

import functools
import io
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import datetime
from typing import Any

from sqlalchemy import select

from autolabel import LabelOptions, Labeller, read_trial, trial_bytes
from autolabel.audit import Finding, audit
from autolabel.trial import Limits, Trial
from autolabel.evaluation import by_subject, leave_one_subject_out
from service.blobs import service as blobs
from service.db import Database
from service.jobs.queue import Lease, Save
from service.markersets.models import MarkerSet
from service.registry import service as registry
from service.registry.models import ModelVersion
from service.schedules import service as schedules
from service.sessions.models import Capture, LabellingResult
from service.sessions.service import latest_result
from service.trials.models import TrainingTrial

AXES = "xyz"


class JobError(Exception):
    """A job that cannot succeed however often it runs (like `TrialError`): no retries."""


@dataclass(frozen=True)
class JobContext:
    """What a handler gets: the leased job, the database, the progress callback and the largest
    capture it may read (the uploads were checked against the same limits)."""

    lease: Lease
    db: Database
    progress: Callable[[float, str], None]
    limits: Limits

    @property
    def payload(self) -> dict[str, Any]:
        return self.lease.payload


Handler = Callable[[JobContext], Save | None]
HANDLERS: dict[str, Handler] = {}


def handles(kind: str) -> Callable[[Handler], Handler]:
    """Register the decorated function as the handler of `kind`."""

    def register(handler: Handler) -> Handler:
        HANDLERS[kind] = handler
        return handler

    return register


def _training_trials(context: JobContext, trial_ids: list[int] | None) -> tuple[MarkerSet, list[TrainingTrial], list]:
    """The payload's marker set, and these of its trials (None: all) as rows and as read."""
    with context.db.transaction() as session:
        marker_set = session.get(MarkerSet, context.payload["marker_set_id"])
        if marker_set is None:
            raise JobError(f"marker set {context.payload['marker_set_id']} does not exist")
        query = select(TrainingTrial).where(TrainingTrial.marker_set_id == marker_set.id)
        if trial_ids is not None:
            query = query.where(TrainingTrial.id.in_(trial_ids))
        rows = session.scalars(query.order_by(TrainingTrial.id)).all()
        missing = sorted(set(trial_ids or ()) - {row.id for row in rows})
        if missing:
            raise JobError(f"marker set {marker_set.id} has no trials {missing}")
        files = [(row, blobs.read(session, row.blob_sha256)) for row in rows]
    trials = [replace(read_trial(row.file_name, data, markers=marker_set.labels, limits=context.limits),
                      subject=row.subject, kind=row.kind) for row, data in files]
    return marker_set, list(rows), trials


def _audit(rows: list[TrainingTrial], trials: list) -> list[tuple[int, Finding]]:
    """`autolabel.audit` of the trials: (trial id, finding) of each suspected swap."""
    named = [replace(trial, name=str(row.id)) for row, trial in zip(rows, trials)]
    return [(int(f["trial"]), f) for f in audit(named)]


@handles("audit")
def audit_trials(context: JobContext) -> Save:
    """Audit all the trials of payload `marker_set_id` for swapped labels; the findings not
    stored before are stored."""
    _, rows, trials = _training_trials(context, None)
    context.progress(0.1, f"auditing {len(trials)} trials")
    found = _audit(rows, trials)

    def save(session) -> dict[str, Any]:
        registry.record_findings(session, found, context.lease.job_id)
        return {"trials": len(rows), "findings": len(found)}

    return save


@handles("train")
def train(context: JobContext) -> Save:
    """Train a new model version: payload `marker_set_id`, `trial_ids`, `params` (Labeller's),
    `force`. The trials are audited first: training on unresolved findings needs `force`, and
    the manifest lists each trial's findings."""
    payload = context.payload
    marker_set, rows, trials = _training_trials(context, payload["trial_ids"])
    context.progress(0.0, f"auditing {len(trials)} trials")
    found = _audit(rows, trials)
    with context.db.transaction() as session:  # kept even if training is refused: the next request sees them
        registry.record_findings(session, found, context.lease.job_id)
    with context.db.transaction() as session:
        if not payload.get("force"):
            try:
                registry.require_resolved(session, payload["trial_ids"])
            except registry.RegistryError as error:
                raise JobError(str(error)) from None
        findings = {}
        for finding in registry.trial_findings(session, payload["trial_ids"]):
            out = registry.finding_out(finding)
            findings.setdefault(finding.trial_id, []).append(out.model_dump(
                mode="json", include={"id", "labels", "start", "stop", "evidence", "state"}))
    vertical = AXES.index(marker_set.vertical_axis) if marker_set.vertical_axis else None
    params = {"markers": marker_set.labels, "vertical": vertical, **payload.get("params", {})}
    subjects = sorted({trial.subject for trial in trials})
    fits = len(subjects) + 1 if payload.get("cross_validate") and len(subjects) > 1 else 1
    if fits > 1:
        validation = cross_validate(params, trials, _span(context.progress, 0, (fits - 1) / fits))
    else:
        reason = "one subject: none to hold out" if len(subjects) == 1 else "not requested"
        validation = {"possible": False, "reason": reason}
    model = Labeller(**params).fit(trials, progress=_span(context.progress, (fits - 1) / fits, 1))
    artifact = io.BytesIO()
    model.save(artifact)
    dataset = [{"trial_id": row.id, "sha256": row.blob_sha256, "subject": row.subject,
                "file_name": row.file_name, "kind": row.kind, "capture_id": row.capture_id, "revision": row.revision,
                "findings": findings.get(row.id, [])} for row in rows]

    def save(session) -> dict[str, Any]:
        version = registry.create_version(
            session,
            marker_set.id,
            artifact_sha256=blobs.store_bytes(session, artifact.getvalue()).sha256,
            params=model.get_params(),
            library_versions=model.versions_,
            training_job_id=context.lease.job_id,
            dataset=dataset,
            metrics={**model.metrics_, "cross_validation": validation},
        )
        return {"model_version_id": version.id, "version": version.version}

    return save


CV_CAPTURES = {"heading": None, "occlusion_rate": 0.5, "ghost_rate": 0.5}
"""How cross-validation simulates captures: any heading, occlusions, ghosts; shuffled."""


def cross_validate(params: dict[str, Any], trials: list, progress: Callable[[float, str], None]) -> dict[str, Any]:
    """Leave one subject out (`autolabel.evaluation`, as `autolabel evaluate --loso` does): per
    held-out subject, the worst one, overall, and per movement kind of the held-out trials."""
    scores = leave_one_subject_out(by_subject(trials), params, {"captures": CV_CAPTURES}, progress=progress)["captures"]
    return {"possible": True, "captures": CV_CAPTURES, "subjects": {row["subject"]: row for row in scores.rows},
            "worst": scores.worst["subject"], "overall": scores.total, "kinds": scores.kinds}


def _span(progress: Callable[[float, str], None], start: float, stop: float):
    """A progress callback for a part of the work that covers `start` to `stop` of the whole."""
    return lambda fraction, message: progress(start + fraction * (stop - start), message)


@dataclass(frozen=True)
class StaticFile:
    """The static trial of a capture's session: its file name and data, labelled already by
    the model version of the job (`labelled`) or still to be labelled."""

    name: str
    data: bytes
    labelled: bool


def _session_static(session, capture: Capture, version: ModelVersion) -> StaticFile | None:
    """The static trial of the capture's session (None: it has none, or the capture is it): the
    latest revision of its labelling if the same model version made it, else its capture."""
    static_id = capture.session.static_capture_id
    if static_id is None or static_id == capture.id:
        return None
    static = session.get(Capture, static_id)
    latest = latest_result(session, static)
    if latest is not None and latest.model_version_id == version.id:
        return StaticFile(static.file_name, blobs.read(session, latest.labelled_sha256), labelled=True)
    return StaticFile(static.file_name, blobs.read(session, static.blob_sha256), labelled=False)


def _calibration(model: Labeller, static: StaticFile, options: LabelOptions, context: JobContext,
                 progress: Callable[[float, str], None]) -> Trial:
    """The labelled static trial: read from its labelling, or labelled here (its own label job
    stores its labelling)."""
    if static.labelled:
        return replace(read_trial("labelled.c3d", static.data, limits=context.limits), name=static.name)
    trial = read_trial(static.name, static.data, limits=context.limits)
    return model.label(trial, progress=lambda f, m: progress(f, f"static trial {static.name}: {m}"),
                       options=options)[0]


@handles("label")
def label(context: JobContext) -> Save:
    """Label a capture: payload `capture_id`, `model_version_id` (default: the marker set's
    production version when the job starts) and `options` (`autolabel.LabelOptions`' fields).

    A capture of a session that has a static trial is labelled with the static trial's labelling
    as the subject's calibration: its latest revision if this model version made it, or else
    the static trial labelled here first."""
    payload = context.payload
    with context.db.transaction() as session:
        capture = session.get(Capture, payload["capture_id"])
        if capture is None:
            raise JobError(f"capture {payload['capture_id']} does not exist")
        marker_set_id = capture.session.marker_set_id
        if "model_version_id" in payload:
            version = session.get(ModelVersion, payload["model_version_id"])
        else:
            version = registry.resolve(session, marker_set_id, registry.PRODUCTION)
        if version is None or version.marker_set_id != marker_set_id:
            raise JobError(f"marker set {marker_set_id} has no such model: train one first")
        data = blobs.read(session, capture.blob_sha256)
        static = _session_static(session, capture, version)
    model = _model(context.db, version.artifact_sha256, f"marker set {marker_set_id}'s model version {version.version}")
    options = LabelOptions(**payload.get("options", {}))
    progress = context.progress
    calibration = None
    if static is not None:
        first = 0.0 if static.labelled else 0.3
        calibration = _calibration(model, static, options, context, _span(progress, 0, first))
        progress = _span(progress, first, 1)
    capture_trial = read_trial(capture.file_name, data, limits=context.limits)
    labelled, report = model.label(capture_trial, progress=progress, options=options, static=calibration)
    output = trial_bytes(labelled, "c3d")

    def save(session) -> dict[str, Any]:
        result = LabellingResult(
            capture_id=capture.id,
            model_version_id=version.id,
            job_id=context.lease.job_id,
            labelled_sha256=blobs.store_bytes(session, output).sha256,
            report=report,
        )
        session.add(result)
        session.flush()
        return {"result_id": result.id, "model_version_id": version.id, "version": version.version}

    return save


@handles("schedule-tick")
def schedule_tick(context: JobContext) -> Save:
    """Run a schedule for one fire time: payload `schedule_id`, `fire_at` (ISO 8601). The run
    and its label jobs are written with the tick's success; a fire time runs once."""
    schedule_id, fire_at = context.payload["schedule_id"], datetime.fromisoformat(context.payload["fire_at"])

    def save(session) -> dict[str, Any]:
        made = schedules.run(session, schedule_id, fire_at, context.lease.job_id)
        if made is None:
            return {"schedule_run_id": None, "label_job_ids": []}
        return {"schedule_run_id": made.id, "label_job_ids": made.label_job_ids}

    return save


@functools.lru_cache(maxsize=4)
def _model(db: Database, sha256: str, name: str) -> Labeller:
    """A model artifact, loaded once per process (versions are immutable); an error names it `name`."""
    with db.transaction() as session:
        file = io.BytesIO(blobs.read(session, sha256))
    file.name = name
    return Labeller.load(file)
