"""Request and response bodies of schedules and their runs."""
from __future__ import annotations

from datetime import datetime
from typing import Literal
from zoneinfo import available_timezones

from pydantic import BaseModel, Field, field_validator

from service.schemas import Out

Action = Literal["label-pending", "relabel-with-production"]


class _Checked(BaseModel):
    """Checks the time zone; the service checks the cron (`service.schedules.service.check`)."""

    @field_validator("timezone", check_fields=False)
    @classmethod
    def _timezone(cls, value: str | None) -> str | None:
        if value is not None and value not in available_timezones():
            raise ValueError(f"{value!r} is not an IANA time zone such as Europe/Vienna")
        return value


class ScheduleCreate(_Checked):
    """Run `action` on a marker set's captures at the times of `cron`, in `timezone`."""

    marker_set_id: int = Field(ge=1, le=2**31 - 1)
    cron: str = Field(max_length=100)
    timezone: str = Field("UTC", max_length=64)
    action: Action = "label-pending"
    enabled: bool = True

    model_config = {"json_schema_extra": {"examples": [{
        "marker_set_id": 1, "cron": "0 2 * * *", "timezone": "Europe/Vienna",
        "action": "label-pending", "enabled": True}]}}


class ScheduleUpdate(_Checked):
    """Change some of a schedule's fields."""

    cron: str | None = Field(None, max_length=100)
    timezone: str | None = Field(None, max_length=64)
    action: Action | None = None
    enabled: bool | None = None


class ScheduleOut(Out):
    id: int
    marker_set_id: int
    cron: str
    timezone: str
    action: Action
    enabled: bool
    last_fire_at: datetime | None
    next_fire_at: datetime | None = Field(None, description="when it fires next (if enabled)")
    created_at: datetime
    updated_at: datetime


class ScheduleRunOut(Out):
    """One run: the captures it labelled and failed, those still waiting, and how long it took."""

    id: int
    schedule_id: int
    fire_at: datetime
    job_id: int | None
    started_at: datetime
    label_job_ids: list[int]
    labelled: int
    failed: int
    waiting: int
    seconds: float | None
