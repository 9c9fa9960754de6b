"""Registry logic: numbering versions, finding them, training new ones, and moving aliases
with their history; the training audit's findings, which training needs resolved (dismissed) or
forced. Its errors are answered by the app: `UnknownVersion` 404, `NoTrials` 422,
`RegistryError` 409."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session, joinedload

from service.db import utcnow
from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.markersets.models import MarkerSet
from service.registry.models import Alias, AliasEvent, ModelVersion, TrialFinding
from service.registry.schemas import AliasEventOut, AliasOut, FindingOut
from service.trials.models import TrainingTrial

if TYPE_CHECKING:
    from autolabel.audit import Finding

PRODUCTION = "production"


class UnknownVersion(LookupError):
    """A version number (or audit finding) that the marker set does not have."""


class NoTrials(ValueError):
    """A training request without trials of the marker set to train on."""


class RegistryError(Exception):
    """A registry change that the state of the versions and aliases does not allow."""


def get_version(session: Session, marker_set_id: int, number: int) -> ModelVersion:
    """The marker set's version `number`."""
    version = session.scalars(select(ModelVersion).where(
        ModelVersion.marker_set_id == marker_set_id, ModelVersion.version == number)).one_or_none()
    if version is None:
        raise UnknownVersion(f"marker set {marker_set_id}: version {number} does not exist")
    return version


def request_training(session: Session, marker_set: MarkerSet, trial_ids: list[int] | None,
                     params: dict[str, Any], cross_validate: bool, force: bool = False) -> Job:
    """Enqueue a `train` job on these trials of the marker set (None: all of them); trials with
    unresolved audit findings only with `force`. The job audits the trials again first."""
    stored = set(session.scalars(select(TrainingTrial.id)
                                 .where(TrainingTrial.marker_set_id == marker_set.id)))
    chosen = sorted(set(trial_ids)) if trial_ids else sorted(stored)
    if not chosen:
        raise NoTrials(f"marker set {marker_set.name!r} has no training trials: upload some first")
    if unknown := sorted(set(chosen) - stored):
        raise NoTrials(f"marker set {marker_set.name!r} has no trials {unknown}")
    if not force:
        require_resolved(session, chosen)
    payload = {"marker_set_id": marker_set.id, "trial_ids": chosen, "params": params,
               "cross_validate": cross_validate, "force": force}
    return enqueue(session, "train", payload)


def request_audit(session: Session, marker_set: MarkerSet) -> Job:
    """Enqueue an `audit` job of all the marker set's trials (one at a time per marker set)."""
    if session.scalar(select(TrainingTrial.id).where(TrainingTrial.marker_set_id == marker_set.id).limit(1)) is None:
        raise NoTrials(f"marker set {marker_set.name!r} has no training trials: upload some first")
    return enqueue(session, "audit", {"marker_set_id": marker_set.id}, dedupe_key=f"audit:{marker_set.id}")


def findings(marker_set_id: int, state: str | None = None) -> Select:
    """The audit findings on the marker set's trials, by trial and frame; `state` "unresolved"
    or "dismissed" picks."""
    query = _findings().where(TrainingTrial.marker_set_id == marker_set_id)
    if state is not None:
        query = query.where((TrialFinding.dismissed_at.is_(None)) == (state == "unresolved"))
    return query


def trial_findings(session: Session, trial_ids: list[int]) -> list[TrialFinding]:
    """The audit findings on these trials, by trial and frame."""
    return list(session.scalars(_findings().where(TrialFinding.trial_id.in_(trial_ids))))


def _findings() -> Select:
    return (select(TrialFinding).join(TrialFinding.trial).options(joinedload(TrialFinding.trial))
            .order_by(TrialFinding.trial_id, TrialFinding.start, TrialFinding.id))


def finding_out(finding: TrialFinding) -> FindingOut:
    return FindingOut(id=finding.id, trial_id=finding.trial_id, file_name=finding.trial.file_name,
                      subject=finding.trial.subject, labels=[finding.label_a, finding.label_b],
                      start=finding.start, stop=finding.stop, evidence=finding.evidence, job_id=finding.job_id,
                      state="unresolved" if finding.dismissed_at is None else "dismissed",
                      dismissed_by=finding.dismissed_by, dismissed_at=finding.dismissed_at,
                      reason=finding.reason, created_at=finding.created_at)


