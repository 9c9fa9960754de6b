"""The job table (after Oban's) and the worker heartbeat table."""
from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import Index, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from service.db import Base, is_one_of, one_of, utcnow

STATES = ("queued", "scheduled", "running", "succeeded", "failed", "cancelled")
ACTIVE = ("queued", "scheduled", "running")
"""States in which a job may still run; a dedupe key is unique among these."""
WAITING = ("queued", "scheduled")


class Job(Base):
    """A unit of work for a worker; `attempt` and `lease_owner` fence every write of a result."""

    __tablename__ = "jobs"

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(64))
    payload: Mapped[dict[str, Any]] = mapped_column(default=dict)
    state: Mapped[str] = mapped_column(String(16), default="queued")
    priority: Mapped[int] = mapped_column(default=0)
    """Lower runs first."""
    run_at: Mapped[datetime] = mapped_column(default=utcnow)
    attempt: Mapped[int] = mapped_column(default=0)
    max_attempts: Mapped[int] = mapped_column(default=3)
    lease_owner: Mapped[str | None] = mapped_column(String(200))
    """The worker of the running or last attempt; cleared when the job waits again."""
    lease_expires_at: Mapped[datetime | None]
    progress: Mapped[float] = mapped_column(default=0.0)
    progress_message: Mapped[str] = mapped_column(Text, default="")
    errors: Mapped[list[Any]] = mapped_column(default=list)
    """One `{attempt, at, worker, error}` per failed attempt, oldest first."""
    result: Mapped[dict[str, Any] | None]
    dedupe_key: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]

    __table_args__ = (
        one_of("state", STATES),
        Index("ix_jobs_claim", "state", "priority", "run_at"),
        Index("ix_jobs_lease", "state", "lease_expires_at"),
        Index("ix_jobs_kind_state", "kind", "state"),
        Index(
            "uq_jobs_active_dedupe_key",
            "dedupe_key",
            unique=True,
            postgresql_where=is_one_of("state", ACTIVE),
            sqlite_where=is_one_of("state", ACTIVE),
        ),
    )


class Worker(Base):
    """A worker process, as last seen; the health endpoint counts the recent ones."""

    __tablename__ = "workers"

    name: Mapped[str] = mapped_column(String(200), primary_key=True)
    hostname: Mapped[str] = mapped_column(String(200))
    pid: Mapped[int]
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    seen_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    job_id: Mapped[int | None]
    """The job it runs now."""
    stopped_at: Mapped[datetime | None]
