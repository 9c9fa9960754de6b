"""Shared test settings: where the real data lie (../shared/data from the project root)."""
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data() -> Path:
    """The real-data folder; the test is skipped when it is absent."""
    if not DATA.is_dir():
        pytest.skip(f"real data folder {DATA} is absent")
    return DATA


# ---------------------------------------------------------------- databases and worker pools
import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402


FAST_QUEUE = {
    "AUTOLABEL_LEASE_SECONDS": "2",
    "AUTOLABEL_POLL_SECONDS": "0.05",
    "AUTOLABEL_RETRY_BASE_SECONDS": "0.1",
    "AUTOLABEL_SHUTDOWN_GRACE_SECONDS": "10",
    "AUTOLABEL_WORKER_HANDLER_MODULES": '["tests.job_kinds"]',
}
"""Settings for worker processes in tests: short leases so that lost workers are noticed fast,
and the test job kinds (`noop`, `sleep`, `crash`, `fail` of tests/job_kinds.py) besides the
production ones."""


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    """The URL of a freshly migrated, empty database: a SQLite file, or on the PostgreSQL of
    AUTOLABEL_TEST_POSTGRES_URL a new schema, dropped afterwards."""
    from service.db import migrated_schema, upgrade

    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'autolabel.db'}"
        upgrade(url)
        yield url
        return
    base = os.environ.get("AUTOLABEL_TEST_POSTGRES_URL")
    if not base:
        pytest.skip("AUTOLABEL_TEST_POSTGRES_URL is not set (`make test` sets it)")
    with migrated_schema(base, "test") as url:
        yield url


@pytest.fixture
def db(database_url):
    """A `service.db.Database` on the fresh test database."""
    from service.db import Database

    database = Database(database_url)
    yield database
    database.dispose()


class WorkerPool:
    """A real `autolabel worker` process tree, logging to a file."""

    def __init__(self, database_url: str, concurrency: int, log_path, **settings: str):
        env = {**os.environ, **FAST_QUEUE, **settings, "AUTOLABEL_DATABASE_URL": database_url}
        self.log_path = log_path
        self._log = open(log_path, "ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "console", "worker", "--concurrency", str(concurrency)],
            env=env, stdout=self._log, stderr=subprocess.STDOUT,
        )

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 30) -> int:
        """SIGTERM the pool and wait for it; returns its exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode


@pytest.fixture
def worker_pool(tmp_path):
    """Start real worker pools with `worker_pool(database_url, concurrency, **env)`;
    each is stopped (SIGTERM) at the end of the test."""
    pools: list[WorkerPool] = []

    def start(database_url: str, concurrency: int = 2, **settings: str) -> WorkerPool:
        pool = WorkerPool(database_url, concurrency, tmp_path / f"workers-{len(pools)}.log",
                          **settings)
        pools.append(pool)
        return pool

    yield start
    for pool in pools:
        pool.stop()


def _wait_for(condition, timeout: float = 60, interval: float = 0.1, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(interval)
    pytest.fail(f"timed out after {timeout}s waiting for {what}")


@pytest.fixture
def wait_for():
    """`wait_for(condition, timeout, what=...)` polls `condition()` until it returns something
    truthy and returns that; the test fails on timeout."""
    return _wait_for


class ApiServer:
    """A real `autolabel serve` (uvicorn) on a free port of 127.0.0.1."""

    def __init__(self, database_url: str, log_path, **settings: str):
        import socket

        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        self.url = f"http://127.0.0.1:{port}"
        self.log_path = log_path
        self._log = open(log_path, "ab")
        env = {**os.environ, **settings, "AUTOLABEL_DATABASE_URL": database_url}
        self.process = subprocess.Popen(
            [sys.executable, "-m", "console", "serve", "--port", str(port)],
            env=env, stdout=self._log, stderr=subprocess.STDOUT,
        )

    def wait_until_up(self, timeout: float = 60) -> None:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                pytest.fail(f"autolabel serve exited:\n{self.log_path.read_text()}")
            try:
                if httpx.get(f"{self.url}/api/v1/health", timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        pytest.fail(f"autolabel serve did not answer within {timeout}s")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


@pytest.fixture
def start_api_server(tmp_path):
    """Start real API servers with `start_api_server(database_url, **env)`; each is stopped
    at the end of the test."""
    servers: list[ApiServer] = []

    def start(database_url: str, **settings: str) -> ApiServer:
        servers.append(ApiServer(database_url, tmp_path / f"serve-{len(servers)}.log", **settings))
        servers[-1].wait_until_up()
        return servers[-1]

    yield start
    for server in servers:
        server.stop()


@pytest.fixture
def api_server(database_url, start_api_server):
    """A running API server on the fresh test database."""
    return start_api_server(database_url)


@pytest.fixture
def api_keys(db) -> dict[str, str]:
    """A live API key secret per role: {"admin": ..., "operator": ..., "reader": ...}."""
    from service.auth.service import create_key

    with db.transaction() as session:
        return {role: create_key(session, f"test {role}", role)[1]
                for role in ("admin", "operator", "reader")}


@pytest.fixture
def api(api_server, api_keys):
    """`api(role)` is an httpx client of the running server with that role's key
    (`api(None)`: without a key)."""
    import httpx

    clients = []

    def client(role: str | None = "admin") -> httpx.Client:
        headers = {"Authorization": f"Bearer {api_keys[role]}"} if role else {}
        clients.append(httpx.Client(base_url=f"{api_server.url}/api/v1", headers=headers,
                                    timeout=60))
        return clients[-1]

    yield client
    for c in clients:
        c.close()
