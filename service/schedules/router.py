"""`/schedules`: create, list, change and delete schedules, and see their runs."""
from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter, Response
from sqlalchemy import select

from service.db import utcnow
from service.deps import AppSettings, DbSession, Id, Limit, Offset, Operator, Reader
from service.errors import not_found, problems
from service.markersets.models import MarkerSet
from service.pagination import paginate
from service.schedules import service as schedules
from service.schedules.models import Schedule, ScheduleRun
from service.schedules.schemas import (ScheduleCreate, ScheduleOut, ScheduleRunOut,
                                       ScheduleUpdate)
from service.schemas import Page
from service.settings import Settings

router = APIRouter(prefix="/schedules", tags=["schedules"], responses=problems(401, 403, 422))


def _out(schedule: Schedule) -> ScheduleOut:
    out = ScheduleOut.model_validate(schedule)
    out.next_fire_at = schedules.next_fire(schedule, utcnow()) if schedule.enabled else None
    return out


def _min_interval(settings: Settings) -> timedelta:
    return timedelta(seconds=settings.schedule_min_interval_seconds)


def _schedule(session, schedule_id: int) -> Schedule:
    schedule = session.get(Schedule, schedule_id)
    if schedule is None:
        raise not_found("schedule", schedule_id)
    return schedule


@router.post("", status_code=201, response_model=ScheduleOut, responses=problems(404))
def create_schedule(key: Operator, body: ScheduleCreate, session: DbSession,
                    settings: AppSettings) -> ScheduleOut:
    """Create a schedule; captures uploaded with `?when=nightly` wait for its runs. The cron
    has five fields, fires at all, and not more often than the settings allow."""
    if session.get(MarkerSet, body.marker_set_id) is None:
        raise not_found("marker set", body.marker_set_id)
    return _out(schedules.create(session, body.model_dump(), _min_interval(settings)))


@router.get("", response_model=Page[ScheduleOut])
def list_schedules(key: Reader, session: DbSession, limit: Limit = 50, offset: Offset = 0):
    """All schedules, with their next fire times."""
    return paginate(session, select(Schedule).order_by(Schedule.id), ScheduleOut, limit, offset,
                    convert=_out)


@router.get("/{schedule_id}", response_model=ScheduleOut, responses=problems(404))
def get_schedule(key: Reader, schedule_id: Id, session: DbSession) -> ScheduleOut:
    """One schedule."""
    return _out(_schedule(session, schedule_id))


@router.patch("/{schedule_id}", response_model=ScheduleOut, responses=problems(404))
def update_schedule(key: Operator, schedule_id: Id, body: ScheduleUpdate,
                    session: DbSession, settings: AppSettings) -> ScheduleOut:
    """Change a schedule; a new time counts from now, so no past fire time runs."""
    schedule = _schedule(session, schedule_id)
    schedules.update(schedule, body.model_dump(exclude_none=True), _min_interval(settings))
    session.flush()
    return _out(schedule)


@router.delete("/{schedule_id}", status_code=204, response_class=Response, responses=problems(404))
def delete_schedule(key: Operator, schedule_id: Id, session: DbSession) -> None:
    """Delete a schedule and the record of its runs."""
    session.delete(_schedule(session, schedule_id))


@router.get("/{schedule_id}/runs", response_model=Page[ScheduleRunOut], responses=problems(404))
def list_runs(key: Reader, schedule_id: Id, session: DbSession, limit: Limit = 50,
              offset: Offset = 0):
    """The schedule's runs, newest first, each with its summary."""
    _schedule(session, schedule_id)
    query = (select(ScheduleRun).where(ScheduleRun.schedule_id == schedule_id)
             .order_by(ScheduleRun.fire_at.desc(), ScheduleRun.id.desc()))
    done = schedules.summaries(session, session.scalars(query.limit(limit).offset(offset)).all())
    return paginate(session, query, ScheduleRunOut, limit, offset, convert=lambda run: {
        **{c: getattr(run, c) for c in ("id", "schedule_id", "fire_at", "job_id", "started_at",
                                        "label_job_ids")},
        **done[run.id]})
