"""Request and response bodies of model versions and training."""
from __future__ import annotations

import dataclasses
import typing
from collections import Counter
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, computed_field, create_model

from autolabel.params import TrainingParams
from service.revisions.schemas import CorrectionsOut
from service.schemas import Out, Text

TrialId = Annotated[int, Field(ge=1, le=2**31 - 1)]


def parameter_schema(spec: type, name: str, doc: str, skip: frozenset[str] = frozenset()) -> type[BaseModel]:
    """A request body of the parameters declared in `spec` (autolabel.params), each optional
    (left out: the declared default) and bounded as declared."""
    fields: dict[str, Any] = {}
    hints = typing.get_type_hints(spec)
    for f in dataclasses.fields(spec):
        if f.name in skip:
            continue
        help, bounds, length = f.metadata["help"], f.metadata["bounds"], f.metadata["length"]
        if length:  # a tuple of integers
            kind: Any = list[Annotated[int, Field(**bounds)]]
            field = Field(None, min_length=length[0], max_length=length[1], description=help)
        else:
            kind, field = hints[f.name], Field(None, description=help, **bounds)
        fields[f.name] = (kind | None, field)
    return create_model(name, __config__=ConfigDict(extra="forbid"), __doc__=doc, **fields)


TrainParams = parameter_schema(TrainingParams, "TrainParams", "Training parameters of `autolabel.Labeller`; "
                               "each left out takes the library's default.", frozenset({"markers", "vertical"}))


class TrainRequest(BaseModel):
    """Train a new version from some or all of the marker set's trials."""

    trial_ids: list[TrialId] | None = Field(None, min_length=1, max_length=10_000,
                                            description="default: every trial of the marker set")
    params: TrainParams = Field(default_factory=TrainParams)
    cross_validate: bool = Field(True, description="leave one subject out for the metrics: "
                                 "one more training per subject")
    force: bool = Field(False, description="train even on trials with unresolved audit findings "
                        "(suspected label swaps)")

    model_config = {"json_schema_extra": {"examples": [{"trial_ids": [1, 2, 3],
                                                        "params": {"epochs": 60, "seed": 0}}]}}


class ModelVersionOut(Out):
    """A trained version: artifact, parameters, library versions, lineage and metrics."""

    id: int
    marker_set_id: int
    version: int
    artifact_sha256: str
    params: dict[str, Any]
    library_versions: dict[str, Any]
    training_job_id: int | None
    dataset: list[dict[str, Any]]
    metrics: dict[str, Any]
    archived: bool
    created_at: datetime
    aliases: list[str] = Field(default_factory=list, description="aliases that point here")
    corrections: CorrectionsOut | None = Field(None, description="how much of its labelling people "
                                               "corrected (None: it has labelled nothing yet)")

    @computed_field(description="the movement kinds of its training trials, with their number of "
                                "trials: a kind left out is one the model never saw")
    @property
    def kinds(self) -> dict[str, int]:
        return dict(sorted(Counter(entry.get("kind", "unknown") for entry in self.dataset).items()))


class AliasMove(BaseModel):
    """Point an alias at a version of the marker set."""

    version: int = Field(ge=1, le=2**31 - 1)
    reason: Text = ""
    force: bool = Field(False, description="promote to production even if less accurate")

    model_config = {"json_schema_extra": {"examples": [{"version": 2, "reason": "more subjects"}]}}


class Rollback(BaseModel):
    reason: Text = ""


class AliasOut(Out):
    name: str
    version: int
    model_version_id: int
    updated_at: datetime


class AliasEventOut(Out):
    """One move of an alias: from which version to which, who, why and when."""

    id: int
    alias: str
    from_version: int | None
    to_version: int
    actor: str
    reason: str
    created_at: datetime


class FindingOut(Out):
    """A suspected swap of two labels in a training trial, over frames `start` to `stop`
    (0-based, `stop` exclusive); `unresolved` until dismissed."""

    id: int
    trial_id: int
    file_name: str
    subject: str
    labels: list[str]
    start: int
    stop: int
    evidence: str
    job_id: int | None = Field(description="the audit or training job that found it")
    state: Literal["unresolved", "dismissed"]
    dismissed_by: str | None
    dismissed_at: datetime | None
    reason: str = Field(description="why it was dismissed")
    created_at: datetime


class Dismissal(BaseModel):
    """Dismiss a finding: the labels are right after all (or the swap does not matter)."""

    reason: Annotated[Text, Field(min_length=1)]

    model_config = {"json_schema_extra": {"examples": [{"reason": "checked in Nexus: the labels are right"}]}}
