"""Adding training trials to a marker set."""
from __future__ import annotations

from pathlib import PurePath

from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from autolabel.kinds import KINDS as KIND_PATTERNS
from service.blobs import service as blobs
from service.markersets.models import MarkerSet
from service.trials.models import TrainingTrial

if TYPE_CHECKING:
    from service.uploads import Upload


KINDS = (*(kind for kind, _ in KIND_PATTERNS), "unknown")
"""The movement kinds a training trial may have."""


def missing_labels(marker_set: MarkerSet, upload: Upload) -> list[str]:
    """The marker set's labels that the file lacks."""
    found = set(upload.labels)
    return [label for label in marker_set.labels if label not in found]


def add_trial(session: Session, marker_set: MarkerSet, upload: Upload,
              subject: str | None, kind: str | None = None) -> TrainingTrial:
    """Store a trial (flushed); the same file again, even in a concurrent upload, gives the
    trial stored before.

    The subject defaults to the file's SUBJECTS:NAMES, or else the file name; the movement
    kind to the file name's (`TrainingTrial.kind`).
    """
    sha256 = blobs.store(session, upload.file).sha256
    stored = select(TrainingTrial).where(TrainingTrial.marker_set_id == marker_set.id,
                                         TrainingTrial.blob_sha256 == sha256)
    if (existing := session.scalars(stored).first()) is not None:
        return existing
    trial = TrainingTrial(
        marker_set_id=marker_set.id,
        blob_sha256=sha256,
        file_name=upload.name,
        subject=subject or upload.subject or PurePath(upload.name).stem,
        labels=upload.labels,
        frames=upload.frames,
        rate=upload.rate,
        kind=kind,
    )
    try:
        with session.begin_nested():
            session.add(trial)
    except IntegrityError:  # a concurrent upload of the file committed it first
        return session.scalars(stored).one()
    return trial
