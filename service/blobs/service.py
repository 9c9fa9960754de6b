"""Storing and reading blobs; a content already stored is not stored again."""
from __future__ import annotations

import hashlib
import io
from collections.abc import Iterator
from typing import BinaryIO

from sqlalchemy import select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from service.blobs.models import Blob, BlobChunk
from service.db import Database, utcnow

CHUNK_SIZE = 1 << 20


def store(session: Session, file: BinaryIO) -> Blob:
    """Store a seekable binary file's content (flushed, not committed) and return its blob.

    The file is read twice, a chunk at a time: once to hash it, once to store it.
    """
    digest, size = hashlib.sha256(), 0
    file.seek(0)
    while chunk := file.read(CHUNK_SIZE):
        digest.update(chunk)
        size += len(chunk)
    sha256 = digest.hexdigest()
    insert = postgresql.insert if session.get_bind().dialect.name == "postgresql" else sqlite.insert
    add = (insert(Blob).values(sha256=sha256, size=size, created_at=utcnow())
           .on_conflict_do_nothing().returning(Blob.sha256))
    if session.execute(add).first() is not None:
        file.seek(0)
        seq = 0
        while chunk := file.read(CHUNK_SIZE):
            session.add(BlobChunk(sha256=sha256, seq=seq, data=chunk))
            session.flush()
            seq += 1
    return session.get(Blob, sha256)


def store_bytes(session: Session, data: bytes) -> Blob:
    """Store `data` (flushed, not committed) and return its blob."""
    return store(session, io.BytesIO(data))


def chunks(session: Session, sha256: str) -> Iterator[bytes]:
    """The blob's content, one chunk at a time."""
    query = select(BlobChunk.data).where(BlobChunk.sha256 == sha256).order_by(BlobChunk.seq)
    yield from session.scalars(query.execution_options(yield_per=4))


def read(session: Session, sha256: str) -> bytes:
    """The blob's whole content."""
    return b"".join(chunks(session, sha256))


def stream(db: Database, sha256: str) -> Iterator[bytes]:
    """The blob's content chunk by chunk, each read in its own short transaction (so that a
    slow download holds no lock)."""
    seq = 0
    while True:
        with db.read() as session:
            data = session.get(BlobChunk, {"sha256": sha256, "seq": seq})
        if data is None:
            return
        yield data.data
        seq += 1
