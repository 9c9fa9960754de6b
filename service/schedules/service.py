"""Schedules: when they fire (cron in the schedule's time zone, via croniter), enqueueing each
fire time's tick once, and what a run does.

Exactly once: every worker looks for due schedules now and then; a due fire time becomes one
`schedule-tick` job (dedupe key `schedule:<id>:<fire time>`), and the run it makes is unique
per schedule and fire time. After downtime only the latest missed fire time runs.
"""
from __future__ import annotations

import logging
from datetime import UTC, datetime, timedelta
from typing import Any
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from croniter import CroniterBadDateError, CroniterError, croniter
from sqlalchemy import func, or_, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from service.db import utcnow
from service.jobs.models import ACTIVE, Job
from service.jobs.queue import enqueue
from service.registry import service as registry
from service.schedules.models import Schedule, ScheduleRun
from service.sessions.models import Capture, CaptureSession, LabellingResult
from service.sessions.service import label_capture

log = logging.getLogger("autolabel.schedules")

CRON_FIELDS = ("minute", "hour", "day", "month", "weekday")
INTERVAL_HORIZON = 500
"""Fire times looked at to find a cron's shortest interval: every minute-hour pattern repeats
within a few fire days, so a shorter gap shows up well within these."""


class BadSchedule(ValueError):
    """A cron expression and time zone that cannot be a schedule."""


def _fire_time(cron: str, timezone: str, moment: datetime, *, later: bool) -> datetime:
    """The fire time of `cron` in `timezone` right after (or before) `moment`, in UTC."""
    try:
        times = croniter(cron, moment.astimezone(ZoneInfo(timezone)))
        return (times.get_next if later else times.get_prev)(datetime).astimezone(UTC)
    except CroniterError as error:
        never = isinstance(error, CroniterBadDateError)
        raise BadSchedule(f"cron {cron!r} " + ("never fires" if never else
                                               f"is not a cron expression: {error}")) from error
    except ZoneInfoNotFoundError as error:
        raise BadSchedule(f"{timezone!r} is not an IANA time zone such as Europe/Vienna") from error


def check(cron: str, timezone: str, min_interval: timedelta, now: datetime) -> None:
    """Raise `BadSchedule` unless `cron` has five fields, fires after `now` in `timezone`,
    and never fires twice within `min_interval`."""
    fields = cron.split()
    if len(fields) != len(CRON_FIELDS):
        raise BadSchedule(f"cron {cron!r} has {len(fields)} fields; a schedule has five: "
                          f"{' '.join(CRON_FIELDS)}")
    if not croniter.is_valid(cron):
        raise BadSchedule(f"cron {cron!r} is not a cron expression ({' '.join(CRON_FIELDS)})")
    times = [_fire_time(cron, timezone, now, later=True)]
    while len(times) < INTERVAL_HORIZON and times[-1] - times[0] < timedelta(days=400):
        try:
            times.append(_fire_time(cron, timezone, times[-1], later=True))
        except BadSchedule:
            break  # fires a few times, then never again
        if (gap := times[-1] - times[-2]) < min_interval:
            raise BadSchedule(f"cron {cron!r} fires {gap} apart ({times[-2]:%Y-%m-%d %H:%M} and "
                              f"{times[-1]:%H:%M} UTC); the shortest interval allowed is "
                              f"{min_interval}")


def create(session: Session, fields: dict[str, Any], min_interval: timedelta) -> Schedule:
    """A new schedule (flushed), after `check`ing its cron."""
    check(fields["cron"], fields["timezone"], min_interval, utcnow())
    schedule = Schedule(**fields)
    session.add(schedule)
    session.flush()
    return schedule


def update(schedule: Schedule, changes: dict[str, Any], min_interval: timedelta) -> None:
    """Change a schedule's fields, `check`ing the cron when it changes or is enabled. A new
    time, or enabling it again, counts from now, so that no past fire time runs."""
    now = utcnow()
    if {"cron", "timezone"} & changes.keys() or changes.get("enabled"):
        check(changes.get("cron", schedule.cron), changes.get("timezone", schedule.timezone),
              min_interval, now)
    if {"cron", "timezone"} & changes.keys() or changes.get("enabled") and not schedule.enabled:
        schedule.last_fire_at = now
    for name, value in changes.items():
        setattr(schedule, name, value)


def next_fire(schedule: Schedule, after: datetime) -> datetime | None:
    """The schedule's first fire time after `after`, in UTC (None: it never fires)."""
    try:
        return _fire_time(schedule.cron, schedule.timezone, after, later=True)
    except BadSchedule:
        return None


def due_fire(schedule: Schedule, now: datetime) -> datetime | None:
    """The latest fire time up to `now` that has not run yet (None: nothing is due). Raises
    `BadSchedule` for a cron that cannot be computed."""
    latest = _fire_time(schedule.cron, schedule.timezone, now, later=False)
    return latest if latest > (schedule.last_fire_at or schedule.created_at) else None


def enqueue_due(session: Session, now: datetime) -> list[Job]:
    """Enqueue a tick for every enabled schedule that is due (flushed); returns the ticks.
    A stored schedule whose fire times cannot be computed is disabled, with an error logged."""
    query = select(Schedule).where(Schedule.enabled).with_for_update(skip_locked=True)
    ticks = []
    for schedule in session.scalars(query):
        try:
            fire_at = due_fire(schedule, now)
        except BadSchedule as error:
            schedule.enabled = False
            log.error("schedule %d disabled: %s", schedule.id, error)
            continue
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
    made by another version than production and whose label job is not still active."""
    of_marker_set = (select(Capture).join(CaptureSession, Capture.session_id == CaptureSession.id)
                     .where(CaptureSession.marker_set_id == schedule.marker_set_id)
                     .order_by(Capture.id))
    if schedule.action == "label-pending":
        return list(session.scalars(of_marker_set.where(Capture.job_id.is_(None))))
    latest = (select(LabellingResult.capture_id, func.max(LabellingResult.id).label("id"))
              .group_by(LabellingResult.capture_id).subquery())
    current = (select(latest.c.capture_id).join(LabellingResult, LabellingResult.id == latest.c.id)
               .where(LabellingResult.model_version_id == production_id))
    active = select(Job.id).where(Job.state.in_(ACTIVE))
    return list(session.scalars(of_marker_set.where(
        Capture.id.not_in(current), or_(Capture.job_id.is_(None), Capture.job_id.not_in(active)))))


def summaries(session: Session, runs: list[ScheduleRun]) -> dict[int, dict[str, Any]]:
    """Per run id: captures labelled, failed and still waiting, and the seconds the run took
    (so far); one query for the label jobs of all `runs`."""
    job_ids = {job_id for run in runs for job_id in run.label_job_ids}
    jobs = {job.id: job for job in session.scalars(select(Job).where(Job.id.in_(job_ids)))}
    return {run.id: _summary(run, [jobs[job_id] for job_id in run.label_job_ids if job_id in jobs])
            for run in runs}


def _summary(schedule_run: ScheduleRun, jobs: list[Job]) -> dict[str, Any]:
    states = [job.state for job in jobs]
    waiting = sum(state in ACTIVE for state in states)
    ends = [job.finished_at for job in jobs if job.finished_at]
    end = max(ends) if ends and not waiting else None
    return {
        "labelled": states.count("succeeded"),
        "failed": states.count("failed") + states.count("cancelled"),
        "waiting": waiting,
        "seconds": (end - schedule_run.started_at).total_seconds() if end else None,
    }
