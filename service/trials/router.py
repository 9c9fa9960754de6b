"""`/marker-sets/{id}/trials`: upload and list training trials."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile
from sqlalchemy import select

from service.deps import DbSession, KeyFirst, Limit, MarkerSetDep, Offset, Operator, Reader
from service.errors import Problem, problems
from service.pagination import paginate
from service.schemas import Page
from service.trials.models import TrainingTrial
from service.trials.schemas import TrialOut
from service.trials.service import KINDS, add_trial, missing_labels
from service.uploads import CaptureLimits, read_uploads

router = APIRouter(prefix="/marker-sets/{marker_set_id}/trials", tags=["training trials"],
                   responses=problems(401, 403, 404, 422), route_class=KeyFirst)


@router.post("", status_code=201, response_model=list[TrialOut], responses=problems(413))
def upload_trials(
    key: Operator,
    marker_set: MarkerSetDep,
    session: DbSession,
    limits: CaptureLimits,
    files: Annotated[list[UploadFile], File(description="labelled C3D or TRC files")],
    subjects: Annotated[list[str] | None, Form(
        description="one subject name per file, in order (empty: the file's SUBJECTS:NAMES, "
                    "or else the file name)")] = None,
    kinds: Annotated[list[str] | None, Form(
        description=f"one movement kind per file, in order, of {', '.join(KINDS)} (empty: from "
                    "the file name, as `autolabel.kinds.movement_kind`)")] = None,
):
    """Upload labelled trials; all are stored or, if any is unusable, none (422)."""
    subjects, kinds = subjects or [], kinds or []
    for field, values in (("subjects", subjects), ("kinds", kinds)):
        if len(values) > len(files):
            raise Problem(422, f"{len(values)} {field} for {len(files)} files", kind="invalid-request")
    uploads = read_uploads(files, limits)
    unknown = [(u.name, kind) for u, kind in zip(uploads, kinds) if kind.strip() and kind.strip() not in KINDS]
    if unknown:
        raise Problem(
            422,
            "; ".join(f"{name}: unknown movement kind {kind!r} (known: {', '.join(KINDS)})" for name, kind in unknown),
            kind="invalid-request",
            errors=[{"file": name, "field": "kinds", "value": kind} for name, kind in unknown],
        )
    lacking = [(u.name, missing) for u in uploads if (missing := missing_labels(marker_set, u))]
    if lacking:
        raise Problem(
            422,
            "; ".join(f"{name}: lacks markers {', '.join(missing)} of marker set {marker_set.name!r}"
                      for name, missing in lacking),
            kind="missing-markers",
            errors=[{"file": name, "missing": missing} for name, missing in lacking],
        )
    names = [s.replace("\x00", "").strip()[:200] or None for s in subjects]
    names += [None] * (len(uploads) - len(names))
    given = [kind.strip() or None for kind in kinds] + [None] * (len(uploads) - len(kinds))
    return [add_trial(session, marker_set, u, name, kind) for u, name, kind in zip(uploads, names, given)]


@router.get("", response_model=Page[TrialOut])
def list_trials(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                limit: Limit = 50, offset: Offset = 0):
    """The marker set's training trials, oldest first."""
    query = (select(TrainingTrial).where(TrainingTrial.marker_set_id == marker_set.id)
             .order_by(TrainingTrial.id))
    return paginate(session, query, TrialOut, limit, offset)
