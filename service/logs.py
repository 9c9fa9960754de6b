"""Logging set-up shared by the service and the workers."""
from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

_job: ContextVar[str] = ContextVar("job", default="")


class _JobField(logging.Filter):
    """Put ` job=<id> kind=<kind>` on every record made while a job runs (else nothing)."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.job = _job.get()
        return True


@contextmanager
def job_context(job_id: int, kind: str) -> Iterator[None]:
    """Tag every log line of this thread with the job, until the block ends."""
    token = _job.set(f" job={job_id} kind={kind}")
    try:
        yield
    finally:
        _job.reset(token)


def configure_logging(level: str) -> None:
    """Log to stderr, one line per event, with the process name and id, and the job if any;
    Python warnings become log lines too, so that a job's warnings carry its id."""
    logging.basicConfig(
        level=level.upper(),
        format="%(asctime)s %(levelname)s %(processName)s[%(process)d] %(name)s%(job)s: %(message)s",
        force=True,
    )
    for handler in logging.getLogger().handlers:
        handler.addFilter(_JobField())
    logging.captureWarnings(True)
