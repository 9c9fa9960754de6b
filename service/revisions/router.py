"""`/captures/{id}/corrections`, `/revisions`, `/review` and `/promote-to-training`: correct a
labelled capture as data, keep its history, accept it, and make it training data."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from service.deps import CaptureDep, DbSession, KeyFirst, Operator, Reader, SessionDep
from service.errors import problems
from service.revisions import service as revisions
from service.revisions.schemas import Correction, Restore, ReviewIn, RevisionOut
from service.sessions.models import LabellingResult
from service.sessions.schemas import ReviewOut
from service.sessions.service import review_out
from service.trials.schemas import TrialOut
from service.uploads import CaptureLimits

router = APIRouter(tags=["corrections"], responses=problems(401, 403, 404, 422), route_class=KeyFirst)

Number = Annotated[int, Path(ge=1, le=2**31 - 1, description="the revision's number")]


def _out(result: LabellingResult) -> RevisionOut:
    return RevisionOut(number=result.number, parent=result.parent, author=result.author,
                       reason=result.reason, edits=result.edits,
                       model_version=result.model_version.version, created_at=result.created_at)


@router.post("/captures/{capture_id}/corrections", status_code=201, response_model=RevisionOut)
def correct_capture(key: Operator, capture: CaptureDep, body: Correction, session: DbSession,
                    limits: CaptureLimits) -> RevisionOut:
    """Apply edits to the latest revision, making the next one: all of them, or none (422
    naming the edit that cannot apply)."""
    return _out(revisions.apply_correction(session, capture, body.edits, author=key.name,
                                           reason=body.reason, limits=limits))


@router.get("/captures/{capture_id}/revisions", response_model=list[RevisionOut])
def list_revisions(key: Reader, capture: CaptureDep, session: DbSession) -> list[RevisionOut]:
    """The capture's revisions, oldest first: 1 is the labeller's result."""
    return [_out(result) for result in revisions.history(session, capture)]


@router.post("/captures/{capture_id}/revisions/{number}/restore", status_code=201,
             response_model=RevisionOut)
def restore_revision(key: Operator, capture: CaptureDep, number: Number, session: DbSession,
                     body: Restore | None = None) -> RevisionOut:
    """Make a new revision equal to revision `number` (undo that keeps the history)."""
    reason = body.reason if body else ""
    return _out(revisions.restore(session, capture, number, author=key.name, reason=reason))


@router.post("/captures/{capture_id}/review", status_code=201, response_model=ReviewOut)
def review_capture(key: Operator, capture: CaptureDep, body: ReviewIn, session: DbSession) -> ReviewOut:
    """Accept a revision of the capture (default: the latest), or mark it as needing work."""
    return review_out(revisions.review(session, capture, body.state, body.revision, key.name))


@router.post("/captures/{capture_id}/promote-to-training", response_model=list[TrialOut],
             responses=problems(409))
def promote_capture(key: Operator, capture: CaptureDep, session: DbSession):
    """Add the accepted capture, as corrected, to its marker set's training trials (409 if its
    latest revision is not accepted)."""
    return revisions.promote(session, [capture])


@router.post("/sessions/{session_id}/promote-to-training", response_model=list[TrialOut],
             responses=problems(409))
def promote_session(key: Operator, lab_session: SessionDep, session: DbSession):
    """Add every capture of the session, as corrected, to the training trials: all of them, or
    none (409 naming those whose latest revision is not accepted)."""
    return revisions.promote(session, lab_session.captures)
