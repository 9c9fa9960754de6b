"""Schedules: when they fire (cron in the schedule's time zone, via croniter), enqueueing each
fire time's tick once, and what a run does.

Exactly once: every worker looks for due schedules now and then; a due fire time becomes one
`schedule-tick` job (dedupe key `schedule:<id>:<fire time>`), and the run it makes is unique
per schedule and fire time. After downtime only the latest missed fire time runs.
"""
from __future__ import annotations

from datetime import UTC, datetime
from typing import Any
from zoneinfo import ZoneInfo

from croniter import croniter
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.registry import service as registry
from service.schedules.models import Schedule, ScheduleRun
from service.sessions.models import Capture, CaptureSession, LabellingResult
from service.sessions.service import label_capture


def _local(schedule: Schedule, moment: datetime) -> datetime:
    return moment.astimezone(ZoneInfo(schedule.timezone))


def next_fire(schedule: Schedule, after: datetime) -> datetime:
    """The schedule's first fire time after `after`, in UTC."""
    return croniter(schedule.cron, _local(schedule, after)).get_next(datetime).astimezone(UTC)


def due_fire(schedule: Schedule, now: datetime) -> datetime | None:
    """The latest fire time up to `now` that has not run yet (None: nothing is due)."""
    latest = croniter(schedule.cron, _local(schedule, now)).get_prev(datetime).astimezone(UTC)
    return latest if latest > (schedule.last_fire_at or schedule.created_at) else None


def enqueue_due(session: Session, now: datetime) -> list[Job]:
    """Enqueue a tick for every enabled schedule that is due (flushed); returns the ticks."""
    query = select(Schedule).where(Schedule.enabled).with_for_update(skip_locked=True)
    ticks = []
    for schedule in session.scalars(query):
        fire_at = due_fire(schedule, now)
        if fire_at is None:
            continue
        payload = {"schedule_id": schedule.id, "fire_at": fire_at.isoformat()}
        ticks.append(enqueue(session, "schedule-tick", payload,
                             dedupe_key=f"schedule:{schedule.id}:{fire_at.isoformat()}"))
        schedule.last_fire_at = fire_at
    session.flush()
    return ticks


def run(session: Session, schedule_id: int, fire_at: datetime, job_id: int) -> ScheduleRun | None:
    """Make the schedule's run for `fire_at` (flushed): enqueue a label job per capture the
    action selects, with the production version of this moment. None if it ran already."""
    schedule = session.get(Schedule, schedule_id)
    if schedule is None:
        return None
    schedule_run = ScheduleRun(schedule_id=schedule.id, fire_at=fire_at, job_id=job_id)
    try:
        with session.begin_nested():
            session.add(schedule_run)
    except IntegrityError:
        return None
    production = registry.resolve(session, schedule.marker_set_id, registry.PRODUCTION)
    if production is not None:
        captures = _selected(session, schedule, production.id)
        schedule_run.label_job_ids = [label_capture(session, c, production.id).id for c in captures]
    session.flush()
    return schedule_run


def _selected(session: Session, schedule: Schedule, production_id: int) -> list[Capture]:
    """The captures a run labels: pending ones, or (relabel) those whose latest result was
    made by another version than production."""
    of_marker_set = (select(Capture).join(CaptureSession)
                     .where(CaptureSession.marker_set_id == schedule.marker_set_id)
                     .order_by(Capture.id))
    if schedule.action == "label-pending":
        return list(session.scalars(of_marker_set.where(Capture.job_id.is_(None))))
    latest = (select(LabellingResult.capture_id, func.max(LabellingResult.id).label("id"))
              .group_by(LabellingResult.capture_id).subquery())
    current = (select(latest.c.capture_id).join(LabellingResult, LabellingResult.id == latest.c.id)
               .where(LabellingResult.model_version_id == production_id))
    return list(session.scalars(of_marker_set.where(Capture.id.not_in(current))))


def summary(session: Session, schedule_run: ScheduleRun) -> dict[str, Any]:
    """Captures labelled, failed and still waiting, and the seconds the run took (so far)."""
    jobs = (session.scalars(select(Job).where(Job.id.in_(schedule_run.label_job_ids))).all()
            if schedule_run.label_job_ids else [])
    states = [job.state for job in jobs]
    waiting = len(states) - states.count("succeeded") - states.count("failed") - states.count("cancelled")
    ends = [job.finished_at for job in jobs if job.finished_at]
    end = max(ends) if ends and not waiting else None
    return {
        "labelled": states.count("succeeded"),
        "failed": states.count("failed") + states.count("cancelled"),
        "waiting": waiting,
        "seconds": (end - schedule_run.started_at).total_seconds() if end else None,
    }
