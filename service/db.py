"""Database plumbing: the declarative base, engines for SQLite and PostgreSQL, and migrations."""
from __future__ import annotations

import functools
import math
import re
import uuid
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import (JSON, CheckConstraint, DateTime, Engine, MetaData, create_engine, event, inspect, make_url,
                        text)
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from sqlalchemy.sql.elements import TextClause
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker
from sqlalchemy.types import TypeDecorator

if TYPE_CHECKING:
    from service.settings import Settings

MIGRATIONS = Path(__file__).resolve().parent.parent / "migrations"

NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    """The current time, timezone-aware in UTC (the only kind of time stored)."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator):
    """A timestamp stored in UTC and always read back timezone-aware, on SQLite too."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime; use an aware one (service.db.utcnow)")
        value = value.astimezone(UTC)
        return value if dialect.name == "postgresql" else value.replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class JSONType(TypeDecorator):
    """JSON, stored as JSONB on PostgreSQL. Its dialect is imported only where one is used: on
    SQLite, the command line spares the 0.07 s it takes (`autolabel keys list`)."""

    impl = JSON
    cache_ok = True
    should_evaluate_none = True  # as JSON's: None is stored as JSON null

    def load_dialect_impl(self, dialect: Any) -> Any:
        if dialect.name == "postgresql":
            from sqlalchemy.dialects.postgresql import JSONB

            return dialect.type_descriptor(JSONB())
        return dialect.type_descriptor(JSON())


def is_one_of(column: str, values: tuple[str, ...]) -> TextClause:
    """The SQL condition `column IN (values)`, for constraints and partial indexes."""
    allowed = ", ".join(f"'{value}'" for value in values)
    return text(f"{column} IN ({allowed})")


def one_of(column: str, values: tuple[str, ...]) -> CheckConstraint:
    """A check constraint named after `column` that allows only `values`."""
    return CheckConstraint(is_one_of(column, values), name=column)


class Base(DeclarativeBase):
    """Base of all tables; constraint names follow `NAMING_CONVENTION`."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {datetime: UTCDateTime, dict[str, Any]: JSONType, list[Any]: JSONType}


def load_models() -> MetaData:
    """Import every table module so that `Base.metadata` is complete; return it."""
    from service.auth import models as _auth  # noqa: F401
    from service.blobs import models as _blobs  # noqa: F401
    from service.jobs import models as _jobs  # noqa: F401
    from service.markersets import models as _markersets  # noqa: F401
    from service.registry import models as _registry  # noqa: F401
    from service.revisions import models as _revisions  # noqa: F401
    from service.schedules import models as _schedules  # noqa: F401
    from service.sessions import models as _sessions  # noqa: F401
    from service.trials import models as _trials  # noqa: F401

    return Base.metadata


@dataclass(frozen=True)
class Timeouts:
    """How long, in seconds, the database may keep a caller waiting before an error.

    `lock`: SQLite's wait for another writer. `connect`: opening a PostgreSQL connection.
    `pool`: waiting for a free pooled connection. `statement`: one PostgreSQL statement (server
    side); a server that has not answered `REPLY_MARGIN` seconds later is taken for gone and its
    connection closed. None leaves statements unbounded (migrations).
    """

    lock: float = 30.0
    connect: float = 5.0
    pool: float = 10.0
    statement: float | None = 30.0

    @classmethod
    def of(cls, settings: Settings) -> Timeouts:
        """The timeouts the settings give."""
        return cls(lock=settings.sqlite_busy_timeout_seconds,
                   connect=settings.database_connect_timeout_seconds,
                   pool=settings.database_pool_timeout_seconds,
                   statement=settings.database_statement_timeout_seconds)


REPLY_MARGIN = 2.0
"""Seconds past the statement timeout after which a silent PostgreSQL server counts as gone."""

SQLITE_UNAVAILABLE = {5, 6, 7, 10, 13, 14}
"""SQLite result codes that mean the database cannot serve now, not a bug: BUSY, LOCKED, NOMEM,
IOERR, FULL, CANTOPEN."""


def unavailable(error: BaseException) -> bool:
    """Whether `error` means the database is down, stuck, locked or full (worth a retry later),
    rather than a bug: no pooled connection in time, or an operational error of the server
    (SQLite: one of `SQLITE_UNAVAILABLE`)."""
    if isinstance(error, PoolTimeout):
        return True
    if not isinstance(error, OperationalError):
        return False
    code = getattr(error.orig, "sqlite_errorcode", None)
    return code is None or code & 0xFF in SQLITE_UNAVAILABLE


@functools.cache
def _bounded_connection() -> type:
    """psycopg's connection class, made to give up on a server that does not answer in time:
    the connection is closed, so that the pool drops it, and `OperationalError` raised.
    (Imported here, so that SQLite processes never import psycopg.)"""
    import psycopg

    class BoundedConnection(psycopg.Connection):
        reply_timeout: float | None = None

        def wait(self, gen, *args, timeout=None, **kwargs):
            try:
                return super().wait(gen, *args, timeout=timeout or self.reply_timeout, **kwargs)
            except psycopg.errors._WaitTimeout:  # psycopg's own, raised only for `timeout`
                self.pgconn.finish()
                raise psycopg.OperationalError(
                    f"the database server did not answer within {self.reply_timeout:g} s") from None

    return BoundedConnection


def _postgresql_connect(timeouts: Timeouts):
    def connect(_dialect: Any, _record: Any, cargs: tuple, cparams: dict[str, Any]):
        cparams["connect_timeout"] = max(2, math.ceil(timeouts.connect))  # libpq's minimum
        if timeouts.statement is not None:
            limit = f"-c statement_timeout={round(timeouts.statement * 1000)}"
            cparams["options"] = f"{cparams.get('options', '')} {limit}".strip()
        connection = _bounded_connection().connect(*cargs, **cparams)
        if timeouts.statement is not None:
            connection.reply_timeout = timeouts.statement + REPLY_MARGIN
        return connection

    return connect


def _sqlite_connect(dbapi_connection: Any, _record: Any) -> None:
    # Let SQLAlchemy emit BEGIN itself (see _sqlite_begin) instead of pysqlite's implicit one.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    for pragma in ("journal_mode=WAL", "foreign_keys=ON", "synchronous=NORMAL"):
        cursor.execute(f"PRAGMA {pragma}")
    cursor.close()


def _sqlite_begin(connection: Any) -> None:
    # A write transaction takes the write lock at BEGIN: transactions queue on the busy timeout
    # instead of failing when a reader later wants to write, and a claim sees no other claim
    # half-done. A read transaction takes no lock (WAL: it reads a snapshot) and may not write.
    read_only = connection.get_execution_options().get("read_only", False)
    connection.exec_driver_sql(f"PRAGMA query_only = {int(read_only)}")
    connection.exec_driver_sql("BEGIN" if read_only else "BEGIN IMMEDIATE")


def create_db_engine(url: str, timeouts: Timeouts = Timeouts(statement=None)) -> Engine:
    """An engine for `url` whose waits are bounded by `timeouts`. SQLite gets WAL, foreign keys,
    the busy timeout and BEGIN IMMEDIATE for writes (BEGIN for reads, see `Database.read`)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        engine = create_engine(parsed, pool_pre_ping=True, pool_timeout=timeouts.pool)
        event.listen(engine, "do_connect", _postgresql_connect(timeouts))
        return engine
    if parsed.database and parsed.database != ":memory:":
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(parsed, connect_args={"timeout": timeouts.lock}, pool_timeout=timeouts.pool)
    event.listen(engine, "connect", _sqlite_connect)
    event.listen(engine, "begin", _sqlite_begin)
    return engine


