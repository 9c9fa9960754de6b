"""Request and response bodies of model versions and training."""
from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from service.schemas import Out, Text

TrialId = Annotated[int, Field(ge=1, le=2**31 - 1)]


class TrainParams(BaseModel):
    """Parameters of `autolabel.Labeller`; each left out takes the library's default."""

    model_config = ConfigDict(extra="forbid")

    grid: list[Annotated[int, Field(ge=1, le=16)]] | None = Field(
        None, min_length=3, max_length=3, description="sensors along the box's x, y, z")
    hidden: list[Annotated[int, Field(ge=1, le=4096)]] | None = Field(None, min_length=1, max_length=8)
    epochs: int | None = Field(None, ge=1, le=10_000)
    batch_size: int | None = Field(None, ge=1, le=65_536)
    learning_rate: float | None = Field(None, gt=0, le=1)
    heading_jitter: float | None = Field(None, ge=0, le=180)
    scale_jitter: float | None = Field(None, ge=0, lt=1)
    noise: float | None = Field(None, ge=0, le=100)
    hide_fraction: float | None = Field(None, ge=0, lt=1)
    ghost_rate: float | None = Field(None, ge=0, le=10)
    box_quantile: float | None = Field(None, ge=0, lt=0.5)
    max_acceleration: float | None = Field(None, gt=0, le=1e6)
    reach: float | None = Field(None, gt=0, le=1e5)
    reject_cost: float | None = Field(None, gt=0, le=100)
    max_gap: float | None = Field(None, ge=0, le=60)
    seed: int | None = Field(None, ge=0, le=2**31 - 1)


class TrainRequest(BaseModel):
    """Train a new version from some or all of the marker set's trials."""

    trial_ids: list[TrialId] | None = Field(None, min_length=1, max_length=10_000,
                                            description="default: every trial of the marker set")
    params: TrainParams = Field(default_factory=TrainParams)
    cross_validate: bool = Field(True, description="leave one subject out for the metrics: "
                                 "one more training per subject")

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
