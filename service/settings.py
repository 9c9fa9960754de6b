"""One settings class for the service and the workers, read from `AUTOLABEL_*` variables."""
from __future__ import annotations

from pydantic_settings import BaseSettings, SettingsConfigDict

from service.db import Timeouts

from autolabel.trial import Limits


class Settings(BaseSettings):
    """Configuration with safe defaults: an embedded SQLite file under `./data`."""

    model_config = SettingsConfigDict(env_prefix="AUTOLABEL_", extra="ignore")

    database_url: str = "sqlite:///./data/autolabel.db"
    """SQLAlchemy URL; production uses `postgresql+psycopg://user:pass@host/db`."""
    sqlite_busy_timeout_seconds: float = Timeouts.lock
    """How long SQLite waits for another writer before giving up."""
    database_connect_timeout_seconds: float = Timeouts.connect
    """How long opening a PostgreSQL connection may take."""
    database_pool_timeout_seconds: float = Timeouts.pool
    """How long a request or job waits for a free pooled connection."""
    database_statement_timeout_seconds: float = Timeouts.statement
    """Longest PostgreSQL statement; a server that does not answer for a few seconds more
    counts as gone (its connection is closed)."""
    database_retry_after_seconds: int = 5
    """`Retry-After` of the 503 answered while the database is unavailable."""
    health_timeout_seconds: float = 2.0
    """How long the health check waits for the database (lock, connection, statement)."""
    min_free_disk_bytes: int = 256 * 1024 * 1024
    """Health answers 503 when the SQLite database's disk has less free space than this."""
    schedule_min_interval_seconds: float = 3600.0
    """Shortest interval between two fire times of a schedule (422 below it)."""

    host: str = "127.0.0.1"
    port: int = 8000
    max_upload_bytes: int = 512 * 1024 * 1024
    """Largest accepted upload (413 above it)."""
    capture_limits: Limits = Limits()
    """The largest capture accepted at upload (422 above it), as JSON: `'{"max_points": 2000}'`
    (the other limits keep `Limits`' defaults)."""

    worker_concurrency: int = 2
    """Worker processes started by `autolabel worker` without `--concurrency`."""
    lease_seconds: float = 60.0
    """A running job's lease; the worker renews it every sixth of this."""
    poll_seconds: float = 1.0
    """How often an idle worker looks for work."""
    retry_base_seconds: float = 10.0
    """Backoff before the second attempt; doubles with each further attempt (with jitter)."""
    retry_max_seconds: float = 3600.0
    shutdown_grace_seconds: float = 30.0
    """After SIGTERM, how long the pool waits for its workers before killing them."""
    worker_handler_modules: list[str] = []
    """Modules each worker process imports for job kinds beyond `worker.handlers` (they register
    theirs with `worker.handlers.handles`), as JSON: `'["tests.job_kinds"]'` in the tests."""

    log_level: str = "INFO"

    @property
    def heartbeat_seconds(self) -> float:
        """Interval of lease renewal and worker heartbeats."""
        return self.lease_seconds / 6
