"""Response bodies of jobs."""
from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import computed_field

from service.schemas import Out

State = Literal["queued", "scheduled", "running", "succeeded", "failed", "cancelled"]


class JobOut(Out):
    """A job: its state and progress, its attempts and their errors, and its result."""

    id: int
    kind: str
    state: State
    payload: dict[str, Any]
    progress: float
    progress_message: str
    attempt: int
    max_attempts: int
    errors: list[dict[str, Any]]
    result: dict[str, Any] | None
    run_at: datetime
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None

    @computed_field
    @property
    def error(self) -> str | None:
        """The last attempt's error, if it failed."""
        return self.errors[-1]["error"] if self.errors else None
