"""One settings class for the service and the workers, read from `AUTOLABEL_*` variables."""
from __future__ import annotations

from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Configuration with safe defaults: an embedded SQLite file under `./data`."""

    model_config = SettingsConfigDict(env_prefix="AUTOLABEL_", extra="ignore")

    database_url: str = "sqlite:///./data/autolabel.db"
    """SQLAlchemy URL; production uses `postgresql+psycopg://user:pass@host/db`."""
    sqlite_busy_timeout_seconds: float = 30.0
    """How long SQLite waits for another writer before giving up."""

    host: str = "127.0.0.1"
    port: int = 8000
    max_upload_bytes: int = 512 * 1024 * 1024
    """Largest accepted upload (413 above it)."""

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