def record_findings(session: Session, found: list[tuple[int, Finding]], job_id: int) -> None:
    """Store what an audit found, `(trial id, finding)`, but for the findings stored before
    (dismissed ones stay dismissed)."""
    for trial_id, f in found:
        key = {"trial_id": trial_id, "label_a": f["labels"][0], "label_b": f["labels"][1],
               "start": f["start"], "stop": f["stop"]}
        if session.scalars(select(TrialFinding.id).filter_by(**key)).first() is None:
            session.add(TrialFinding(**key, evidence=f["evidence"], job_id=job_id))
    session.flush()


def require_resolved(session: Session, trial_ids: list[int]) -> None:
    """Raise RegistryError naming the trials' unresolved findings, if they have any."""
    unresolved = [f for f in trial_findings(session, trial_ids) if f.dismissed_at is None]
    if unresolved:
        named = "; ".join(f"trial {f.trial_id} ({f.trial.file_name}): finding {f.id}, {f.label_a} and {f.label_b} "
                          f"look swapped in frames {f.start}-{f.stop}" for f in unresolved[:5])
        more = f" and {len(unresolved) - 5} more" if len(unresolved) > 5 else ""
        raise RegistryError(f"unresolved audit findings: {named}{more}. Dismiss them, leave the trials out, "
                            f"or train with force")


def dismiss(session: Session, finding: TrialFinding, *, actor: str, reason: str) -> TrialFinding:
    """Resolve a finding by dismissing it (the labels are right after all)."""
    if finding.dismissed_at is not None:
        raise RegistryError(f"finding {finding.id} was dismissed already, by {finding.dismissed_by}")
    finding.dismissed_by, finding.dismissed_at, finding.reason = actor, utcnow(), reason
    session.flush()
    return finding


def get_finding(session: Session, marker_set_id: int, finding_id: int) -> TrialFinding:
    """The finding `finding_id` on one of the marker set's trials."""
    finding = session.scalars(findings(marker_set_id).where(TrialFinding.id == finding_id)).one_or_none()
    if finding is None:
        raise UnknownVersion(f"marker set {marker_set_id}: finding {finding_id} does not exist")
    return finding


def versions(marker_set_id: int) -> Select:
    """The marker set's versions, newest first."""
    return (select(ModelVersion).where(ModelVersion.marker_set_id == marker_set_id)
            .order_by(ModelVersion.version.desc()))


def alias_names(session: Session, version: ModelVersion) -> list[str]:
    """The names of the aliases that point at `version`, sorted."""
    return list(session.scalars(select(Alias.name).where(Alias.model_version_id == version.id)
                                .order_by(Alias.name)))


def aliases_by_version(session: Session, marker_set_id: int) -> dict[int, list[str]]:
    """Version id -> the sorted names of the marker set's aliases that point at it."""
    names: dict[int, list[str]] = {}
    query = select(Alias).where(Alias.marker_set_id == marker_set_id).order_by(Alias.name)
    for alias in session.scalars(query):
        names.setdefault(alias.model_version_id, []).append(alias.name)
    return names


def aliases(marker_set_id: int) -> Select:
    """The marker set's aliases by name, with their versions (read by `alias_out`)."""
    return (select(Alias).where(Alias.marker_set_id == marker_set_id)
            .options(joinedload(Alias.model_version)).order_by(Alias.name))


def alias_out(alias: Alias) -> AliasOut:
    return AliasOut(name=alias.name, version=alias.model_version.version,
                    model_version_id=alias.model_version_id, updated_at=alias.updated_at)


def alias_events(marker_set_id: int, alias: str | None = None) -> Select:
    """Every move of the marker set's aliases (or of one), newest first, with the versions
    (read by `event_out`) in the same query."""
    query = select(AliasEvent).where(AliasEvent.marker_set_id == marker_set_id)
    if alias:
        query = query.where(AliasEvent.alias == alias)
    return query.options(joinedload(AliasEvent.from_model_version),
                         joinedload(AliasEvent.to_model_version)).order_by(AliasEvent.id.desc())


def event_out(event: AliasEvent) -> AliasEventOut:
    came_from = event.from_model_version
    return AliasEventOut(id=event.id, alias=event.alias,
                         from_version=came_from.version if came_from else None,
                         to_version=event.to_model_version.version, actor=event.actor,
                         reason=event.reason, created_at=event.created_at)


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
    if names := alias_names(session, version):
        raise RegistryError(f"version {version.version} is the target of {', '.join(names)}")
    version.archived = True
