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
from service.jobs.queue import enqueue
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


def add_schedule(db, marker_set_id, cron, timezone="Europe/Vienna", action="label-pending",
                 **fields) -> int:
    with db.transaction() as session:
        schedule = Schedule(marker_set_id=marker_set_id, cron=cron, timezone=timezone,
                            action=action, **fields)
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


def test_schedules_that_cannot_be_right_are_refused(api):
    admin = api("admin")
    marker_set = admin.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).json()

    def create(cron: str, timezone: str = "UTC"):
        return admin.post("/schedules", json={"marker_set_id": marker_set["id"], "cron": cron,
                                              "timezone": timezone})

    for cron, problem in [("0 0 1 1 * 0 2030", "has 7 fields; a schedule has five"),
                          ("* * * * * *", "has 6 fields"),
                          ("0 0 30 2 *", "never fires"),
                          ("*/10 * * * *", "fires 0:10:00 apart"),
                          ("0,30 2 * * *", "the shortest interval allowed is 1:00:00"),
                          ("0 2 * * mon-fry", "is not a cron expression")]:
        refused = create(cron)
        assert refused.status_code == 422, (cron, refused.text)
        assert refused.headers["content-type"] == "application/problem+json"
        assert refused.json()["type"] == "urn:autolabel:problem:invalid-schedule"
        assert problem in refused.json()["detail"], (cron, refused.json()["detail"])
    assert create("0 2 * * *", "Mars/Olympus").status_code == 422

    yearly = create("0 0 29 2 *", "Europe/Vienna")  # leap days only: rare, but it fires
    assert yearly.status_code == 201, yearly.text
    assert yearly.json()["next_fire_at"].startswith("20")
    nightly = create("30 2 * * *", "Europe/Vienna")  # the autumn's repeated 02:30 is 1 h apart
    assert nightly.status_code == 201, nightly.text
    changed = admin.patch(f"/schedules/{nightly.json()['id']}", json={"cron": "* * * * *"})
    assert changed.status_code == 422 and "apart" in changed.json()["detail"]
    assert admin.get(f"/schedules/{nightly.json()['id']}").json()["cron"] == "30 2 * * *"
    assert admin.patch(f"/schedules/{nightly.json()['id']}", json={"cron": "0 3 * * 1"}).status_code == 200


def test_a_stored_schedule_that_cannot_fire_is_disabled_and_stops_no_worker(database_url, db,
                                                                            worker_pool, wait_for):
    """Schedules stored before their cron was checked (as the crash-loop of issue 14 had)."""
    marker_set_id = add_marker_set(db)
    long_ago = utcnow() - timedelta(days=2)
    bad = [add_schedule(db, marker_set_id, cron, timezone=timezone, created_at=long_ago)
           for cron, timezone in [("0 0 1 1 * 0 2030", "UTC"), ("0 0 30 2 *", "UTC"),
                                  ("0 2 * * *", "Mars/Olympus"), ("not a cron", "UTC")]]
    with db.transaction() as session:
        jobs = [enqueue(session, "noop").id for _ in range(5)]

    def state() -> tuple[list[bool], list[str]]:
        with db.transaction() as session:
            return ([session.get(Schedule, s).enabled for s in bad],
                    [session.get(Job, j).state for j in jobs])

    pool = worker_pool(database_url, 2)
    wait_for(lambda: state() == ([False] * 4, ["succeeded"] * 5), 90,
             what=f"the bad schedules disabled and the jobs run: {state()}")
    log = pool.log()
    for schedule_id in bad:
        assert f"schedule {schedule_id} disabled: " in log
    assert "exited with code" not in log, "a worker process died"
    assert pool.stop() == 0


def test_a_relabel_run_skips_captures_whose_label_job_is_active(db):
    marker_set_id = add_marker_set(db)
    with db.transaction() as session:
        blob = blobs.store_bytes(session, b"labelled").sha256
        old, new = (registry.create_version(session, marker_set_id, artifact_sha256=blob, params={},
                                            library_versions={}, dataset=[], metrics={})
                    for _ in range(2))
        registry.move_alias(session, new, registry.PRODUCTION, actor="test", reason="newer")
        lab = CaptureSession(marker_set_id=marker_set_id, name="lab")
        session.add(lab)
        session.flush()
        captures = {}
        for name, version, job_state in [("stale", old, "succeeded"), ("busy", old, "running"),
                                         ("queued", old, "queued"), ("current", new, "succeeded")]:
            job = Job(kind="label", state=job_state)
            session.add(job)
            session.flush()
            capture = Capture(session_id=lab.id, file_name=f"{name}.c3d", frames=1, rate=100.0,
                              blob_sha256=blob, job_id=job.id)
            session.add(capture)
            session.flush()
            session.add(LabellingResult(capture_id=capture.id, model_version_id=version.id,
                                        job_id=job.id, labelled_sha256=blob, report={}))
            captures[name] = capture.id
    schedule_id = add_schedule(db, marker_set_id, "0 2 * * *", action="relabel-with-production")
    with db.transaction() as session:
        made = schedules.run(session, schedule_id, utcnow(), None)
        relabelled = [session.get(Job, job_id).payload["capture_id"] for job_id in made.label_job_ids]
    assert relabelled == [captures["stale"]]
    with db.transaction() as session:  # the next tick, while that job is still queued
        assert schedules.run(session, schedule_id, utcnow() + timedelta(days=1), None).label_job_ids == []


def test_listing_runs_takes_the_same_queries_for_1_run_as_for_20(database_url, db):
    from fastapi.testclient import TestClient
    from sqlalchemy import event

    from service.app import create_app
    from service.auth.service import create_key
    from service.settings import Settings

    schedule_id = add_schedule(db, add_marker_set(db), "0 2 * * *")
    with db.transaction() as session:
        key = create_key(session, "reader", "reader")[1]
    app = create_app(Settings(database_url=database_url))
    statements = []
    event.listen(app.state.db.engine, "before_cursor_execute",
                 lambda *args: statements.append(args[2]))

    def queries_for_runs(count: int) -> int:
        with db.transaction() as session:
            for day in range(count - len(session.scalars(select(ScheduleRun)).all())):
                jobs = [enqueue(session, "label", {"capture_id": 0}) for _ in range(3)]
                session.add(ScheduleRun(schedule_id=schedule_id, fire_at=utcnow() - timedelta(days=day + 1),
                                        label_job_ids=[job.id for job in jobs]))
        statements.clear()
        with TestClient(app) as client:
            page = client.get(f"/api/v1/schedules/{schedule_id}/runs",
                              headers={"Authorization": f"Bearer {key}"})
        assert page.status_code == 200 and page.json()["total"] == count
        assert all(run["waiting"] == 3 for run in page.json()["items"])
        return len([s for s in statements if not s.lstrip().upper().startswith(("PRAGMA", "BEGIN"))])

    assert queries_for_runs(1) == queries_for_runs(20)
