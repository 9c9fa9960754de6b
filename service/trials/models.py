"""The training trial table."""
from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import ForeignKey, String, UniqueConstraint
from sqlalchemy.engine.default import DefaultExecutionContext
from sqlalchemy.orm import Mapped, mapped_column

from autolabel.kinds import movement_kind
from service.db import Base, utcnow


def _kind_of_file(context: DefaultExecutionContext) -> str:
    return movement_kind(context.get_current_parameters()["file_name"])


class TrainingTrial(Base):
    """A labelled file of a marker set; the same file is one trial however often uploaded."""

    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("marker_set_id", "blob_sha256"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"), index=True)
    blob_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    file_name: Mapped[str] = mapped_column(String(500))
    subject: Mapped[str] = mapped_column(String(200))
    labels: Mapped[list[Any]]
    """The marker labels found in the file."""
    frames: Mapped[int]
    rate: Mapped[float]
    kind: Mapped[str] = mapped_column(String(40), default=_kind_of_file,
                                      server_default="unknown")
    """The movement kind (`autolabel.kinds.movement_kind`; default: from the file name)."""
    capture_id: Mapped[int | None] = mapped_column(ForeignKey("captures.id"), index=True)
    """The capture this trial was promoted from (None: uploaded)."""
    revision: Mapped[int | None]
    """The capture's revision it holds."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
