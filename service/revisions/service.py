"""Revisions of a capture: corrections and restores make new ones, reviews judge them, and
accepted captures become training trials. Each revision is a `LabellingResult` row."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import PurePath

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session, joinedload

from autolabel import read_trial, trial_bytes
from autolabel.corrections import Edit, EditError, correct
from autolabel.trial import Limits
from service.blobs import service as blobs
from service.errors import Problem
from service.markersets.models import MarkerSet
from service.revisions.models import Review, ReviewState
from service.revisions.schemas import CorrectionsOut
from service.sessions.models import Capture, CaptureSession, LabellingResult
from service.sessions.service import latest_reviews, revision
from service.trials.models import TrainingTrial


def history(session: Session, capture: Capture) -> list[LabellingResult]:
    """The capture's revisions, oldest first."""
    return list(session.scalars(select(LabellingResult).where(LabellingResult.capture_id == capture.id)
                                .options(joinedload(LabellingResult.model_version))
                                .order_by(LabellingResult.number)))


def _locked_latest(session: Session, capture: Capture) -> LabellingResult:
    """The latest revision, with the capture locked until the transaction ends (PostgreSQL;
    SQLite writes one at a time), so that revisions are made one after the other."""
    session.execute(select(Capture.id).where(Capture.id == capture.id).with_for_update())
    return revision(session, capture)


def apply_correction(session: Session, capture: Capture, edits: list[Edit], *, author: str,
                     reason: str, limits: Limits) -> LabellingResult:
    """A new revision (flushed): the latest one with `edits` applied, or a 422 problem that
    names the edit that cannot apply (and then nothing is stored)."""
    base = _locked_latest(session, capture)
    markers = session.get(MarkerSet, capture.session.marker_set_id).labels
    trial = read_trial("labelled.c3d", blobs.read(session, base.labelled_sha256), limits=limits)
    try:
        corrected, report = correct(trial, base.report, markers, edits)
    except EditError as error:
        raise Problem(422, str(error), kind="invalid-edit",
                      errors=[{"edit": error.index, "op": error.op, "message": error.message}]) from None
    return _add(session, base, author, reason, [dataclasses.asdict(edit) for edit in edits],
                blobs.store_bytes(session, trial_bytes(corrected, "c3d")).sha256, report)


def restore(session: Session, capture: Capture, number: int, *, author: str, reason: str) -> LabellingResult:
    """A new revision (flushed) equal to revision `number`: undo that keeps the history."""
    _locked_latest(session, capture)
    source = revision(session, capture, number)
    return _add(session, source, author, reason or f"restore revision {number}", [],
                source.labelled_sha256, source.report)


def _add(session: Session, parent: LabellingResult, author: str, reason: str, edits: list,
         labelled_sha256: str, report: dict) -> LabellingResult:
    result = LabellingResult(capture_id=parent.capture_id, parent=parent.number,
                             model_version_id=parent.model_version_id, job_id=None, author=author,
                             reason=reason, edits=edits, labelled_sha256=labelled_sha256, report=report)
    session.add(result)
    session.flush()
    return result


def review(session: Session, capture: Capture, state: ReviewState, number: int | None,
           author: str) -> Review:
    """Record the review of revision `number` (None: the latest) of the capture (flushed)."""
    made = Review(capture_id=capture.id, result_id=revision(session, capture, number).id, state=state,
                  author=author)
    session.add(made)
    session.flush()
    return made


def promote(session: Session, captures: list[Capture]) -> list[TrainingTrial]:
    """Make the captures training trials of their marker set, each as its accepted revision
    (flushed); a 409 problem naming those whose latest revision is not accepted, and then none
    is. A capture promoted before keeps its trial, which then holds the revision accepted now."""
    reviews = latest_reviews(session, [capture.id for capture in captures])
    latest = dict(session.execute(select(LabellingResult.capture_id, func.max(LabellingResult.number))
                                  .where(LabellingResult.capture_id.in_([c.id for c in captures]))
                                  .group_by(LabellingResult.capture_id)).all())
    refused = []
    for capture in captures:
        review = reviews.get(capture.id)
        if review is None or review.state != "accepted":
            refused.append(f"capture {capture.id} ({capture.file_name}) is not accepted"
                           + (f": its review is {review.state}" if review else ""))
        elif review.result.number != latest[capture.id]:
            refused.append(f"capture {capture.id} ({capture.file_name}): revision "
                           f"{review.result.number} was accepted, but revision {latest[capture.id]} "
                           "is newer: review it")
    if refused:
        raise Problem(409, "; ".join(refused), kind="not-accepted")
    return [_training_trial(session, capture, reviews[capture.id].result) for capture in captures]


