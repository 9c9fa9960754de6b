"""`/marker-sets`: create, list and show marker sets."""
from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from service.deps import Admin, DbSession, KeyFirst, Limit, MarkerSetDep, Offset, Reader
from service.errors import Problem, problems
from service.markersets.models import MarkerSet
from service.markersets.schemas import MarkerSetCreate, MarkerSetOut
from service.pagination import paginate
from service.schemas import Page

router = APIRouter(prefix="/marker-sets", tags=["marker sets"], responses=problems(401, 403, 422),
                   route_class=KeyFirst)


@router.post("", status_code=201, response_model=MarkerSetOut, responses=problems(409))
def create_marker_set(key: Admin, body: MarkerSetCreate, session: DbSession) -> MarkerSet:
    """Create a marker set (admin); a name in use, even by a concurrent create, is a 409."""
    marker_set = MarkerSet(**body.model_dump())
    try:
        with session.begin_nested():
            session.add(marker_set)
    except IntegrityError:
        raise Problem(409, f"a marker set named {body.name!r} exists already", kind="conflict") from None
    return marker_set


@router.get("", response_model=Page[MarkerSetOut])
def list_marker_sets(key: Reader, session: DbSession, limit: Limit = 50, offset: Offset = 0):
    """All marker sets, oldest first."""
    return paginate(session, select(MarkerSet).order_by(MarkerSet.id), MarkerSetOut, limit, offset)


@router.get("/{marker_set_id}", response_model=MarkerSetOut, responses=problems(404))
def get_marker_set(key: Reader, marker_set: MarkerSetDep) -> MarkerSet:
    """One marker set."""
    return marker_set
