"""The job queue: enqueue and cancel (in the caller's transaction), and the worker's side.

A worker claims a job and holds a *lease* on it: its name in `lease_owner` and the attempt
number. Every later write for that job (heartbeat, progress, result, failure) is fenced: it
only happens while the job is still `running` under that same owner and attempt. A worker
whose lease expired, whose job was cancelled or re-claimed gets `LeaseLost` and writes nothing.
"""
from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from service.db import Database, utcnow
from service.jobs.models import ACTIVE, WAITING, Job

Save = Callable[[Session], dict[str, Any]]
"""Writes a job's results in the transaction that marks it succeeded; returns the job result."""


class LeaseLost(Exception):
    """The job is no longer this worker's: its lease expired, or it was cancelled."""


@dataclass(frozen=True)
class Lease:
    """A claimed job, as the worker that holds it knows it."""

    job_id: int
    kind: str
    payload: dict[str, Any]
    owner: str
    attempt: int
    max_attempts: int


def enqueue(
    session: Session,
    kind: str,
    payload: dict[str, Any] | None = None,
    *,
    priority: int = 0,
    run_at: datetime | None = None,
    max_attempts: int = 3,
    dedupe_key: str | None = None,
) -> Job:
    """Add a job in the caller's transaction (flushed, not committed).

    With a `dedupe_key` that an active job already has, nothing is added and that job is
    returned instead.
    """
    if dedupe_key is not None and (existing := _active_with_key(session, dedupe_key)):
        return existing
    now = utcnow()
    run_at = run_at or now
    job = Job(
        kind=kind,
        payload=payload or {},
        state="scheduled" if run_at > now else "queued",
        priority=priority,
        run_at=run_at,
        max_attempts=max_attempts,
        dedupe_key=dedupe_key,
        created_at=now,
    )
    try:
        with session.begin_nested():
            session.add(job)
    except IntegrityError:
        if dedupe_key is None or not (existing := _active_with_key(session, dedupe_key)):
            raise
        return existing
    return job


def _active_with_key(session: Session, dedupe_key: str) -> Job | None:
    query = select(Job).where(Job.dedupe_key == dedupe_key, Job.state.in_(ACTIVE))
    return session.scalars(query).first()


def cancel(session: Session, job: Job) -> bool:
    """Cancel a job that has not finished; False if it had. A running job stops at its next
    progress point, since its worker's lease is gone."""
    if job.state not in ACTIVE:
        return False
    session.execute(
        update(Job)
        .where(Job.id == job.id, Job.state.in_(ACTIVE))
        .values(state="cancelled", finished_at=utcnow(), lease_expires_at=None)
    )
    session.refresh(job)
    return job.state == "cancelled"


