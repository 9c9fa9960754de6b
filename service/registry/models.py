"""Model version, alias, alias-history and training-audit finding tables."""
from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import ForeignKey, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column, relationship

from service.db import Base, utcnow
from service.trials.models import TrainingTrial


class ModelVersion(Base):
    """An immutable trained model: version 1, 2, ... per marker set, with its lineage."""

    __tablename__ = "model_versions"
    __table_args__ = (UniqueConstraint("marker_set_id", "version"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"))
    version: Mapped[int]
    artifact_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    params: Mapped[dict[str, Any]]
    library_versions: Mapped[dict[str, Any]]
    training_job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    dataset: Mapped[list[Any]]
    """The manifest: one `{trial_id, sha256, subject, file_name, ...}` per training trial; a trial
    promoted from a capture names its `capture_id` and `revision`."""
    metrics: Mapped[dict[str, Any]]
    archived: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Alias(Base):
    """A named pointer such as `production` from a marker set to one of its versions."""

    __tablename__ = "aliases"

    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"), primary_key=True)
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    model_version_id: Mapped[int] = mapped_column(ForeignKey("model_versions.id"))
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)

    model_version: Mapped[ModelVersion] = relationship(viewonly=True)


class AliasEvent(Base):
    """One move of an alias (append-only): from, to, who, why and when."""

    __tablename__ = "alias_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    marker_set_id: Mapped[int] = mapped_column(ForeignKey("marker_sets.id"))
    alias: Mapped[str] = mapped_column(String(64))
    from_version_id: Mapped[int | None] = mapped_column(ForeignKey("model_versions.id"))
    to_version_id: Mapped[int] = mapped_column(ForeignKey("model_versions.id"))
    actor: Mapped[str] = mapped_column(String(200))
    reason: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)

    from_model_version: Mapped[ModelVersion | None] = relationship(foreign_keys=[from_version_id],
                                                                   viewonly=True)
    to_model_version: Mapped[ModelVersion] = relationship(foreign_keys=[to_version_id], viewonly=True)


class TrialFinding(Base):
    """A suspected swap of two labels in a training trial, found by an audit (`autolabel.audit`).

    It is unresolved until dismissed (who, when, why); training on its trial needs `force` while
    it is. A corrected file uploaded again is a new trial, and the old one can be left out."""

    __tablename__ = "trial_findings"
    __table_args__ = (UniqueConstraint("trial_id", "label_a", "label_b", "start", "stop"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    label_a: Mapped[str] = mapped_column(String(200))
    label_b: Mapped[str] = mapped_column(String(200))
    start: Mapped[int]
    """First frame (0-based) of the swap."""
    stop: Mapped[int]
    """The frame after its last."""
    evidence: Mapped[str] = mapped_column(Text)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    """The audit or training job that found it."""
    dismissed_by: Mapped[str | None] = mapped_column(String(200))
    dismissed_at: Mapped[datetime | None]
    reason: Mapped[str] = mapped_column(Text, default="")
    """Why it was dismissed."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    trial: Mapped[TrainingTrial] = relationship(viewonly=True)
