"""One worker process: claims jobs one at a time, keeps their leases alive, records outcomes."""
from __future__ import annotations

import logging
import math
import os
import secrets
import socket
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

from sqlalchemy.exc import SQLAlchemyError

from autolabel.trial import TrialError
from service.db import Database, unavailable, utcnow
from service.jobs import workers
from service.jobs.queue import Lease, LeaseLost, Queue
from service.logs import job_context
from service.schedules import service as schedules
from service.settings import Settings
from worker.handlers import Handler, JobContext, JobError

log = logging.getLogger("autolabel.worker")

PROGRESS_INTERVAL = 0.5
"""Seconds between progress writes (each also checks the lease, so it notices a cancellation);
calls in between check whether the heartbeat found the lease lost."""
RECONNECT_MAX_SECONDS = 30.0
"""Longest wait between two tries while the database is unavailable (the wait doubles)."""

T = TypeVar("T")


class Released(Exception):
    """The worker is stopping: the job goes back to the queue unfinished."""


@dataclass
class _Running:
    lease: Lease
    lost: threading.Event = field(default_factory=threading.Event)


class Worker:
    """Runs jobs until `stop()`; a stop lets the current job finish or release it."""

    def __init__(self, settings: Settings, handlers: dict[str, Handler],
                 parent_pid: int | None = None):
        self.settings = settings
        self.handlers = handlers
        self.parent_pid = parent_pid
        self.db = Database.of(settings)
        self.queue = Queue(
            self.db,
            lease_seconds=settings.lease_seconds,
            retry_base_seconds=settings.retry_base_seconds,
            retry_max_seconds=settings.retry_max_seconds,
        )
        self.name = f"{socket.gethostname()}:{os.getpid()}:{secrets.token_hex(3)}"
        self._stopping = threading.Event()
        self._finished = threading.Event()
        self._running: _Running | None = None

    def stop(self) -> None:
        """Ask the worker to stop after (or, at its next progress point, instead of) its job."""
        self._stopping.set()

    def run(self) -> None:
        """Claim and run jobs until stopped; while the database is unavailable, try again
        with a doubling wait."""
        self._written(lambda: workers.register(self.db, self.name), within=math.inf)
        log.info("worker %s started", self.name)
        heartbeat = threading.Thread(target=self._heartbeat, name="heartbeat", daemon=True)
        heartbeat.start()
        next_chores, pause = 0.0, self.settings.poll_seconds
        try:
            while not self._stopping.is_set():
                if self.parent_pid is not None and os.getppid() != self.parent_pid:
                    log.warning("worker %s: pool process gone, stopping", self.name)
                    break
                try:
                    if time.monotonic() >= next_chores:
                        self._reap()
                        self._enqueue_due_schedules()
                        next_chores = time.monotonic() + self.settings.heartbeat_seconds
                    lease = self.queue.claim(self.name, list(self.handlers))
                    pause = self.settings.poll_seconds
                except SQLAlchemyError as error:
                    log.warning("worker %s: database error, next try in %.1fs: %s", self.name,
                                pause, getattr(error, "orig", None) or error)
                    self._stopping.wait(pause)
                    pause = min(2 * pause, RECONNECT_MAX_SECONDS)
                    continue
                if lease is None:
                    self._stopping.wait(self.settings.poll_seconds)
                else:
                    self._run(lease)
        finally:
            self._finished.set()
            heartbeat.join()
            try:
                workers.stopped(self.db, self.name)
            except SQLAlchemyError as error:
                log.warning("worker %s: could not record its stop: %s", self.name, error)
            self.db.dispose()
            log.info("worker %s stopped", self.name)

    def _reap(self) -> None:
        for job in self.queue.reap():
            log.warning("job %d %s: %s -> %s", job.id, job.kind, job.errors[-1]["error"], job.state)

    def _enqueue_due_schedules(self) -> None:
        with self.db.transaction() as session:
            for tick in schedules.enqueue_due(session, utcnow()):
                log.info("job %d schedule-tick: queued for schedule %d at %s", tick.id,
                         tick.payload["schedule_id"], tick.payload["fire_at"])

    def _run(self, lease: Lease) -> None:
        with job_context(lease.job_id, lease.kind):
            self._run_job(lease)

    def _run_job(self, lease: Lease) -> None:
        job = f"job {lease.job_id} {lease.kind}"
        log.info("%s: running, attempt %d of %d", job, lease.attempt, lease.max_attempts)
        self._running = running = _Running(lease)
        started = time.monotonic()
        context = JobContext(lease, self.db, self._progress(running), self.settings.capture_limits)
        try:
            try:
                result = self.handlers[lease.kind](context)
            except LeaseLost:
                raise
            except Released:
                self._written(lambda: self.queue.release(lease))
                log.info("%s: released (worker stopping)", job)
                return
            except (TrialError, JobError) as error:
                self._written(lambda: self.queue.fail(lease, str(error), permanent=True))
                log.warning("%s: failed, not retried: %s", job, error)
                return
            except Exception as error:
                if unavailable(error):  # not the job's fault: it goes back as it was
                    self._written(lambda: self.queue.release(lease))
                    log.warning("%s: released, the database is unavailable: %s", job, error)
                    return
                state = self._written(lambda: self.queue.fail(lease, f"{type(error).__name__}: {error}"))
                log.warning("%s: attempt %d: %s: %s -> %s", job, lease.attempt,
                            type(error).__name__, error, state)
                log.debug("%s", traceback.format_exc())
                return
            self._written(lambda: self.queue.complete(lease, result))
            log.info("%s: succeeded in %.2fs", job, time.monotonic() - started)
        except LeaseLost:
            log.warning("%s: lease lost (cancelled or expired); nothing written", job)
        except SQLAlchemyError as error:
            log.error("%s: outcome not recorded (%s); the job runs again once its lease expires",
                      job, getattr(error, "orig", None) or error)
        finally:
            self._running = None

    def _written(self, write: Callable[[], T], within: float | None = None) -> T:
        """`write()`, tried again with a doubling wait while the database is unavailable, for
        up to `within` seconds (default: one lease, after which the job is queued again anyway)."""
        within = self.settings.lease_seconds if within is None else within
        deadline = time.monotonic() + within
        pause = self.settings.poll_seconds
        while True:
            try:
                return write()
            except SQLAlchemyError as error:
                if not unavailable(error) or time.monotonic() + pause > deadline:
                    raise
                log.warning("worker %s: database unavailable, next try in %.1fs: %s", self.name,
                            pause, getattr(error, "orig", None) or error)
                time.sleep(pause)
                pause = min(2 * pause, RECONNECT_MAX_SECONDS)

    def _progress(self, running: _Running):
        last_write = time.monotonic()

        def report(fraction: float, message: str = "") -> None:
            nonlocal last_write
            if self._stopping.is_set():
                raise Released()
            if running.lost.is_set():
                raise LeaseLost(f"job {running.lease.job_id}: lease lost")
            if time.monotonic() - last_write >= PROGRESS_INTERVAL:
                last_write = time.monotonic()
                try:
                    self.queue.progress(running.lease, fraction, message)
                except SQLAlchemyError as error:
                    if not unavailable(error):
                        raise
                    log.warning("job %d: progress not recorded, the database is unavailable: %s",
                                running.lease.job_id, error)

        return report

    def _heartbeat(self) -> None:
        """Renew the current lease and record the worker as alive, until the worker ends."""
        while not self._finished.wait(self.settings.heartbeat_seconds):
            running = self._running
            try:
                if running is not None:
                    self.queue.heartbeat(running.lease)
                workers.beat(self.db, self.name, running.lease.job_id if running else None)
            except LeaseLost:
                running.lost.set()
            except SQLAlchemyError as error:
                log.warning("worker %s: heartbeat failed: %s", self.name, error.orig)
