"""`/marker-sets/{id}/models`: train new versions and list them; aliases and their history."""
from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi import Path as FastApiPath
from sqlalchemy import select

from service.deps import (Admin, DbSession, Id, Limit, MarkerSetDep, ModelVersionDep, Offset, Operator,
                          Reader)
from service.errors import problems
from service.jobs.models import Job
from service.jobs.schemas import JobOut
from service.pagination import paginate
from service.registry import service as registry
from service.registry.models import ModelVersion
from service.registry.schemas import (AliasEventOut, AliasMove, AliasOut, Dismissal, FindingOut,
                                      ModelVersionOut, Rollback, TrainRequest)
from service.revisions.service import CorrectionFigures, correction_figures
from service.schemas import Page

router = APIRouter(prefix="/marker-sets/{marker_set_id}/models", tags=["models"],
                   responses=problems(401, 403, 404, 422))


@router.post("", status_code=202, response_model=JobOut, responses=problems(409))
def train_model(key: Operator, marker_set: MarkerSetDep, body: TrainRequest,
                session: DbSession) -> Job:
    """Start training a new version; answers with the training job. Trials with unresolved
    audit findings (409) need `force`; the job audits the trials again before it trains."""
    return registry.request_training(session, marker_set, body.trial_ids,
                                     body.params.model_dump(exclude_none=True), body.cross_validate, body.force)


@router.get("", response_model=Page[ModelVersionOut])
def list_models(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                limit: Limit = 50, offset: Offset = 0):
    """The marker set's versions, newest first, with the aliases that point at them."""
    aliases = registry.aliases_by_version(session, marker_set.id)
    figures = correction_figures(session, select(ModelVersion.id)
                                 .where(ModelVersion.marker_set_id == marker_set.id))
    return paginate(session, registry.versions(marker_set.id), ModelVersionOut, limit, offset,
                    convert=lambda version: _version_out(version, aliases.get(version.id, []),
                                                         figures.get(version.id)))


def _version_out(version: ModelVersion, aliases: list[str],
                 figures: CorrectionFigures | None = None) -> ModelVersionOut:
    return ModelVersionOut.model_validate(version).model_copy(update={
        "aliases": aliases, "corrections": figures.out() if figures else None})


@router.get("/{version}", response_model=ModelVersionOut, responses=problems(404))
def get_model(key: Reader, version: ModelVersionDep, session: DbSession) -> ModelVersionOut:
    """One version: its lineage (training job, the trials and their hashes), metrics, aliases."""
    return _version_out(version, registry.alias_names(session, version),
                        correction_figures(session, [version.id]).get(version.id))


@router.post("/{version}/archive", response_model=ModelVersionOut, responses=problems(404, 409))
def archive_model(key: Admin, version: ModelVersionDep, session: DbSession) -> ModelVersionOut:
    """Archive a version that no alias points at (admin)."""
    registry.archive(session, version)
    return _version_out(version, [])


aliases = APIRouter(prefix="/marker-sets/{marker_set_id}", tags=["models"],
                    responses=problems(401, 403, 404, 422))
AliasName = Annotated[str, FastApiPath(pattern=r"^[a-z][a-z0-9-]{0,63}$",
                                       description="alias name, such as production or candidate")]


@aliases.get("/aliases", response_model=Page[AliasOut])
def list_aliases(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                 limit: Limit = 50, offset: Offset = 0):
    """The marker set's aliases and the versions they point at."""
    return paginate(session, registry.aliases(marker_set.id), AliasOut, limit, offset,
                    convert=registry.alias_out)


@aliases.post("/aliases/{alias}", response_model=AliasEventOut, responses=problems(409))
def move_alias(key: Admin, marker_set: MarkerSetDep, alias: AliasName, body: AliasMove,
               session: DbSession) -> AliasEventOut:
    """Point an alias at a version (admin); `production` needs `force` to go to a version
    whose cross-validated accuracy is below its current one's."""
    version = registry.get_version(session, marker_set.id, body.version)
    return registry.event_out(registry.promote(session, version, alias, actor=key.name,
                                               reason=body.reason, force=body.force))


@aliases.post("/aliases/{alias}/rollback", response_model=AliasEventOut, responses=problems(409))
def rollback_alias(key: Admin, marker_set: MarkerSetDep, alias: AliasName, body: Rollback,
                   session: DbSession) -> AliasEventOut:
    """Move an alias back to the version it pointed at before its last move (admin)."""
    return registry.event_out(registry.rollback(session, marker_set.id, alias, actor=key.name,
                                                reason=body.reason))


@aliases.get("/alias-events", response_model=Page[AliasEventOut])
def alias_history(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                  alias: Annotated[str | None, Query(pattern=r"^[a-z][a-z0-9-]{0,63}$")] = None,
                  limit: Limit = 50, offset: Offset = 0):
    """Every move of the marker set's aliases, newest first (append-only)."""
    return paginate(session, registry.alias_events(marker_set.id, alias), AliasEventOut, limit,
                    offset, convert=registry.event_out)


@aliases.post("/audit", status_code=202, response_model=JobOut, tags=["training audit"])
def audit_trials(key: Operator, marker_set: MarkerSetDep, session: DbSession) -> Job:
    """Audit all the marker set's training trials for swapped labels, each against the others
    (`autolabel audit`); answers with the audit job. Training audits its trials too."""
    return registry.request_audit(session, marker_set)


@aliases.get("/findings", response_model=Page[FindingOut], tags=["training audit"])
def list_findings(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                  state: Annotated[Literal["unresolved", "dismissed"] | None, Query()] = None,
                  limit: Limit = 50, offset: Offset = 0):
    """The audits' findings on the marker set's trials, by trial and frame."""
    return paginate(session, registry.findings(marker_set.id, state), FindingOut, limit, offset,
                    convert=registry.finding_out)


@aliases.post("/findings/{finding_id}/dismiss", response_model=FindingOut, tags=["training audit"],
              responses=problems(409))
def dismiss_finding(key: Operator, marker_set: MarkerSetDep, finding_id: Id, body: Dismissal,
                    session: DbSession) -> FindingOut:
    """Resolve a finding: the labels are right after all; training on its trial no longer
    needs `force`. (Or upload the corrected file and leave the old trial out.)"""
    finding = registry.get_finding(session, marker_set.id, finding_id)
    return registry.finding_out(registry.dismiss(session, finding, actor=key.name, reason=body.reason))
