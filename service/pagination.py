"""Paging a query into a `Page`."""
from __future__ import annotations

from typing import Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from service.schemas import Page


def paginate(session: Session, query: Select, schema: type, limit: int, offset: int,
             convert=None) -> Page[Any]:
    """The page of `query` at `offset`, its rows as `schema` (through `convert(row)` if given)."""
    total = session.scalar(select(func.count()).select_from(query.order_by(None).subquery()))
    rows = session.scalars(query.limit(limit).offset(offset)).all()
    items = [schema.model_validate(convert(row) if convert else row) for row in rows]
    return Page[schema](items=items, total=total, limit=limit, offset=offset)
