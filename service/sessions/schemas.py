"""Response bodies of sessions, captures and results."""
from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import BaseModel, Field

from service.jobs.schemas import JobOut
from service.revisions.models import ReviewState
from service.schemas import Out

CaptureState = Literal["pending", "queued", "scheduled", "running", "labelled", "failed", "cancelled"]


class ResultOut(Out):
    """The latest revision of a capture's labelling, and the model version whose labelling it
    is (`job_id` None: a correction or a restore)."""

    id: int
    number: int
    model_version_id: int
    version: int
    job_id: int | None
    created_at: dt.datetime


class ReviewOut(BaseModel):
    """The review of a capture: its state, the revision reviewed, by whom and when."""

    state: ReviewState
    revision: int
    author: str
    at: dt.datetime


class CaptureOut(Out):
    """A capture: `pending` waits for the nightly schedule, `labelled` has a result."""

    id: int
    session_id: int
    file_name: str
    sha256: str
    frames: int
    rate: float
    state: CaptureState
    job: JobOut | None
    result: ResultOut | None
    revision: int | None = Field(description="the latest revision's number (None: not labelled)")
    review: ReviewOut | None
    static: bool = Field(description="the session's static trial: its labelling calibrates the "
                                      "subject for the session's other captures")


class SessionSummaryOut(Out):
    id: int
    marker_set_id: int
    name: str
    subject: str | None
    date: dt.date | None
    notes: str
    static_capture_id: int | None = Field(description="the capture that is the session's static "
                                                      "(calibration) trial, if one is")
    created_at: dt.datetime


class SessionOut(SessionSummaryOut):
    """A session with its captures and their label jobs."""

    captures: list[CaptureOut] = Field(default_factory=list)


class SessionChange(BaseModel):
    """Change a session: which of its captures is its static trial (null: none)."""

    static_capture_id: int | None = Field(ge=1, le=2**31 - 1)

    model_config = {"extra": "forbid", "json_schema_extra": {"examples": [{"static_capture_id": 12}]}}


class Relabel(BaseModel):
    """Label again: with this version of the marker set, or else its production version."""

    version: int | None = Field(None, ge=1, le=2**31 - 1)
