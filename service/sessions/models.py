"""Session, capture and labelling-result tables."""
from __future__ import annotations

from datetime import date, datetime
from typing import Any

from sqlalchemy import ForeignKey, String, Text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from service.db import Base, utcnow


class CaptureSession(Base):
    """A lab session: captures of one subject on one day, labelled with one marker set."""

    __tablename__ = "sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    subject: Mapped[str | None] = mapped_column(String(200))
    date: Mapped[date | None]
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    captures: Mapped[list[Capture]] = relationship(back_populates="session", order_by="Capture.id")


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

    session: Mapped[CaptureSession] = relationship(back_populates="captures")


class LabellingResult(Base):
    """A labelled capture: the labelled C3D and the report, and the model version that made it."""

    __tablename__ = "results"

    id: Mapped[int] = mapped_column(primary_key=True)
    capture_id: Mapped[int] = mapped_column(ForeignKey("captures.id"), index=True)
    model_version_id: Mapped[int] = mapped_column(ForeignKey("model_versions.id"), index=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id"))
    labelled_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    report: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
