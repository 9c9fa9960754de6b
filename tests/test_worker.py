"""Real `autolabel worker` pools on SQLite and PostgreSQL: exactly once, kill -9, crashes, SIGTERM.

The pools run the test job kinds of tests/job_kinds.py (see `FAST_QUEUE` in conftest.py)."""
from __future__ import annotations

import os
import signal
from collections import Counter
from datetime import timedelta

import pytest
from sqlalchemy import func, select

from service.jobs import workers
from service.jobs.models import Job, Worker
from service.jobs.queue import Lease, LeaseLost, Queue, cancel, enqueue


def add(db, kind, payload=None, **options) -> int:
    with db.transaction() as session:
        return enqueue(session, kind, payload, **options).id


def get(db, job_id) -> Job:
    with db.transaction() as session:
        return session.get(Job, job_id)


def live_workers(db) -> int:
    with db.transaction() as session:
        return workers.count_recent(session, timedelta(seconds=10))


def pid_of(owner: str) -> int:
    return int(owner.rsplit(":", 2)[1])


def test_4_workers_run_500_jobs_each_exactly_once(database_url, db, worker_pool, wait_for, tmp_path):
    trace = tmp_path / "trace.txt"
    pool = worker_pool(database_url, 4)
    wait_for(lambda: live_workers(db) == 4, 90, what="4 live workers")
    with db.transaction() as session:
        ids = {enqueue(session, "noop", {"trace": str(trace)}).id for _ in range(500)}

    def succeeded() -> bool:
        with db.transaction() as session:
            query = select(func.count()).where(Job.state == "succeeded")
            return session.scalar(query) == 500

    wait_for(succeeded, 120, interval=0.5, what="500 jobs to succeed")
    runs = [line.split() for line in trace.read_text().splitlines()]
    assert Counter(int(job_id) for job_id, _, _ in runs) == Counter(ids), "a job ran twice or never"
    assert {attempt for _, attempt, _ in runs} == {"1"}
    assert len({owner for _, _, owner in runs}) >= 2, "the jobs were not shared between workers"
    with db.transaction() as session:
        assert set(session.scalars(select(Job.attempt))) == {1}
    assert pool.stop() == 0
    some = min(ids)
    assert f"job {some} noop: running, attempt 1 of 3" in pool.log()
    assert f"job {some} noop: succeeded" in pool.log()


def test_kill_9_of_a_worker_holding_a_job(database_url, db, worker_pool, wait_for):
    worker_pool(database_url, 2)
    job_id = add(db, "sleep", {"seconds": 2, "steps": 20})
    first = wait_for(lambda: get(db, job_id).lease_owner, 90, what="the job to start")
    os.kill(pid_of(first), signal.SIGKILL)

    done = wait_for(lambda: (j := get(db, job_id)).state == "succeeded" and j, 60,
                    what="another worker to complete the job")
    assert done.attempt == 2
    assert done.result["worker"] != first
    assert [(e["attempt"], e["worker"]) for e in done.errors] == [(1, first)]
    assert "expired" in done.errors[0]["error"]

    stale = Lease(job_id, "sleep", done.payload, first, 1, done.max_attempts)
    with pytest.raises(LeaseLost):
        Queue(db).complete(stale, lambda session: {"worker": first})
    assert get(db, job_id).result == done.result


def test_crashing_and_failing_jobs(database_url, db, worker_pool, wait_for):
    pool = worker_pool(database_url, 2)
    crash = add(db, "crash", max_attempts=3)
    bad_input = add(db, "fail", {"bad_input": True, "message": "x.c3d: not a C3D file"})
    transient = add(db, "fail", {"message": "database hiccup"}, max_attempts=2)

    def finished(job_id) -> Job | None:
        job = get(db, job_id)
        return job if job.state == "failed" else None

    crashed = wait_for(lambda: finished(crash), 120, what="the crashing job to fail")
    assert crashed.attempt == 3
    assert [e["attempt"] for e in crashed.errors] == [1, 2, 3]
    assert all("expired" in e["error"] for e in crashed.errors)
    assert len({e["worker"] for e in crashed.errors}) == 3, "each attempt killed another process"

    bad = wait_for(lambda: finished(bad_input), 30, what="the bad-input job to fail")
    assert (bad.attempt, [e["error"] for e in bad.errors]) == (1, ["x.c3d: not a C3D file"])
    retried = wait_for(lambda: finished(transient), 30, what="the transient job to fail")
    assert [e["error"] for e in retried.errors] == ["RuntimeError: database hiccup"] * 2
    assert pool.stop() == 0
    assert pool.log().count("exited with code 70") == 3


def test_cancel_and_graceful_shutdown(database_url, db, worker_pool, wait_for):
    pool = worker_pool(database_url, 1)
    long = {"seconds": 60, "steps": 600}
    cancelled = add(db, "sleep", long)
    wait_for(lambda: get(db, cancelled).progress > 0, 90, what="the job to make progress")
    with db.transaction() as session:
        assert cancel(session, session.get(Job, cancelled))
    wait_for(lambda: f"job {cancelled} sleep: lease lost" in pool.log(), 10,
             what="the worker to drop the cancelled job")

    released = add(db, "sleep", long)
    wait_for(lambda: get(db, released).progress > 0, 30, what="the next job to make progress")
    assert pool.stop(timeout=15) == 0
    job = get(db, released)
    assert (job.state, job.attempt, job.lease_owner) == ("queued", 0, None)
    assert get(db, cancelled).state == "cancelled"
    assert f"job {released} sleep: released" in pool.log()
    with db.transaction() as session:
        assert all(w.stopped_at is not None for w in session.scalars(select(Worker)))
    assert live_workers(db) == 0


def test_production_workers_claim_no_test_kinds(database_url, db, worker_pool, wait_for):
    pool = worker_pool(database_url, 1, AUTOLABEL_WORKER_HANDLER_MODULES="[]")
    test_job = add(db, "noop")
    label_job = add(db, "label", {"capture_id": 1})  # no such capture: it fails at once
    wait_for(lambda: get(db, label_job).state == "failed", 90, what="the label job to fail")
    assert get(db, test_job).state == "queued", "a worker without the test kinds claimed a noop job"
    assert pool.stop() == 0
