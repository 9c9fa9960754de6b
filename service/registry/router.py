"""`/marker-sets/{id}/models`: train new versions and list them."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi import Path as FastApiPath
from sqlalchemy import select

from service.deps import (Admin, DbSession, Limit, MarkerSetDep, ModelVersionDep, Offset, Operator,
                          Reader)
from service.errors import Problem, not_found, problems
from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.jobs.schemas import JobOut
from service.pagination import paginate
from service.registry import service as registry
from service.registry.models import Alias, AliasEvent, ModelVersion
from service.registry.schemas import (AliasEventOut, AliasMove, AliasOut, ModelVersionOut, Rollback,
                                      TrainRequest)
from service.schemas import Page
from service.trials.models import TrainingTrial

router = APIRouter(prefix="/marker-sets/{marker_set_id}/models", tags=["models"],
                   responses=problems(401, 403, 404, 422))


@router.post("", status_code=202, response_model=JobOut)
def train_model(key: Operator, marker_set: MarkerSetDep, body: TrainRequest,
                session: DbSession) -> Job:
    """Start training a new version; answers with the training job."""
    stored = set(session.scalars(select(TrainingTrial.id)
                                 .where(TrainingTrial.marker_set_id == marker_set.id)))
    trial_ids = sorted(set(body.trial_ids)) if body.trial_ids else sorted(stored)
    if not trial_ids:
        raise Problem(422, f"marker set {marker_set.name!r} has no training trials: upload some first",
                      kind="no-trials")
    unknown = sorted(set(trial_ids) - stored)
    if unknown:
        raise Problem(422, f"marker set {marker_set.name!r} has no trials {unknown}", kind="no-trials")
    payload = {"marker_set_id": marker_set.id, "trial_ids": trial_ids,
               "params": body.params.model_dump(exclude_none=True),
               "cross_validate": body.cross_validate}
    return enqueue(session, "train", payload)


@router.get("", response_model=Page[ModelVersionOut])
def list_models(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                limit: Limit = 50, offset: Offset = 0):
    """The marker set's versions, newest first, with the aliases that point at them."""
    aliases: dict[int, list[str]] = {}
    for alias in session.scalars(select(Alias).where(Alias.marker_set_id == marker_set.id)):
        aliases.setdefault(alias.model_version_id, []).append(alias.name)

    query = (select(ModelVersion).where(ModelVersion.marker_set_id == marker_set.id)
             .order_by(ModelVersion.version.desc()))
    return paginate(session, query, ModelVersionOut, limit, offset,
                    convert=lambda version: _with_aliases(version, aliases))


def _with_aliases(version: ModelVersion, aliases: dict[int, list[str]]) -> ModelVersionOut:
    out = ModelVersionOut.model_validate(version)
    out.aliases = sorted(aliases.get(version.id, []))
    return out


def _aliases_of(session, version: ModelVersion) -> dict[int, list[str]]:
    names = session.scalars(select(Alias.name).where(Alias.model_version_id == version.id)).all()
    return {version.id: list(names)}


@router.get("/{version}", response_model=ModelVersionOut, responses=problems(404))
def get_model(key: Reader, version: ModelVersionDep, session: DbSession) -> ModelVersionOut:
    """One version: its lineage (training job, the trials and their hashes), metrics, aliases."""
    return _with_aliases(version, _aliases_of(session, version))


@router.post("/{version}/archive", response_model=ModelVersionOut, responses=problems(404, 409))
def archive_model(key: Admin, version: ModelVersionDep, session: DbSession) -> ModelVersionOut:
    """Archive a version that no alias points at (admin)."""
    try:
        registry.archive(session, version)
    except registry.RegistryError as error:
        raise Problem(409, str(error), kind="conflict") from None
    return _with_aliases(version, {})


aliases = APIRouter(prefix="/marker-sets/{marker_set_id}", tags=["models"],
                    responses=problems(401, 403, 404, 422))
AliasName = Annotated[str, FastApiPath(pattern=r"^[a-z][a-z0-9-]{0,63}$",
                                       description="alias name, such as production or candidate")]


def _event_out(session, event: AliasEvent) -> AliasEventOut:
    def number(version_id: int | None) -> int | None:
        return session.get(ModelVersion, version_id).version if version_id else None

    return AliasEventOut(id=event.id, alias=event.alias, from_version=number(event.from_version_id),
                         to_version=number(event.to_version_id), actor=event.actor,
                         reason=event.reason, created_at=event.created_at)


@aliases.get("/aliases", response_model=Page[AliasOut])
def list_aliases(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                 limit: Limit = 50, offset: Offset = 0):
    """The marker set's aliases and the versions they point at."""
    query = select(Alias).where(Alias.marker_set_id == marker_set.id).order_by(Alias.name)
    return paginate(session, query, AliasOut, limit, offset, convert=lambda alias: AliasOut(
        name=alias.name, version=session.get(ModelVersion, alias.model_version_id).version,
        model_version_id=alias.model_version_id, updated_at=alias.updated_at))


@aliases.post("/aliases/{alias}", response_model=AliasEventOut, responses=problems(409))
def move_alias(key: Admin, marker_set: MarkerSetDep, alias: AliasName, body: AliasMove,
               session: DbSession) -> AliasEventOut:
    """Point an alias at a version (admin); `production` needs `force` to go to a version
    whose cross-validated accuracy is below its current one's."""
    version = session.scalars(select(ModelVersion).where(
        ModelVersion.marker_set_id == marker_set.id, ModelVersion.version == body.version)).first()
    if version is None:
        raise not_found(f"marker set {marker_set.id}: version", body.version)
    try:
        event = registry.promote(session, version, alias, actor=key.name, reason=body.reason,
                                 force=body.force)
    except registry.RegistryError as error:
        raise Problem(409, str(error), kind="conflict") from None
    return _event_out(session, event)


@aliases.post("/aliases/{alias}/rollback", response_model=AliasEventOut, responses=problems(409))
def rollback_alias(key: Admin, marker_set: MarkerSetDep, alias: AliasName, body: Rollback,
                   session: DbSession) -> AliasEventOut:
    """Move an alias back to the version it pointed at before its last move (admin)."""
    try:
        event = registry.rollback(session, marker_set.id, alias, actor=key.name, reason=body.reason)
    except registry.RegistryError as error:
        raise Problem(409, str(error), kind="conflict") from None
    return _event_out(session, event)


@aliases.get("/alias-events", response_model=Page[AliasEventOut])
def alias_history(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                  alias: Annotated[str | None, Query(pattern=r"^[a-z][a-z0-9-]{0,63}$")] = None,
                  limit: Limit = 50, offset: Offset = 0):
    """Every move of the marker set's aliases, newest first (append-only)."""
    query = select(AliasEvent).where(AliasEvent.marker_set_id == marker_set.id)
    if alias:
        query = query.where(AliasEvent.alias == alias)
    return paginate(session, query.order_by(AliasEvent.id.desc()), AliasEventOut, limit, offset,
                    convert=lambda event: _event_out(session, event))
