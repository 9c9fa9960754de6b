"""The database down, stuck, locked or out of disk space, against a real server and workers:
a 503 problem with `Retry-After` in bounded time, a health check that says so, and workers that
wait it out without losing a job.

PostgreSQL is reached through a TCP relay of the test's own, which it pauses (bytes stop, the
connections stay open: a stuck server) or shuts (connections closed, port refused: a server
down). The machine's real PostgreSQL server is never paused. The full disk is a small tmpfs.
"""
from __future__ import annotations

import os
import select
import socket
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import make_url, select as query

from autolabel import read_trial
from service.auth.service import create_key
from service.db import Database, migrated_schema, upgrade
from service.jobs.models import Job
from service.jobs.queue import enqueue

FAST_FAILURE = {
    "AUTOLABEL_DATABASE_CONNECT_TIMEOUT_SECONDS": "2",
    "AUTOLABEL_DATABASE_POOL_TIMEOUT_SECONDS": "2",
    "AUTOLABEL_DATABASE_STATEMENT_TIMEOUT_SECONDS": "1",
    "AUTOLABEL_HEALTH_TIMEOUT_SECONDS": "1",
}
"""Short bounds, so that each outage is answered within seconds."""


class Relay:
    """A TCP relay from a port of 127.0.0.1 to `target`, which can be paused or shut."""

    def __init__(self, target: tuple[str, int]):
        self.target = target
        self.flowing = threading.Event()
        self.flowing.set()
        self.sockets: list[socket.socket] = []
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        threading.Thread(target=self._accept, args=(self.listener,), daemon=True).start()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return
            server = socket.create_connection(self.target)
            self.sockets += [client, server]
            threading.Thread(target=self._relay, args=(client, server), daemon=True).start()

    def _relay(self, a: socket.socket, b: socket.socket) -> None:
        other = {a: b, b: a}
        try:
            while True:
                if not self.flowing.is_set():
                    time.sleep(0.05)
                    continue
                ready, _, _ = select.select([a, b], [], [], 0.05)
                for end in ready:
                    data = end.recv(65536)
                    if not data:
                        return
                    other[end].sendall(data)
        except (OSError, ValueError):  # ValueError: select() on a socket `shut` just closed
            return
        finally:
            a.close()
            b.close()

    def pause(self) -> None:
        """A stuck server: nothing passes, connections stay open, new ones never finish."""
        self.flowing.clear()

    def resume(self) -> None:
        self.flowing.set()

    def shut(self) -> None:
        """A server down: every connection closed, the port refuses new ones."""
        for end in [self.listener, *self.sockets]:  # shutdown wakes a blocked accept()
            try:
                end.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            end.close()
        self.sockets = []

    def open(self) -> None:
        """The server back, on the same port."""
        self.listener = socket.create_server(("127.0.0.1", self.port))
        threading.Thread(target=self._accept, args=(self.listener,), daemon=True).start()


@pytest.fixture
def relayed_postgresql():
    """(direct URL, URL through a `Relay`, the relay) of a fresh schema on the test PostgreSQL."""
    base = os.environ.get("AUTOLABEL_TEST_POSTGRES_URL")
    if not base:
        pytest.skip("AUTOLABEL_TEST_POSTGRES_URL is not set (`make test` sets it)")
    with migrated_schema(base, "test") as url:
        parsed = make_url(url)
        relay = Relay((parsed.host, parsed.port or 5432))
        yield url, parsed.set(host="127.0.0.1", port=relay.port).render_as_string(
            hide_password=False), relay
        relay.shut()


def keys_for(url: str) -> dict[str, str]:
    db = Database(url)
    try:
        with db.transaction() as session:
            return {"admin": create_key(session, "test admin", "admin")[1]}
    finally:
        db.dispose()


def timed(call):
    started = time.monotonic()
    response = call()
    return response, time.monotonic() - started


def assert_unavailable(response: httpx.Response) -> None:
    assert response.status_code == 503, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["retry-after"] == "5"
    body = response.json()
    assert body["type"] == "urn:autolabel:problem:database-unavailable"
    assert "database is unavailable" in body["detail"]


def assert_unhealthy(response: httpx.Response, problem: str) -> None:
    assert response.status_code == 503, response.text
    assert response.headers["retry-after"] == "5"
    assert response.json()["status"] == "unavailable" and problem in response.json()["problem"]


