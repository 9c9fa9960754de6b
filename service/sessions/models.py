"""Session, capture and labelling-result tables."""
from __future__ import annotations

from datetime import date, datetime
from typing import TYPE_CHECKING, Any

from sqlalchemy import ForeignKey, String, Text, UniqueConstraint, func, select
from sqlalchemy.engine.default import DefaultExecutionContext
from sqlalchemy.orm import Mapped, mapped_column, relationship

from service.db import Base, utcnow

if TYPE_CHECKING:
    from service.registry.models import ModelVersion


class CaptureSession(Base):
    """A lab session: captures of one subject on one day, labelled with one marker set."""

    __tablename__ = "sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    subject: Mapped[str | None] = mapped_column(String(200))
    date: Mapped[date | None]
    notes: Mapped[str] = mapped_column(Text, default="")
    static_capture_id: Mapped[int | None] = mapped_column(ForeignKey("captures.id", use_alter=True))
    """The capture that is the session's static (calibration) trial, if one is."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    captures: Mapped[list[Capture]] = relationship(back_populates="session", order_by="Capture.id",
                                                   foreign_keys="Capture.session_id")


class Capture(Base):
    """An unlabelled capture file; `job_id` is its latest label job (None: pending for nightly)."""

    __tablename__ = "captures"

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id"), index=True)
    blob_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    file_name: Mapped[str] = mapped_column(String(500))
    frames: Mapped[int]
    rate: Mapped[float]
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    session: Mapped[CaptureSession] = relationship(back_populates="captures", foreign_keys=[session_id])


def _next_number(context: DefaultExecutionContext) -> int:
    """The capture's next revision number, its capture row locked (PostgreSQL) so that two
    revisions of one capture are numbered one after the other."""
    capture_id = context.get_current_parameters()["capture_id"]
    connection = context.connection
    connection.execute(select(Capture.id).where(Capture.id == capture_id).with_for_update())
    latest = connection.scalar(select(func.max(LabellingResult.number))
                               .where(LabellingResult.capture_id == capture_id))
    return (latest or 0) + 1


class LabellingResult(Base):
    """A revision of a capture's labelling (immutable): the labelled C3D and its report.

    Revision 1, 2, ... per capture. A label job's result (`job_id` set, `parent` None) is the
    labeller's; a correction or a restore (`job_id` None) derives from revision `parent`, keeps
    its author, reason and edits, and the model version of the labelling it corrects.
    """

    __tablename__ = "results"
    __table_args__ = (UniqueConstraint("capture_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    capture_id: Mapped[int] = mapped_column(ForeignKey("captures.id"), index=True)
    number: Mapped[int] = mapped_column(default=_next_number)
    parent: Mapped[int | None]
    model_version_id: Mapped[int] = mapped_column(ForeignKey("model_versions.id"), index=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    author: Mapped[str] = mapped_column(String(200), default="labeller")
    reason: Mapped[str] = mapped_column(Text, default="")
    edits: Mapped[list[Any]] = mapped_column(default=list)
    """The edits (`autolabel.corrections`) that made this revision from its parent, as JSON."""
    labelled_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    report: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    model_version: Mapped[ModelVersion] = relationship(viewonly=True)
