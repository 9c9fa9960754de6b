"""Sessions and captures: adding them, and what state a capture is in."""
from __future__ import annotations

from typing import TYPE_CHECKING

from sqlalchemy import Row, func, select
from sqlalchemy.orm import Session, joinedload

from service.blobs import service as blobs
from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.jobs.schemas import JobOut
from service.errors import Problem
from service.registry.models import ModelVersion
from service.revisions.models import Review
from service.sessions.models import Capture, CaptureSession, LabellingResult
from service.sessions.schemas import CaptureOut, ResultOut, ReviewOut, SessionOut, SessionSummaryOut

if TYPE_CHECKING:
    from service.uploads import Upload


def add_capture(session: Session, lab_session: CaptureSession, upload: Upload) -> Capture:
    """Store a capture (flushed), pending until a label job is enqueued (`label_capture`)."""
    capture = Capture(session_id=lab_session.id, blob_sha256=blobs.store(session, upload.file).sha256,
                      file_name=upload.name, frames=upload.frames, rate=upload.rate)
    session.add(capture)
    session.flush()
    return capture


def static_index(uploads: list[Upload], name: str | None) -> int | None:
    """The index in `uploads` of the file named `name`, the session's static trial (None: no
    name); a 422 problem naming the field and the files if it names none of them, or several."""
    if name is None:
        return None
    matches = [i for i, upload in enumerate(uploads) if upload.name == name]
    if len(matches) != 1:
        names = ", ".join(repr(upload.name) for upload in uploads)
        what = "none" if not matches else f"{len(matches)}"
        raise Problem(422, f"static: {name!r} names {what} of the uploaded files ({names})",
                      kind="invalid-request", errors=[{"field": "static", "value": name,
                                                       "files": [u.name for u in uploads]}])
    return matches[0]


def static_first(lab_session: CaptureSession, captures: list[Capture]) -> list[Capture]:
    """The captures with the session's static trial first: its labelling calibrates the others."""
    return sorted(captures, key=lambda capture: capture.id != lab_session.static_capture_id)


def set_static(session: Session, lab_session: CaptureSession, capture_id: int | None) -> None:
    """Make capture `capture_id` the session's static trial (None: it has none; flushed); a 422
    problem if the capture is not one of the session's."""
    if capture_id is not None and capture_id not in {capture.id for capture in lab_session.captures}:
        raise Problem(422, f"static_capture_id: capture {capture_id} is not a capture of session "
                           f"{lab_session.id}", kind="invalid-request",
                      errors=[{"field": "static_capture_id", "value": capture_id}])
    lab_session.static_capture_id = capture_id
    session.flush()


def label_capture(session: Session, capture: Capture, model_version_id: int | None = None) -> Job:
    """Enqueue a label job for the capture (flushed): with the given version, or else with
    the production version when the job starts."""
    payload = {"capture_id": capture.id}
    if model_version_id is not None:
        payload["model_version_id"] = model_version_id
    job = enqueue(session, "label", payload)
    capture.job_id = job.id
    session.flush()
    return job


def latest_result(session: Session, capture: Capture) -> LabellingResult | None:
    """The capture's latest revision, if any."""
    query = (select(LabellingResult).where(LabellingResult.capture_id == capture.id)
             .order_by(LabellingResult.number.desc()).limit(1))
    return session.scalars(query).first()


def revision(session: Session, capture: Capture, number: int | None = None) -> LabellingResult:
    """The capture's revision `number` (None: the latest); a 404 problem if it has none such."""
    if number is None:
        result = latest_result(session, capture)
    else:
        result = session.scalars(select(LabellingResult).where(
            LabellingResult.capture_id == capture.id, LabellingResult.number == number)).one_or_none()
    if result is None and number is None:
        state = capture_out(session, capture).state
        raise Problem(404, f"capture {capture.id} has no labelling result yet (it is {state})",
                      kind="not-labelled")
    if result is None:
        raise Problem(404, f"capture {capture.id} has no revision {number}", kind="not-found")
    return result


def latest_reviews(session: Session, capture_ids: list[int]) -> dict[int, Review]:
    """The newest review of each of the captures that has one, with the revision reviewed."""
    newest = (select(func.max(Review.id)).where(Review.capture_id.in_(capture_ids))
              .group_by(Review.capture_id))
    query = select(Review).where(Review.id.in_(newest)).options(joinedload(Review.result))
    return {review.capture_id: review for review in session.scalars(query)}


def review_out(review: Review) -> ReviewOut:
    return ReviewOut(state=review.state, revision=review.result.number, author=review.author,
                     at=review.created_at)


def capture_out(session: Session, capture: Capture) -> CaptureOut:
    """The capture as the API shows it, with its state, label job and latest result."""
    return capture_outs(session, [capture])[0]


def capture_outs(session: Session, captures: list[Capture]) -> list[CaptureOut]:
    """The captures as the API shows them, in three queries however many they are."""
    job_ids = [capture.job_id for capture in captures if capture.job_id]
    jobs = {job.id: job for job in session.scalars(select(Job).where(Job.id.in_(job_ids)))}
    newest = (select(func.max(LabellingResult.id))
              .where(LabellingResult.capture_id.in_([capture.id for capture in captures]))
              .group_by(LabellingResult.capture_id))
    results = {row.capture_id: row for row in session.execute(
        select(LabellingResult.capture_id, LabellingResult.id, LabellingResult.number,
               LabellingResult.model_version_id, ModelVersion.version, LabellingResult.job_id,
               LabellingResult.created_at)
        .join(ModelVersion, ModelVersion.id == LabellingResult.model_version_id)
        .where(LabellingResult.id.in_(newest)))}
    reviews = latest_reviews(session, [capture.id for capture in captures])
    return [_capture_out(capture, jobs.get(capture.job_id), results.get(capture.id), reviews.get(capture.id))
            for capture in captures]


def _capture_out(capture: Capture, job: Job | None, result: Row | None, review: Review | None) -> CaptureOut:
    if job is None:
        state = "labelled" if result else "pending"
    else:
        state = "labelled" if job.state == "succeeded" else job.state
    return CaptureOut(id=capture.id, session_id=capture.session_id, file_name=capture.file_name,
                      sha256=capture.blob_sha256, frames=capture.frames, rate=capture.rate,
                      state=state, job=JobOut.model_validate(job) if job else None,
                      result=ResultOut.model_validate(result) if result else None,
                      revision=result.number if result else None,
                      review=review_out(review) if review else None,
                      static=capture.session.static_capture_id == capture.id)


def session_out(session: Session, lab_session: CaptureSession) -> SessionOut:
    """The session with all its captures."""
    summary = SessionSummaryOut.model_validate(lab_session).model_dump()
    return SessionOut(**summary, captures=capture_outs(session, lab_session.captures))
