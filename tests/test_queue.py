"""The queue's rules, driven directly through its API, on SQLite and PostgreSQL."""
from __future__ import annotations

import time
from datetime import timedelta

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from service.blobs import service as blobs
from service.blobs.models import Blob
from service.db import utcnow
from service.jobs.models import Job
from service.jobs.queue import Lease, LeaseLost, Queue, cancel, enqueue


def add(db, kind="noop", **options) -> int:
    with db.transaction() as session:
        return enqueue(session, kind, {"n": 1}, **options).id


def job(db, job_id) -> Job:
    with db.transaction() as session:
        return session.get(Job, job_id)


@pytest.fixture
def queue(db):
    return Queue(db, lease_seconds=30, retry_base_seconds=0.01, retry_max_seconds=0.02)


def test_claim_run_complete(db, queue):
    job_id = add(db)
    lease = queue.claim("w1", ["noop"])
    assert (lease.job_id, lease.kind, lease.payload, lease.attempt) == (job_id, "noop", {"n": 1}, 1)
    assert queue.claim("w2", ["noop"]) is None
    running = job(db, job_id)
    assert running.state == "running" and running.lease_owner == "w1"
    assert running.lease_expires_at > utcnow() + timedelta(seconds=25)
    queue.progress(lease, 0.5, "half")
    assert (job(db, job_id).progress, job(db, job_id).progress_message) == (0.5, "half")
    assert queue.complete(lease, lambda session: {"answer": 42}) == {"answer": 42}
    done = job(db, job_id)
    assert (done.state, done.result, done.progress, done.attempt) == ("succeeded", {"answer": 42}, 1.0, 1)
    assert done.created_at <= done.started_at <= done.finished_at


def test_claim_order_kinds_and_run_at(db, queue):
    late = add(db, priority=5)
    early = add(db, priority=-1)
    later = add(db, run_at=utcnow() + timedelta(hours=1))
    other = add(db, kind="other")
    assert job(db, later).state == "scheduled"
    assert queue.claim("w", ["noop"]).job_id == early
    assert queue.claim("w", ["noop"]).job_id == late
    assert queue.claim("w", ["noop"]) is None
    assert queue.claim("w", ["other"]).job_id == other


def test_a_dedupe_key_is_unique_among_active_jobs(db, queue):
    first = add(db, dedupe_key="schedule:1:2025-01-01T02:00")
    assert add(db, dedupe_key="schedule:1:2025-01-01T02:00") == first
    with pytest.raises(IntegrityError), db.transaction() as session:
        session.add(Job(kind="noop", dedupe_key="schedule:1:2025-01-01T02:00"))
    queue.complete(queue.claim("w", ["noop"]))
    second = add(db, dedupe_key="schedule:1:2025-01-01T02:00")
    assert second != first


def test_a_worker_that_lost_its_lease_cannot_write(db):
    queue = Queue(db, lease_seconds=0.2, retry_base_seconds=0.01, retry_max_seconds=0.01)
    job_id = add(db)
    stale = queue.claim("worker-a", ["noop"])
    time.sleep(0.3)
    assert [j.id for j in queue.reap()] == [job_id]
    time.sleep(0.02)
    fresh = queue.claim("worker-b", ["noop"])
    assert (fresh.job_id, fresh.attempt) == (job_id, 2)

    saved = []
    for write in (lambda: queue.complete(stale, lambda session: saved.append(1) or {"by": "a"}),
                  lambda: queue.progress(stale, 0.9),
                  lambda: queue.heartbeat(stale),
                  lambda: queue.fail(stale, "late error"),
                  lambda: queue.release(stale)):
        with pytest.raises(LeaseLost):
            write()
    assert not saved
    queue.complete(fresh, lambda session: {"by": "b"})
    with pytest.raises(LeaseLost):
        queue.complete(stale, lambda session: {"by": "a"})
    done = job(db, job_id)
    assert (done.state, done.attempt, done.result) == ("succeeded", 2, {"by": "b"})
    assert [(e["attempt"], e["worker"]) for e in done.errors] == [(1, "worker-a")]
    assert "expired" in done.errors[0]["error"]


def test_the_same_worker_cannot_write_for_an_older_attempt(db, queue):
    job_id = add(db)
    first = queue.claim("w", ["noop"])
    queue.fail(first, "boom")
    time.sleep(0.05)
    second = queue.claim("w", ["noop"])
    assert second.attempt == 2
    with pytest.raises(LeaseLost):
        queue.complete(Lease(job_id, "noop", {}, "w", 1, 3))
    queue.complete(second)