def with_search_path(url: str, schema: str) -> str:
    """The PostgreSQL `url`, with `schema` first on the search path: its tables live there."""
    options = {"options": f"-csearch_path={schema}"}
    return make_url(url).update_query_dict(options).render_as_string(hide_password=False)


class Database:
    """An engine and its session factories: for transactions that write, and for reads."""

    def __init__(self, url: str, timeouts: Timeouts = Timeouts()):
        self.url = url
        self.engine = create_db_engine(url, timeouts)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self.readers = sessionmaker(self.engine.execution_options(read_only=True),
                                    expire_on_commit=False)

    @classmethod
    def of(cls, settings: Settings) -> Database:
        """The database of the settings, with their timeouts."""
        return cls(settings.database_url, Timeouts.of(settings))

    def transaction(self) -> AbstractContextManager[Session]:
        """A session in a transaction that commits on exit, or rolls back on an exception."""
        return self.sessions.begin()

    def read(self) -> AbstractContextManager[Session]:
        """A session in a transaction that only reads: on SQLite it takes no lock, so reads
        never wait for writers or for each other (a write in it fails)."""
        return self.readers.begin()

    def dispose(self) -> None:
        """Close all pooled connections."""
        self.engine.dispose()


def alembic_config(url: str):
    """The Alembic configuration for our migrations, pointed at `url`."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["database_url"] = url
    return config


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate the database at `url` to `revision` (the only way the schema is made)."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)


@contextmanager
def migrated_schema(url: str, prefix: str) -> Iterator[str]:
    """A new, migrated schema on the PostgreSQL at `url`, dropped on exit; yields its URL.

    Tests and benchmarks use it to get an empty database of their own on a shared server.
    """
    schema = f"{prefix}_{uuid.uuid4().hex[:12]}"
    admin = create_engine(url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE SCHEMA "{schema}"'))
    try:
        scoped = with_search_path(url, schema)
        upgrade(scoped)
        yield scoped
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def downgrade(url: str, revision: str) -> None:
    """Migrate the database at `url` back to `revision` (`base`: no tables)."""
    from alembic import command

    command.downgrade(alembic_config(url), revision)


def current_revision(url: str) -> str | None:
    """The migration revision the database at `url` is at (None when never migrated), read from
    Alembic's own table without importing Alembic: every command checks it (`require_current`)."""
    engine = create_db_engine(url)
    try:
        with engine.connect() as connection:
            if not inspect(connection).has_table("alembic_version"):
                return None
            return connection.execute(text("SELECT version_num FROM alembic_version")).scalar()
    finally:
        engine.dispose()


_REVISION = re.compile(r"^(revision|down_revision)\s*=\s*['\"]?(\w+)", re.M)


def head_revision() -> str:
    """The newest migration revision in `migrations/versions`: the one that no other revises,
    read from the files as Alembic reads them (tests/test_db.py checks that it agrees)."""
    revisions, revised = set(), set()
    for path in (MIGRATIONS / "versions").glob("*.py"):
        fields = dict(_REVISION.findall(path.read_text()))
        revisions.add(fields["revision"])
        revised.add(fields.get("down_revision"))
    heads = revisions - revised
    if len(heads) != 1:
        raise RuntimeError(f"migrations/versions has {len(heads)} newest revisions: {sorted(heads)}")
    return heads.pop()


class NotMigrated(RuntimeError):
    """The database schema is not at the newest migration."""


def require_current(url: str) -> None:
    """Raise `NotMigrated` unless the database at `url` is at the newest migration."""
    current, head = current_revision(url), head_revision()
    if current != head:
        shown = make_url(url).render_as_string(hide_password=True)
        raise NotMigrated(f"database {shown} is at migration {current or 'none'}, not {head}: "
                          "run `autolabel db upgrade`")
