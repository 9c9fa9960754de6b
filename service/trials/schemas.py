"""Response bodies of training trials."""
from __future__ import annotations

from datetime import datetime

from pydantic import Field

from service.schemas import Out


class TrialOut(Out):
    """A stored training trial, and which of the marker set's labels it has."""

    id: int
    marker_set_id: int
    file_name: str
    subject: str
    sha256: str = Field(validation_alias="blob_sha256")
    frames: int
    rate: float
    kind: str = Field(description="the movement kind (given at upload, or from the file name)")
    labels_found: list[str] = Field(validation_alias="labels")
    labels_missing: list[str] = Field(default_factory=list,
                                      description="labels of the marker set the file lacks")
    capture_id: int | None = Field(None, description="the capture it was promoted from (None: uploaded)")
    revision: int | None = Field(None, description="the capture's revision it holds")
    created_at: datetime