def test_postgresql_stuck_or_down_answers_503_in_bounded_time(relayed_postgresql, start_api_server):
    direct, relayed, relay = relayed_postgresql
    key = keys_for(direct)["admin"]
    server = start_api_server(relayed, **FAST_FAILURE)
    api = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                       headers={"Authorization": f"Bearer {key}"})
    assert api.get("/marker-sets").status_code == 200

    relay.pause()
    health, seconds = timed(lambda: api.get("/health"))
    assert_unhealthy(health, "database")
    assert seconds < 15, f"health took {seconds:.1f}s with the server stuck"
    listing, seconds = timed(lambda: api.get("/marker-sets"))
    assert_unavailable(listing)
    assert seconds < 20, f"a request took {seconds:.1f}s with the server stuck"
    print(f"stuck: 503 after {seconds:.1f}s")
    relay.resume()
    assert api.get("/health").status_code == 200
    assert api.get("/marker-sets").status_code == 200

    relay.shut()
    health, seconds = timed(lambda: api.get("/health"))
    assert_unhealthy(health, "database")
    created, seconds = timed(lambda: api.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}))
    assert_unavailable(created)
    assert seconds < 10, f"a request took {seconds:.1f}s with the server down"
    relay.open()
    assert api.get("/health").status_code == 200
    assert api.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).status_code == 201
    api.close()


def test_workers_wait_out_a_stuck_and_a_down_postgresql_and_lose_no_job(relayed_postgresql, worker_pool,
                                                                      wait_for):
    direct, relayed, relay = relayed_postgresql
    db = Database(direct)
    with db.transaction() as session:
        long = enqueue(session, "sleep", {"seconds": 3, "steps": 30}).id
        quick = [enqueue(session, "noop").id for _ in range(5)]

    def states() -> dict[int, str]:
        with db.transaction() as session:
            return {job.id: job.state for job in session.scalars(query(Job))}

    pool = worker_pool(relayed, 1, **FAST_FAILURE)
    wait_for(lambda: states()[long] == "running", 90, what="the long job to start")
    relay.pause()
    time.sleep(4)
    relay.resume()
    time.sleep(1)
    relay.shut()
    with db.transaction() as session:  # queued while the workers cannot reach the database
        quick += [enqueue(session, "noop").id for _ in range(3)]
    time.sleep(4)
    relay.open()
    wait_for(lambda: all(state == "succeeded" for state in states().values()), 90,
             what=f"every job to succeed: {states()}")
    log = pool.log()
    assert "the database is unavailable" in log, "no progress write was hit by the outage"
    assert "database error, next try in" in log, "the claims did not back off"
    assert "exited with code" not in log, "a worker process died"
    assert pool.stop() == 0
    db.dispose()


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    url = f"sqlite:///{tmp_path / 'autolabel.db'}"
    upgrade(url)
    return url


def test_sqlite_locked_answers_503_and_never_holds_up_reads_or_bad_keys(sqlite_url, start_api_server):
    key = keys_for(sqlite_url)["admin"]
    server = start_api_server(sqlite_url, AUTOLABEL_SQLITE_BUSY_TIMEOUT_SECONDS="5",
                              AUTOLABEL_HEALTH_TIMEOUT_SECONDS="1")
    api = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                       headers={"Authorization": f"Bearer {key}"})
    stranger = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                            headers={"Authorization": "Bearer al_not-a-key"})
    holder = sqlite3.connect(make_url(sqlite_url).database, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    holder.execute("UPDATE alembic_version SET version_num = version_num")
    try:
        for call in (lambda: stranger.get("/marker-sets"),
                     lambda: stranger.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]})):
            refused, seconds = timed(call)
            assert refused.status_code == 401 and seconds < 4, (refused.text, seconds)
        listing, seconds = timed(lambda: api.get("/marker-sets"))
        assert listing.status_code == 200 and seconds < 4, (listing.text, seconds)
        health, seconds = timed(lambda: api.get("/health"))
        assert_unhealthy(health, "locked")
        assert seconds < 4, f"health took {seconds:.1f}s"
        created, seconds = timed(lambda: api.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}))
        assert_unavailable(created)
        assert 4 < seconds < 30, f"a write gave up after {seconds:.1f}s, not after the busy timeout"
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert api.get("/health").status_code == 200
    assert api.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).status_code == 201
    api.close()
    stranger.close()


@pytest.fixture
def small_disk(tmp_path):
    """A 24 MB tmpfs (root only, where `mount` works)."""
    where = tmp_path / "disk"
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(where)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=True)


