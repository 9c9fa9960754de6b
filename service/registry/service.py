"""Registry logic: numbering versions, and moving aliases with their history."""
from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from service.db import utcnow
from service.markersets.models import MarkerSet
from service.registry.models import Alias, AliasEvent, ModelVersion

PRODUCTION = "production"


def create_version(session: Session, marker_set_id: int, **fields: Any) -> ModelVersion:
    """Add the marker set's next version (flushed); the first one becomes `production`."""
    session.get(MarkerSet, marker_set_id, with_for_update=True)  # one numbering at a time
    latest = session.scalar(
        select(func.max(ModelVersion.version)).where(ModelVersion.marker_set_id == marker_set_id)
    )
    version = ModelVersion(marker_set_id=marker_set_id, version=(latest or 0) + 1, **fields)
    session.add(version)
    session.flush()
    if resolve(session, marker_set_id, PRODUCTION) is None:
        move_alias(session, version, PRODUCTION, actor="system", reason="first version")
    return version


def resolve(session: Session, marker_set_id: int, alias: str) -> ModelVersion | None:
    """The version an alias of the marker set points at, if any."""
    query = (
        select(ModelVersion)
        .join(Alias, Alias.model_version_id == ModelVersion.id)
        .where(Alias.marker_set_id == marker_set_id, Alias.name == alias)
    )
    return session.scalars(query).one_or_none()


def move_alias(session: Session, version: ModelVersion, alias: str, *, actor: str,
               reason: str) -> AliasEvent:
    """Point `alias` at `version` and record the move (flushed)."""
    key = {"marker_set_id": version.marker_set_id, "name": alias}
    current = session.get(Alias, key, with_for_update=True)
    event = AliasEvent(
        marker_set_id=version.marker_set_id,
        alias=alias,
        from_version_id=current.model_version_id if current else None,
        to_version_id=version.id,
        actor=actor,
        reason=reason,
    )
    if current is None:
        session.add(Alias(**key, model_version_id=version.id))
    else:
        current.model_version_id, current.updated_at = version.id, utcnow()
    session.add(event)
    session.flush()
    return event
