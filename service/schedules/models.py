"""Schedule and schedule-run tables."""
from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import ForeignKey, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from service.db import Base, one_of, utcnow

ACTIONS = ("label-pending", "relabel-with-production")


class Schedule(Base):
    """A cron expression in a time zone that runs an action on a marker set's captures."""

    __tablename__ = "schedules"
    __table_args__ = (one_of("action", ACTIONS),)

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"), index=True)
    cron: Mapped[str] = mapped_column(String(100))
    timezone: Mapped[str] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(32))
    enabled: Mapped[bool] = mapped_column(default=True)
    last_fire_at: Mapped[datetime | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)


class ScheduleRun(Base):
    """The one run of a schedule for one fire time; its summary comes from its label jobs."""

    __tablename__ = "schedule_runs"
    __table_args__ = (UniqueConstraint("schedule_id", "fire_at"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    schedule_id: Mapped[int] = mapped_column(ForeignKey("schedules.id", ondelete="CASCADE"))
    fire_at: Mapped[datetime]
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    """The schedule-tick job that made the run."""
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    label_job_ids: Mapped[list[Any]] = mapped_column(default=list)
    """The label jobs the run enqueued, one per capture."""
