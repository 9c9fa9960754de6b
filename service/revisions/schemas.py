"""Request and response bodies of corrections, revisions, reviews and correction figures."""
from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from autolabel.corrections import Assign, Fill, RemoveFill, Swap, Unlabel
from service.revisions.models import ReviewState
from service.schemas import Out, Text

EditIn = Annotated[Swap | Assign | Unlabel | RemoveFill | Fill, Field(discriminator="op")]


class Correction(BaseModel):
    """Edits to apply, in order, to the capture's latest revision: all of them or none."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{
        "reason": "left and right ASIS swapped",
        "edits": [{"op": "swap", "labels": ["LASI", "RASI"], "start": 120, "stop": 180},
                  {"op": "assign", "point": "*3", "label": "LTOE"},
                  {"op": "fill", "label": "LTOE", "start": 40, "stop": 52, "method": "spline"}]}]})

    reason: Text = ""
    edits: list[EditIn] = Field(min_length=1, max_length=1000)


class Restore(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: Text = ""


class ReviewIn(BaseModel):
    """Accept a revision of the capture, or send it back (default: the latest revision)."""

    model_config = ConfigDict(extra="forbid")

    state: ReviewState
    revision: int | None = Field(None, ge=1, le=2**31 - 1)


class RevisionOut(Out):
    """A revision: `parent` is the revision it was made from (None: the labeller's result)."""

    number: int
    parent: int | None
    author: str
    reason: str
    edits: list[dict[str, Any]]
    model_version: int = Field(description="the model version whose labelling this revision is")
    created_at: dt.datetime


class CorrectionsOut(BaseModel):
    """How much of a model version's labelling people corrected: edits per 100 frames it
    labelled, and the share of its reviewed captures accepted as labelled (no edit)."""

    labelled_frames: int
    edits: int
    per_100_frames: float | None
    reviewed_captures: int
    accepted_unedited: float | None