def _training_trial(session: Session, capture: Capture, result: LabellingResult) -> TrainingTrial:
    lab_session: CaptureSession = capture.session
    marker_set = session.get(MarkerSet, lab_session.marker_set_id)
    trial = session.scalars(select(TrainingTrial).where(TrainingTrial.capture_id == capture.id)).first()
    same_file = session.scalars(select(TrainingTrial).where(
        TrainingTrial.marker_set_id == marker_set.id,
        TrainingTrial.blob_sha256 == result.labelled_sha256)).first()
    if same_file is not None:  # promoted already as this revision (or this very file uploaded)
        return same_file
    stem = PurePath(capture.file_name).stem
    if trial is None:
        trial = TrainingTrial(marker_set_id=marker_set.id, file_name=f"{stem}.labelled.c3d",
                              subject=lab_session.subject or stem, labels=marker_set.labels,
                              frames=capture.frames, rate=capture.rate, capture_id=capture.id)
        session.add(trial)
    trial.blob_sha256, trial.revision = result.labelled_sha256, result.number
    session.flush()
    return trial


@dataclass(frozen=True)
class CorrectionFigures:
    """What people made of a model version's labellings."""

    labelled_frames: int = 0
    """Frames of the captures it labelled (each labelling)."""
    edits: int = 0
    """Edits in the corrections of its labellings."""
    reviewed_captures: int = 0
    """Captures whose newest review is of a revision of its labelling."""
    accepted_unedited: int = 0
    """Of those, the ones accepted as the labeller left them."""

    def out(self) -> CorrectionsOut:
        frames, reviewed = self.labelled_frames, self.reviewed_captures
        return CorrectionsOut(labelled_frames=frames, edits=self.edits,
                              per_100_frames=100 * self.edits / frames if frames else None,
                              reviewed_captures=reviewed,
                              accepted_unedited=self.accepted_unedited / reviewed if reviewed else None)


def correction_figures(session: Session,
                       version_ids: list[int] | Select | None = None) -> dict[int, CorrectionFigures]:
    """The correction figures per model version id (of the versions `version_ids` lists or
    selects; None: all), in three queries. Versions without labellings or reviews are left out."""
    only = (lambda query: query) if version_ids is None else \
        (lambda query: query.where(LabellingResult.model_version_id.in_(version_ids)))
    labelled = only(select(LabellingResult.model_version_id, func.sum(Capture.frames))
                    .join(Capture, Capture.id == LabellingResult.capture_id)
                    .where(LabellingResult.job_id.is_not(None))
                    .group_by(LabellingResult.model_version_id))
    figures = {version: {"labelled_frames": int(frames)} for version, frames in session.execute(labelled)}
    corrections = only(select(LabellingResult.model_version_id, LabellingResult.edits)
                       .where(LabellingResult.job_id.is_(None)))
    for version, edits in session.execute(corrections):
        counts = figures.setdefault(version, {})
        counts["edits"] = counts.get("edits", 0) + len(edits)
    newest = select(func.max(Review.id)).group_by(Review.capture_id)
    reviewed = only(select(LabellingResult.model_version_id, Review.state, LabellingResult.job_id)
                    .join(Review, Review.result_id == LabellingResult.id).where(Review.id.in_(newest)))
    for version, state, job_id in session.execute(reviewed):
        counts = figures.setdefault(version, {})
        counts["reviewed_captures"] = counts.get("reviewed_captures", 0) + 1
        unedited = state == "accepted" and job_id is not None
        counts["accepted_unedited"] = counts.get("accepted_unedited", 0) + unedited
    return {version: CorrectionFigures(**counts) for version, counts in figures.items()}
