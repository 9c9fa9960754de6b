"""`/marker-sets/{id}/models`: train new versions and list them."""
from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from service.deps import DbSession, Limit, MarkerSetDep, Offset, Operator, Reader
from service.errors import Problem, problems
from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.jobs.schemas import JobOut
from service.pagination import paginate
from service.registry.models import Alias, ModelVersion
from service.registry.schemas import ModelVersionOut, TrainRequest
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
               "params": body.params.model_dump(exclude_none=True)}
    return enqueue(session, "train", payload)


@router.get("", response_model=Page[ModelVersionOut])
def list_models(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                limit: Limit = 50, offset: Offset = 0):
    """The marker set's versions, newest first, with the aliases that point at them."""
    aliases: dict[int, list[str]] = {}
    for alias in session.scalars(select(Alias).where(Alias.marker_set_id == marker_set.id)):
        aliases.setdefault(alias.model_version_id, []).append(alias.name)

    def with_aliases(version: ModelVersion) -> ModelVersionOut:
        out = ModelVersionOut.model_validate(version)
        out.aliases = sorted(aliases.get(version.id, []))
        return out

    query = (select(ModelVersion).where(ModelVersion.marker_set_id == marker_set.id)
             .order_by(ModelVersion.version.desc()))
    return paginate(session, query, ModelVersionOut, limit, offset, convert=with_aliases)
