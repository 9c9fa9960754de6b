"""The review table: who accepted which revision of a capture, or sent it back."""
from __future__ import annotations

from datetime import datetime
from typing import Literal, get_args

from sqlalchemy import ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column, relationship

from service.db import Base, one_of, utcnow
from service.sessions.models import LabellingResult

ReviewState = Literal["accepted", "needs-work"]
REVIEW_STATES = get_args(ReviewState)


class Review(Base):
    """One review of a capture (append-only): the newest is the capture's review."""

    __tablename__ = "reviews"
    __table_args__ = (one_of("state", REVIEW_STATES),)

    id: Mapped[int] = mapped_column(primary_key=True)
    capture_id: Mapped[int] = mapped_column(ForeignKey("captures.id"), index=True)
    result_id: Mapped[int] = mapped_column(ForeignKey("results.id"))
    """The revision reviewed."""
    state: Mapped[str] = mapped_column(String(16))
    author: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    result: Mapped[LabellingResult] = relationship(viewonly=True)