def fill(path: Path) -> None:
    """Write to `path` until the disk is full."""
    with open(path, "wb") as file:
        try:
            while True:
                file.write(b"\0" * 65536)
                file.flush()
        except OSError:
            pass


def test_a_full_disk_makes_health_and_writes_answer_503(small_disk, start_api_server, data):
    url = f"sqlite:///{small_disk / 'autolabel.db'}"
    upgrade(url)
    key = keys_for(url)["admin"]
    server = start_api_server(url, AUTOLABEL_MIN_FREE_DISK_BYTES=str(4 << 20))
    api = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                       headers={"Authorization": f"Bearer {key}"})
    health = api.get("/health")
    assert health.status_code == 200 and health.json()["free_disk_bytes"] > 4 << 20
    trial = data / "hamner2013-running" / "subject01" / "Run_3.trc"
    labels = read_trial(trial).labels
    marker_set = api.post("/marker-sets", json={"name": "m", "labels": labels})
    assert marker_set.status_code == 201, marker_set.text

    fill(small_disk / "filler")
    assert_unhealthy(api.get("/health"), "disk")
    upload = api.post(f"/marker-sets/{marker_set.json()['id']}/trials",
                      files=[("files", (trial.name, trial.read_bytes(), "text/plain"))],
                      data={"subjects": ["subject01"]})
    assert_unavailable(upload)

    (small_disk / "filler").unlink()
    assert api.get("/health").status_code == 200
    api.close()


def add_labelled_capture(url: str, trial, frames: int) -> int:
    """A capture of `frames` frames (the trial repeated), labelled as if by a worker."""
    from dataclasses import replace

    import numpy as np

    from autolabel import trial_bytes
    from service.blobs import service as blobs
    from service.markersets.models import MarkerSet
    from service.registry import service as registry
    from service.sessions.models import Capture, CaptureSession, LabellingResult

    repeats = -(-frames // trial.n_frames)
    long = replace(trial, points=np.concatenate([trial.points] * repeats)[:frames])
    db = Database(url)
    try:
        with db.transaction() as session:
            marker_set = MarkerSet(name="long", labels=list(trial.labels))
            session.add(marker_set)
            session.flush()
            blob = blobs.store_bytes(session, trial_bytes(long, "c3d")).sha256
            version = registry.create_version(session, marker_set.id, artifact_sha256=blob,
                                              params={}, library_versions={}, dataset=[], metrics={})
            lab = CaptureSession(marker_set_id=marker_set.id, name="long")
            job = Job(kind="label", state="succeeded")
            session.add_all([lab, job])
            session.flush()
            capture = Capture(session_id=lab.id, file_name="long.c3d", frames=frames,
                              rate=trial.rate, blob_sha256=blob, job_id=job.id)
            session.add(capture)
            session.flush()
            session.add(LabellingResult(capture_id=capture.id, model_version_id=version.id,
                                        job_id=job.id, labelled_sha256=blob, report={}))
            return capture.id
    finally:
        db.dispose()


def test_concurrent_downloads_do_not_hold_up_health_on_sqlite(sqlite_url, start_api_server, data):
    """Five downloads of a long capture's trajectories at once; health is asked meanwhile. Reads
    take no write lock, so health waits for none of them (only for its share of the CPU)."""
    from concurrent.futures import ThreadPoolExecutor

    trial = read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc")
    capture_id = add_labelled_capture(sqlite_url, trial, 30_000)
    key = keys_for(sqlite_url)["admin"]
    server = start_api_server(sqlite_url)
    headers = {"Authorization": f"Bearer {key}"}

    def download(_) -> float:
        response, seconds = timed(lambda: httpx.get(
            f"{server.url}/api/v1/captures/{capture_id}/trajectories", headers=headers, timeout=300))
        assert response.status_code == 200 and response.json()["frames"] == 30_000
        return seconds

    with ThreadPoolExecutor(5) as downloads:
        running = downloads.map(download, range(5))
        health = []
        time.sleep(0.2)
        for _ in range(5):
            response, seconds = timed(lambda: httpx.get(f"{server.url}/api/v1/health", timeout=300))
            assert response.status_code == 200, response.text
            health.append(seconds)
        took = list(running)
    print(f"\n5 concurrent /trajectories of 30,000 frames: {', '.join(f'{s:.1f}' for s in took)} s; "
          f"/health meanwhile: {', '.join(f'{s:.2f}' for s in health)} s")
    assert max(health) < max(took), "health waited for the downloads"