class Queue:
    """The worker's side of the queue; each method is its own transaction."""

    def __init__(
        self,
        db: Database,
        *,
        lease_seconds: float = 60.0,
        retry_base_seconds: float = 10.0,
        retry_max_seconds: float = 3600.0,
    ):
        self.db = db
        self.lease = timedelta(seconds=lease_seconds)
        self.retry_base = retry_base_seconds
        self.retry_max = retry_max_seconds

    def claim(self, owner: str, kinds: list[str]) -> Lease | None:
        """Lease the next due job of one of `kinds` to `owner`, or None if there is none.

        One statement for both databases: UPDATE ... WHERE id = (SELECT ... FOR UPDATE SKIP
        LOCKED). PostgreSQL skips rows other claims hold; SQLite has no row locks (SQLAlchemy
        drops the clause) but runs the statement inside BEGIN IMMEDIATE, one writer at a time.
        """
        now = utcnow()
        due = (
            select(Job.id)
            .where(Job.state.in_(WAITING), Job.run_at <= now, Job.kind.in_(kinds))
            .order_by(Job.priority, Job.run_at, Job.id)
            .limit(1)
            .with_for_update(skip_locked=True)
            .scalar_subquery()
        )
        claim = (
            update(Job)
            .where(Job.id == due)
            .values(
                state="running",
                attempt=Job.attempt + 1,
                lease_owner=owner,
                lease_expires_at=now + self.lease,
                started_at=now,
                progress=0.0,
                progress_message="",
            )
            .returning(Job.id, Job.kind, Job.payload, Job.attempt, Job.max_attempts)
            .execution_options(synchronize_session=False)
        )
        with self.db.transaction() as session:
            row = session.execute(claim).first()
        if row is None:
            return None
        return Lease(row.id, row.kind, row.payload, owner, row.attempt, row.max_attempts)

    def heartbeat(self, lease: Lease) -> None:
        """Extend the lease; raises `LeaseLost` if it is no longer held."""
        with self.db.transaction() as session:
            self._fenced_update(session, lease, lease_expires_at=utcnow() + self.lease)

    def progress(self, lease: Lease, fraction: float, message: str = "") -> None:
        """Record progress (0-1) and extend the lease; raises `LeaseLost` if it is not held."""
        with self.db.transaction() as session:
            self._fenced_update(
                session,
                lease,
                progress=min(max(float(fraction), 0.0), 1.0),
                progress_message=message,
                lease_expires_at=utcnow() + self.lease,
            )

    def complete(self, lease: Lease, save: Save | None = None) -> dict[str, Any]:
        """Mark the job succeeded, writing its results with `save` in the same transaction.

        Raises `LeaseLost`, writing nothing, if the lease is no longer held.
        """
        with self.db.transaction() as session:
            job = self._held(session, lease)
            result = save(session) if save else {}
            job.state = "succeeded"
            job.result = result
            job.progress = 1.0
            self._finish(job)
        return result

    def fail(self, lease: Lease, error: str, *, permanent: bool = False) -> str:
        """Record a failed attempt; retry later with backoff, or fail for good when `permanent`
        or out of attempts. Returns the job's new state; raises `LeaseLost` if not held."""
        with self.db.transaction() as session:
            job = self._held(session, lease)
            self._retry_or_fail(job, error, permanent=permanent)
            return job.state

    def release(self, lease: Lease) -> None:
        """Give a job back unfinished (worker shutdown); the attempt does not count."""
        with self.db.transaction() as session:
            job = self._held(session, lease)
            job.state = "queued"
            job.attempt -= 1
            job.lease_owner = job.lease_expires_at = None

    def reap(self) -> list[Job]:
        """Return running jobs whose lease expired to the queue (with backoff), or fail them
        once out of attempts. Returns the jobs changed."""
        now = utcnow()
        expired = (
            select(Job)
            .where(Job.state == "running", Job.lease_expires_at < now)
            .with_for_update(skip_locked=True)
        )
        with self.db.transaction() as session:
            jobs = list(session.scalars(expired))
            for job in jobs:
                self._retry_or_fail(job, f"lease of {job.lease_owner} expired: worker lost")
        return jobs

    def backoff(self, attempt: int) -> float:
        """Seconds to wait after failed attempt number `attempt`: exponential, with jitter."""
        ceiling = min(self.retry_max, self.retry_base * 2 ** (attempt - 1))
        return ceiling * random.uniform(0.5, 1.0)

    @staticmethod
    def _fenced(lease: Lease):
        return (
            Job.id == lease.job_id,
            Job.state == "running",
            Job.lease_owner == lease.owner,
            Job.attempt == lease.attempt,
        )

    def _fenced_update(self, session: Session, lease: Lease, **values: Any) -> None:
        result = session.execute(update(Job).where(*self._fenced(lease)).values(**values))
        if result.rowcount != 1:
            raise LeaseLost(f"job {lease.job_id}: lease of {lease.owner} no longer held")

    def _held(self, session: Session, lease: Lease) -> Job:
        """The leased job, locked for this transaction; raises `LeaseLost` if not held."""
        query = select(Job).where(*self._fenced(lease)).with_for_update()
        job = session.scalars(query).one_or_none()
        if job is None:
            raise LeaseLost(f"job {lease.job_id}: lease of {lease.owner} no longer held")
        return job

    def _retry_or_fail(self, job: Job, error: str, *, permanent: bool = False) -> None:
        now = utcnow()
        entry = {"attempt": job.attempt, "at": now.isoformat(), "worker": job.lease_owner}
        job.errors = [*job.errors, {**entry, "error": error}]
        if permanent or job.attempt >= job.max_attempts:
            job.state = "failed"
            self._finish(job)
        else:
            job.state = "scheduled"
            job.run_at = now + timedelta(seconds=self.backoff(job.attempt))
            job.lease_owner = job.lease_expires_at = None

    @staticmethod
    def _finish(job: Job) -> None:
        job.finished_at = utcnow()
        job.lease_expires_at = None
