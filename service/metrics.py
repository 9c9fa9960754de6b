"""`GET /metrics` in Prometheus format, computed from the database at scrape time.

Workers are separate processes, often on other machines; the job table is the one place that
knows what they all did, so every metric here is a query, not an in-process counter."""
from __future__ import annotations

from collections.abc import Iterator

from fastapi import APIRouter, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from prometheus_client.core import (CounterMetricFamily, GaugeMetricFamily,
                                    HistogramMetricFamily)
from prometheus_client.registry import Collector, CollectorRegistry
from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from service.deps import DbSession, Reader
from service.jobs.models import STATES, Job
from service.registry.models import ModelVersion
from service.revisions.service import correction_figures
from service.sessions.models import Capture, LabellingResult

BUCKETS = (0.1, 0.5, 1, 5, 10, 30, 60, 300, 900, 3600)
"""Upper bounds of the job-duration histogram, in seconds."""


def _seconds(start, end, dialect: str):
    """`end - start` in seconds, as SQL for the database's dialect."""
    if dialect == "sqlite":
        return (func.julianday(end) - func.julianday(start)) * 86400.0
    return func.extract("epoch", end - start)


class DatabaseCollector(Collector):
    """Queue depth per state and kind, job durations, failures, labelled frames, and per model
    version how much of its labelling people corrected."""

    def __init__(self, session: Session):
        self.session = session

    def collect(self) -> Iterator:
        depth = GaugeMetricFamily("autolabel_jobs", "Jobs per state and kind.",
                                  labels=["state", "kind"])
        failures = CounterMetricFamily("autolabel_job_failures", "Jobs that failed for good.",
                                       labels=["kind"])
        durations = HistogramMetricFamily("autolabel_job_duration_seconds",
                                          "Run time of succeeded jobs (last attempt).",
                                          labels=["kind"])
        frames = CounterMetricFamily("autolabel_labelled_frames",
                                     "Frames of captures labelled; rate() gives frames per second.")
        session = self.session
        seconds = _seconds(Job.started_at, Job.finished_at, session.get_bind().dialect.name)
        counts = {(state, kind): n for state, kind, n in session.execute(
            select(Job.state, Job.kind, func.count()).group_by(Job.state, Job.kind))}
        histograms = session.execute(
            select(Job.kind, func.count(), func.coalesce(func.sum(seconds), 0.0),
                   *(func.sum(case((seconds <= bound, 1), else_=0)) for bound in BUCKETS))
            .where(Job.state == "succeeded", Job.started_at.is_not(None))
            .group_by(Job.kind)).all()
        labelled = session.scalar(select(func.coalesce(func.sum(Capture.frames), 0))
                                  .join(LabellingResult, LabellingResult.capture_id == Capture.id)
                                  .where(LabellingResult.job_id.is_not(None)))  # corrections label nothing
        for kind in sorted({kind for _, kind in counts}):
            for state in STATES:
                depth.add_metric([state, kind], counts.get((state, kind), 0))
            failures.add_metric([kind], counts.get(("failed", kind), 0))
        for kind, count, total, *cumulative in histograms:
            buckets = [(str(float(b)), n) for b, n in zip(BUCKETS, cumulative)]
            durations.add_metric([kind], [*buckets, ("+Inf", count)], sum_value=total)
        frames.add_metric([], labelled)
        yield from (depth, failures, durations, frames, *self._corrections(session))

    @staticmethod
    def _corrections(session: Session) -> Iterator:
        version = ["marker_set", "version"]
        edits = GaugeMetricFamily("autolabel_model_corrections_per_100_frames",
                                  "Edits people made per 100 frames a model version labelled.", labels=version)
        unedited = GaugeMetricFamily("autolabel_model_accepted_unedited_ratio",
                                     "Share of a model version's reviewed captures accepted as labelled.",
                                     labels=version)
        figures = correction_figures(session)
        names = session.execute(select(ModelVersion.id, ModelVersion.marker_set_id, ModelVersion.version)
                                .where(ModelVersion.id.in_(list(figures))))
        for version_id, marker_set_id, number in names:
            shown = figures[version_id].out()
            if shown.per_100_frames is not None:
                edits.add_metric([str(marker_set_id), str(number)], shown.per_100_frames)
            if shown.accepted_unedited is not None:
                unedited.add_metric([str(marker_set_id), str(number)], shown.accepted_unedited)
        return edits, unedited


router = APIRouter()


@router.get("/metrics", include_in_schema=False)  # Prometheus text, not part of the JSON API
def get_metrics(key: Reader, session: DbSession) -> Response:
    """Prometheus metrics (reader): queue depth, job durations, failures, labelled frames, and
    per model version the corrections per 100 labelled frames and the share accepted unedited."""
    registry = CollectorRegistry()
    registry.register(DatabaseCollector(session))
    return Response(generate_latest(registry), media_type=CONTENT_TYPE_LATEST)
