"""The schema, the engines and the blob store, on SQLite and PostgreSQL."""
from __future__ import annotations

import hashlib
import io
import os
from datetime import UTC, datetime, timedelta, timezone

import pytest
from sqlalchemy import func, inspect, select, text
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError

from service.blobs import service as blobs
from service.blobs.models import BlobChunk
from service.db import (
    Database,
    NotMigrated,
    Timeouts,
    alembic_config,
    current_revision,
    downgrade,
    head_revision,
    load_models,
    require_current,
    upgrade,
)
from service.jobs.models import Job
from service.markersets.models import MarkerSet
from service.trials.models import TrainingTrial


def test_migrations_make_every_table(database_url):
    db = Database(database_url)
    try:
        tables = set(inspect(db.engine).get_table_names())
    finally:
        db.dispose()
    assert set(load_models().tables) <= tables
    assert current_revision(database_url) == head_revision()
    require_current(database_url)


def test_the_newest_revision_is_alembic_s():
    from alembic.script import ScriptDirectory

    assert head_revision() == ScriptDirectory.from_config(alembic_config("")).get_current_head()


def test_downgrade_and_upgrade_again(database_url):
    downgrade(database_url, "base")
    with pytest.raises(NotMigrated, match="autolabel db upgrade"):
        require_current(database_url)
    upgrade(database_url)
    assert current_revision(database_url) == head_revision()


def test_sqlite_file_folder_is_created_with_wal_foreign_keys_and_busy_timeout(tmp_path):
    path = tmp_path / "new" / "folder" / "autolabel.db"
    db = Database(f"sqlite:///{path}", Timeouts(lock=2.5))
    try:
        with db.engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert connection.exec_driver_sql("PRAGMA busy_timeout").scalar() == 2500
        assert path.exists()
    finally:
        db.dispose()


def test_sqlite_writes_take_the_write_lock_at_begin_and_reads_none(tmp_path):
    """BEGIN IMMEDIATE: a second write transaction waits at its start, even before it writes;
    a read transaction reads while another one writes, and may not write itself."""
    url = f"sqlite:///{tmp_path / 'autolabel.db'}"
    upgrade(url)
    first, second = Database(url), Database(url, Timeouts(lock=0.2))
    try:
        with first.transaction() as session:
            session.add(Job(kind="noop"))
            session.flush()
            with pytest.raises(OperationalError, match="locked"), second.transaction() as other:
                other.execute(select(Job.id)).all()
            with second.read() as reader:
                assert reader.execute(select(Job.id)).all() == []  # the snapshot before
        with pytest.raises(OperationalError, match="readonly"), second.read() as reader:
            reader.add(Job(kind="noop"))
    finally:
        first.dispose()
        second.dispose()


def test_foreign_keys_are_enforced(db):
    with pytest.raises(IntegrityError), db.transaction() as session:
        session.add(TrainingTrial(marker_set_id=12345, blob_sha256="0" * 64, file_name="a.c3d",
                                  subject="s", labels=[], frames=1, rate=100.0))


def test_check_constraints_are_named_and_enforced(db):
    with pytest.raises(IntegrityError, match="ck_marker_sets_vertical_axis"), db.transaction() as s:
        s.add(MarkerSet(name="bad", labels=["A"], vertical_axis="w"))


def test_times_come_back_aware_in_utc(db):
    vienna = timezone(timedelta(hours=1))
    moment = datetime(2025, 1, 2, 3, 4, 5, 678000, tzinfo=vienna)
    with db.transaction() as session:
        job = Job(kind="noop", run_at=moment)
        session.add(job)
    with db.transaction() as session:
        stored = session.get(Job, job.id)
        assert stored.run_at == moment and stored.run_at.tzinfo == UTC
        assert session.scalar(select(func.count()).where(Job.run_at < moment + timedelta(seconds=1)))
    with pytest.raises(Exception, match="naive"), db.transaction() as session:
        session.add(Job(kind="noop", run_at=datetime(2025, 1, 1)))


def test_the_same_content_is_stored_once(db, monkeypatch):
    monkeypatch.setattr(blobs, "CHUNK_SIZE", 1000)
    data = os.urandom(2500)
    with db.transaction() as session:
        first = blobs.store(session, io.BytesIO(data))
    with db.transaction() as session:
        again = blobs.store_bytes(session, data)
        other = blobs.store_bytes(session, b"other")
    assert first.sha256 == again.sha256 == hashlib.sha256(data).hexdigest()
    assert first.size == 2500 and other.sha256 != first.sha256
    with db.transaction() as session:
        assert blobs.read(session, first.sha256) == data
        assert blobs.read(session, other.sha256) == b"other"
        count = select(func.count()).select_from(BlobChunk).where(BlobChunk.sha256 == first.sha256)
        assert session.scalar(count) == 3


def test_postgresql_tests_run_in_their_own_schema(database_url):
    if not database_url.startswith("postgresql"):
        pytest.skip("PostgreSQL only")
    db = Database(database_url)
    try:
        with db.engine.connect() as connection:
            assert connection.execute(text("SELECT current_schema()")).scalar().startswith("test_")
    finally:
        db.dispose()



def test_the_alias_history_is_append_only(db):
    from service.registry import service as registry
    from service.registry.models import AliasEvent

    with db.transaction() as session:
        marker_set = MarkerSet(name="m", labels=["A", "B", "C"])
        session.add(marker_set)
        session.flush()
        artifact = blobs.store_bytes(session, b"model").sha256
        registry.create_version(session, marker_set.id, artifact_sha256=artifact, params={},
                                library_versions={}, dataset=[], metrics={})
    with pytest.raises(DBAPIError, match="append-only"), db.transaction() as session:
        session.scalars(select(AliasEvent)).one().reason = "rewritten"
    with pytest.raises(DBAPIError, match="append-only"), db.transaction() as session:
        session.delete(session.scalars(select(AliasEvent)).one())
