"""Queue benchmark: no-op jobs per second on SQLite and PostgreSQL with 1 and 4 workers, and the
time for 1,000 label jobs of 1,000-frame captures with 2 workers (target: 10 minutes, 2 cores).

Run with `python -m bench.queue` (`make bench` runs every benchmark); `--label-jobs 0` skips the
label run. Real `autolabel worker` pools on a fresh database each: a SQLite file in a temporary
folder, or a new schema on AUTOLABEL_TEST_POSTGRES_URL (default: the local server).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path

import numpy as np
from sqlalchemy import func, select

from service.db import Database, migrated_schema, upgrade
from service.jobs import workers
from service.jobs.models import Job
from service.jobs.queue import enqueue

POSTGRES = os.environ.get("AUTOLABEL_TEST_POSTGRES_URL",
                          "postgresql+psycopg://postgres@127.0.0.1:5432/test")
RUNNING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hamner2013-running"


@contextmanager
def fresh_database(kind: str, folder: Path) -> Iterator[str]:
    """The URL of a new, migrated database of `kind` ("sqlite" or "postgresql")."""
    if kind == "sqlite":
        url = f"sqlite:///{folder / f'bench-{uuid.uuid4().hex[:8]}.db'}"
        upgrade(url)
        yield url
        return
    with migrated_schema(POSTGRES, "bench") as url:
        yield url


@contextmanager
def worker_pool(db: Database, concurrency: int, log: Path) -> Iterator[None]:
    """A running `autolabel worker --concurrency N` on `db`, all of its workers live."""
    env = {**os.environ, "AUTOLABEL_DATABASE_URL": db.url, "AUTOLABEL_POLL_SECONDS": "0.05",
           "AUTOLABEL_WORKER_HANDLER_MODULES": '["tests.job_kinds"]'}  # the `noop` kind
    with open(log, "ab") as output:
        process = subprocess.Popen(
            [sys.executable, "-m", "console", "worker", "--concurrency", str(concurrency)],
            env=env, stdout=output, stderr=subprocess.STDOUT,
        )
        try:
            while live_workers(db) < concurrency:
                if process.poll() is not None:
                    raise RuntimeError(f"the worker pool exited; see {log}")
                time.sleep(0.2)
            yield
        finally:
            process.send_signal(signal.SIGTERM)
            process.wait(60)


def live_workers(db: Database) -> int:
    with db.transaction() as session:
        return workers.count_recent(session, timedelta(seconds=10))


def run_jobs(db: Database, kind: str, payloads: list[dict]) -> float:
    """Enqueue the jobs at once and wait for all of them; seconds from first start to last end."""
    with db.transaction() as session:
        for payload in payloads:
            enqueue(session, kind, payload)
    while True:
        with db.transaction() as session:
            states = dict(session.execute(select(Job.state, func.count()).group_by(Job.state)).all())
            if states.get("failed"):
                raise RuntimeError(f"{states['failed']} {kind} jobs failed")
            if states.get("succeeded") == len(payloads):
                first, last = session.execute(select(func.min(Job.started_at),
                                                     func.max(Job.finished_at))).one()
                return (last - first).total_seconds()
        time.sleep(0.2)


def noop_rates(folder: Path, jobs: int) -> list[tuple[str, int, float]]:
    """(database, workers, jobs per second) for no-op jobs."""
    rows = []
    for kind in ("sqlite", "postgresql"):
        for concurrency in (1, 4):
            with fresh_database(kind, folder) as url:
                db = Database(url)
                with worker_pool(db, concurrency, folder / "workers.log"):
                    seconds = run_jobs(db, "noop", [{}] * jobs)
                db.dispose()
            rows.append((kind, concurrency, jobs / seconds))
            print(f"  {kind:<10} {concurrency} workers: {jobs / seconds:8.0f} jobs/s", flush=True)
    return rows


def label_time(folder: Path, kind: str, jobs: int, frames: int = 1000) -> float:
    """Seconds for `jobs` label jobs of `frames`-frame captures (each a distinct file), 2 workers."""
    from autolabel import Labeller, Trial, read_trial, trial_bytes
    from autolabel.simulate import simulate_capture
    from service.blobs import service as blobs
    from service.markersets.models import MarkerSet
    from service.registry import service as registry
    from service.sessions.models import Capture, CaptureSession

    train = [read_trial(RUNNING / subject / "Run_3.trc") for subject in ("subject01", "subject02")]
    runs = [read_trial(RUNNING / "subject08" / f"Run_{n}.trc") for n in (3, 4)]
    markers = [m for m in train[0].labels if all(m in t.labels for t in train + runs)]
    model = Labeller(markers=markers, vertical=1, epochs=10).fit(train)
    points = np.concatenate([simulate_capture(t, markers, seed=i)[0].points
                             for i, t in enumerate(runs)])[:frames]
    artifact = tempfile.SpooledTemporaryFile()
    model.save(artifact)
    rng = np.random.default_rng(0)
    with fresh_database(kind, folder) as url:
        db = Database(url)
        with db.transaction() as session:
            marker_set = MarkerSet(name="running", labels=markers, vertical_axis="y")
            session.add(marker_set)
            session.flush()
            registry.create_version(
                session, marker_set.id, artifact_sha256=blobs.store(session, artifact).sha256,
                params=model.get_params(), library_versions=model.versions_, dataset=[],
                metrics=model.metrics_)
            lab = CaptureSession(marker_set_id=marker_set.id, name="benchmark")
            session.add(lab)
            session.flush()
            capture_ids = []
            for i in range(jobs):
                noisy = points + rng.normal(0.0, 0.05, points.shape)  # distinct files, same work
                capture = Trial([f"P{j}" for j in range(points.shape[1])], noisy, 100.0,
                                name=f"capture{i}.c3d")
                row = Capture(session_id=lab.id, file_name=capture.name, frames=frames, rate=100.0,
                              blob_sha256=blobs.store_bytes(session, trial_bytes(capture, "c3d")).sha256)
                session.add(row)
                session.flush()
                capture_ids.append(row.id)
        with worker_pool(db, 2, folder / "workers.log"):
            seconds = run_jobs(db, "label", [{"capture_id": i} for i in capture_ids])
        db.dispose()
    return seconds


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.queue", description=__doc__.split("\n")[0])
    parser.add_argument("--noop-jobs", type=int, default=2000)
    parser.add_argument("--label-jobs", type=int, default=1000)
    parser.add_argument("--label-database", choices=("sqlite", "postgresql"), default="sqlite")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        print(f"no-op jobs ({args.noop_jobs} per run):")
        rows = noop_rates(Path(folder), args.noop_jobs)
        if args.label_jobs:
            print(f"{args.label_jobs} label jobs, 1,000-frame captures, 2 workers, {args.label_database}:",
                  flush=True)
            seconds = label_time(Path(folder), args.label_database, args.label_jobs)
    print()
    print(f"{'measure':<52} {'value':>10} {'target':>10}")
    for kind, concurrency, rate in rows:
        print(f"{f'no-op jobs/s, {kind}, {concurrency} worker(s)':<52} {rate:>10,.0f}")
    if args.label_jobs:
        print(f"{f'{args.label_jobs} label jobs, 2 workers, {args.label_database} (s)':<52} "
              f"{seconds:>10,.0f} {'<= 600':>10}")


if __name__ == "__main__":
    main()
