"""Scheduled labelling on SQLite and PostgreSQL: cron in a time zone, each fire time once."""
from __future__ import annotations

import io
import time
from datetime import UTC, datetime, timedelta

from sqlalchemy import func, select

from autolabel import Labeller, read_trial, trial_bytes
from autolabel.simulate import simulate_capture
from service.blobs import service as blobs
from service.db import utcnow
from service.jobs.models import Job
from service.markersets.models import MarkerSet
from service.registry import service as registry
from service.schedules import service as schedules
from service.schedules.models import Schedule, ScheduleRun
from service.sessions.models import Capture, CaptureSession, LabellingResult


def add_marker_set(db, labels=("A", "B", "C")) -> int:
    with db.transaction() as session:
        marker_set = MarkerSet(name="running", labels=list(labels), vertical_axis="y")
        session.add(marker_set)
        session.flush()
        return marker_set.id


def add_schedule(db, marker_set_id, cron, timezone="Europe/Vienna", **fields) -> int:
    with db.transaction() as session:
        schedule = Schedule(marker_set_id=marker_set_id, cron=cron, timezone=timezone,
                            action="label-pending", **fields)
        session.add(schedule)
        session.flush()
        return schedule.id


def test_fire_times_follow_the_time_zone_and_its_daylight_saving():
    nightly = Schedule(cron="0 2 * * *", timezone="Europe/Vienna")
    assert schedules.next_fire(nightly, datetime(2025, 1, 10, 12, tzinfo=UTC)) == datetime(2025, 1, 11, 1, tzinfo=UTC)
    assert schedules.next_fire(nightly, datetime(2025, 7, 10, 12, tzinfo=UTC)) == datetime(2025, 7, 11, 0, tzinfo=UTC)
    # 02:00 does not exist on 30 March 2025 in Vienna: the clocks go from 02:00 to 03:00
    assert schedules.next_fire(nightly, datetime(2025, 3, 29, 12, tzinfo=UTC)) == datetime(2025, 3, 30, 1, tzinfo=UTC)


def test_a_fire_time_missed_during_downtime_runs_once(db):
    now = utcnow()
    schedule_id = add_schedule(db, add_marker_set(db), "0 2 * * *",
                               created_at=now - timedelta(days=10), last_fire_at=now - timedelta(days=4))
    with db.transaction() as session:
        (tick,) = schedules.enqueue_due(session, now)
    expected = schedules.next_fire(Schedule(cron="0 2 * * *", timezone="Europe/Vienna"),
                                   now - timedelta(days=1))
    assert tick.payload == {"schedule_id": schedule_id, "fire_at": expected.isoformat()}
    assert tick.dedupe_key == f"schedule:{schedule_id}:{expected.isoformat()}"
    with db.transaction() as session:
        assert schedules.enqueue_due(session, now) == []
        assert session.get(Schedule, schedule_id).last_fire_at == expected


def test_a_new_or_disabled_schedule_is_not_due(db):
    marker_set_id = add_marker_set(db)
    add_schedule(db, marker_set_id, "0 2 * * *")
    add_schedule(db, marker_set_id, "* * * * *", enabled=False, created_at=utcnow() - timedelta(days=1))
    with db.transaction() as session:
        assert schedules.enqueue_due(session, utcnow()) == []


def test_a_fire_time_runs_once_with_three_workers(database_url, db, worker_pool, wait_for, data):
    running = data / "hamner2013-running"
    training = [read_trial(running / s / "Run_3.trc") for s in ("subject01", "subject02")]
    labels = training[0].labels
    model = Labeller(markers=labels, vertical=1, epochs=1).fit(training)
    artifact = io.BytesIO()
    model.save(artifact)
    marker_set_id = add_marker_set(db, labels)

    def add_pending_capture(session, lab_session, seed) -> int:
        capture, _ = simulate_capture(read_trial(running / "subject08" / "Run_3.trc"), labels, seed=seed)
        row = Capture(session_id=lab_session.id, file_name=f"capture{seed}.c3d", frames=capture.n_frames,
                      rate=capture.rate,
                      blob_sha256=blobs.store_bytes(session, trial_bytes(capture, "c3d")).sha256)
        session.add(row)
        session.flush()
        return row.id

    with db.transaction() as session:
        version = registry.create_version(
            session, marker_set_id, artifact_sha256=blobs.store(session, artifact).sha256,
            params=model.get_params(), library_versions=model.versions_, dataset=[],
            metrics=model.metrics_)
        lab = CaptureSession(marker_set_id=marker_set_id, name="night")
        session.add(lab)
        session.flush()
        pending = [add_pending_capture(session, lab, seed) for seed in (1, 2)]
    # Once a day, a minute ago (UTC): due now, and not again during the test.
    fired = (utcnow() - timedelta(minutes=1)).replace(second=0, microsecond=0)
    schedule_id = add_schedule(db, marker_set_id, f"{fired.minute} {fired.hour} * * *", timezone="UTC",
                               created_at=utcnow() - timedelta(days=2))

    def labelled() -> int:
        with db.transaction() as session:
            return session.scalar(select(func.count()).select_from(LabellingResult))

    assert labelled() == 0
    pool = worker_pool(database_url, 3)
    wait_for(lambda: labelled() == 2, 120, interval=0.5, what="the scheduled labelling")
    with db.transaction() as session:
        lab = session.scalars(select(CaptureSession)).one()
        later = add_pending_capture(session, lab, 3)
    time.sleep(2)  # many schedule checks by three workers
    with db.transaction() as session:
        ticks = session.scalars(select(Job).where(Job.kind == "schedule-tick")).all()
        assert [(t.state, t.payload["fire_at"]) for t in ticks] == [("succeeded", fired.isoformat())]
        (schedule_run,) = session.scalars(select(ScheduleRun)).all()
        assert (schedule_run.schedule_id, schedule_run.fire_at) == (schedule_id, fired)
        assert len(schedule_run.label_job_ids) == 2
        labels_made = session.scalars(select(Job).where(Job.kind == "label")).all()
        assert sorted(j.payload["capture_id"] for j in labels_made) == pending
        assert {j.payload["model_version_id"] for j in labels_made} == {version.id}
        assert session.get(Capture, later).job_id is None, "labelled before the next run"
        summary = schedules.summaries(session, [schedule_run])[schedule_run.id]
        assert summary | {"seconds": None} == {
            "labelled": 2, "failed": 0, "waiting": 0, "seconds": None}
        assert summary["seconds"] > 0
    assert pool.stop() == 0
