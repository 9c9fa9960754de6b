"""Worker heartbeats: which worker processes are alive, and what they run."""
from __future__ import annotations

import os
import socket
from datetime import timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session

from service.db import Database, utcnow
from service.jobs.models import Worker

FORGET_AFTER = timedelta(days=1)


def register(db: Database, name: str) -> None:
    """Record a starting worker process (and forget workers not seen for a day)."""
    now = utcnow()
    with db.transaction() as session:
        session.execute(delete(Worker).where(Worker.seen_at < now - FORGET_AFTER))
        session.add(Worker(name=name, hostname=socket.gethostname(), pid=os.getpid(),
                           started_at=now, seen_at=now))


def beat(db: Database, name: str, job_id: int | None) -> None:
    """Record that the worker is alive and which job it runs."""
    with db.transaction() as session:
        session.execute(update(Worker).where(Worker.name == name)
                        .values(seen_at=utcnow(), job_id=job_id))


def stopped(db: Database, name: str) -> None:
    """Record that the worker stopped cleanly."""
    with db.transaction() as session:
        session.execute(update(Worker).where(Worker.name == name)
                        .values(stopped_at=utcnow(), job_id=None))


def count_recent(session: Session, within: timedelta) -> int:
    """How many running workers were seen in the last `within`."""
    query = select(func.count()).select_from(Worker).where(
        Worker.seen_at >= utcnow() - within, Worker.stopped_at.is_(None)
    )
    return session.scalar(query)
