"""The marker set table."""
from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import String, Text
from sqlalchemy.orm import Mapped, mapped_column

from service.db import Base, one_of, utcnow


class MarkerSet(Base):
    """A protocol's marker labels; `links` are label pairs drawn as stick-figure segments."""

    __tablename__ = "marker_sets"
    __table_args__ = (one_of("vertical_axis", ("x", "y", "z")),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    labels: Mapped[list[Any]]
    vertical_axis: Mapped[str | None] = mapped_column(String(1))
    links: Mapped[list[Any]] = mapped_column(default=list)
    description: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
