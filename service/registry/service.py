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


class RegistryError(Exception):
    """A registry change that the state of the versions and aliases does not allow."""


def accuracy(version: ModelVersion) -> float | None:
    """The version's cross-validated accuracy (share of correct labels), if it has one."""
    overall = (version.metrics.get("cross_validation") or {}).get("overall") or {}
    return overall.get("correct")


def promote(session: Session, version: ModelVersion, alias: str, *, actor: str, reason: str,
            force: bool = False) -> AliasEvent:
    """Move `alias` to `version`; `production` only to an equally or more accurate version
    than its current one, unless `force`."""
    if version.archived:
        raise RegistryError(f"version {version.version} is archived")
    current = resolve(session, version.marker_set_id, alias)
    if current is not None and current.id == version.id:
        raise RegistryError(f"{alias} points at version {version.version} already")
    if alias == PRODUCTION and current is not None and not force:
        new, old = accuracy(version), accuracy(current)
        if old is not None and (new is None or new < old):
            shown = "none" if new is None else f"{new:.2%}"
            raise RegistryError(
                f"version {version.version}'s cross-validated accuracy ({shown}) is below version "
                f"{current.version}'s ({old:.2%}); promote with force to do it anyway")
    return move_alias(session, version, alias, actor=actor, reason=reason)


def rollback(session: Session, marker_set_id: int, alias: str, *, actor: str,
             reason: str) -> AliasEvent:
    """Move `alias` back to the version it pointed at before its last move."""
    last = session.scalars(select(AliasEvent).where(
        AliasEvent.marker_set_id == marker_set_id, AliasEvent.alias == alias,
    ).order_by(AliasEvent.id.desc()).limit(1)).first()
    if last is None or last.from_version_id is None:
        raise RegistryError(f"{alias} has no earlier version to go back to")
    previous = session.get(ModelVersion, last.from_version_id)
    if previous.archived:
        raise RegistryError(f"{alias}'s earlier version {previous.version} is archived")
    return move_alias(session, previous, alias, actor=actor, reason=reason or "rollback")


def archive(session: Session, version: ModelVersion) -> None:
    """Archive a version that no alias points at."""
    names = session.scalars(select(Alias.name).where(Alias.model_version_id == version.id)).all()
    if names:
        raise RegistryError(f"version {version.version} is the target of {', '.join(names)}")
    version.archived = True