def test_failures_retry_with_backoff_then_fail_keeping_errors(db):
    queue = Queue(db, lease_seconds=30, retry_base_seconds=0.2, retry_max_seconds=10)
    job_id = add(db, max_attempts=3)
    for attempt in (1, 2):
        lease = queue.claim("w", ["noop"])
        assert lease.attempt == attempt
        before = utcnow()
        assert queue.fail(lease, f"error {attempt}") == "scheduled"
        waiting = job(db, job_id)
        delay = (waiting.run_at - before).total_seconds()
        assert 0.1 * 2 ** (attempt - 1) - 0.01 <= delay <= 0.2 * 2 ** (attempt - 1) + 0.05
        assert queue.claim("w", ["noop"]) is None, "claimed before its backoff ended"
        time.sleep(delay + 0.05)
    assert queue.fail(queue.claim("w", ["noop"]), "error 3") == "failed"
    failed = job(db, job_id)
    assert (failed.state, failed.attempt) == ("failed", 3)
    assert [e["error"] for e in failed.errors] == ["error 1", "error 2", "error 3"]
    assert failed.finished_at is not None


def test_backoff_is_exponential_with_jitter_and_capped():
    queue = Queue(None, retry_base_seconds=10, retry_max_seconds=60)
    delays = [queue.backoff(1) for _ in range(200)]
    assert 5 <= min(delays) < max(delays) <= 10
    assert all(10 <= queue.backoff(2) <= 20 for _ in range(50))
    assert all(30 <= queue.backoff(9) <= 60 for _ in range(50))


def test_a_permanent_failure_does_not_retry(db, queue):
    job_id = add(db, max_attempts=5)
    assert queue.fail(queue.claim("w", ["noop"]), "bad.c3d: not a C3D file", permanent=True) == "failed"
    failed = job(db, job_id)
    assert (failed.state, failed.attempt, failed.errors[0]["error"]) == ("failed", 1, "bad.c3d: not a C3D file")


def test_the_reaper_fails_a_job_out_of_attempts(db):
    queue = Queue(db, lease_seconds=0.1, retry_base_seconds=0.01, retry_max_seconds=0.01)
    job_id = add(db, max_attempts=2)
    for _ in range(2):
        assert queue.claim("w", ["noop"]) is not None
        time.sleep(0.15)
        queue.reap()
        time.sleep(0.02)
    failed = job(db, job_id)
    assert (failed.state, failed.attempt, len(failed.errors)) == ("failed", 2, 2)
    assert queue.claim("w", ["noop"]) is None


def test_a_cancelled_job_never_starts_and_a_running_one_loses_its_lease(db, queue):
    waiting, running = add(db, priority=1), add(db)
    lease = queue.claim("w", ["noop"])
    assert lease.job_id == running
    with db.transaction() as session:
        assert cancel(session, session.get(Job, waiting))
        assert cancel(session, session.get(Job, running))
    assert queue.claim("w", ["noop"]) is None
    with pytest.raises(LeaseLost):
        queue.progress(lease, 0.5)
    with pytest.raises(LeaseLost):
        queue.complete(lease)
    assert job(db, running).state == job(db, waiting).state == "cancelled"
    with db.transaction() as session:
        assert not cancel(session, session.get(Job, running))


def test_a_released_job_runs_again_without_losing_an_attempt(db, queue):
    job_id = add(db)
    queue.release(queue.claim("w1", ["noop"]))
    assert job(db, job_id).state == "queued"
    lease = queue.claim("w2", ["noop"])
    assert (lease.job_id, lease.attempt) == (job_id, 1)


def test_a_job_and_its_upload_commit_together(db):
    with pytest.raises(RuntimeError), db.transaction() as session:
        blob = blobs.store_bytes(session, b"capture bytes")
        enqueue(session, "label", {"sha256": blob.sha256})
        raise RuntimeError("request failed after the upload")
    with db.transaction() as session:
        assert session.scalar(select(func.count()).select_from(Job)) == 0
        assert session.scalar(select(func.count()).select_from(Blob)) == 0


def test_a_cancelled_running_job_stops_at_its_next_progress_step(database_url, db, worker_pool,
                                                                wait_for):
    """A 100 s job reporting progress every 0.1 s stops within about a second of its cancel,
    long before its worker's next heartbeat (every 10 s with a 60 s lease) would notice."""
    pool = worker_pool(database_url, 1, AUTOLABEL_LEASE_SECONDS="60")
    with db.transaction() as session:
        job_id = enqueue(session, "sleep", {"seconds": 100, "steps": 1000}).id
    wait_for(lambda: job(db, job_id).progress > 0, 90, what="the job to make progress")
    with db.transaction() as session:
        assert cancel(session, session.get(Job, job_id))
    cancelled = time.monotonic()
    wait_for(lambda: f"job {job_id} sleep: lease lost" in pool.log(), 30, interval=0.05,
             what="the worker to drop the cancelled job")
    stopped = time.monotonic() - cancelled
    print(f"\ncancelled job stopped after {stopped:.2f}s")
    assert stopped < 5
    assert job(db, job_id).state == "cancelled"
    assert pool.stop() == 0
