"""One page of a filtered query: the rows at `offset` and the count of all that match."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from sqlalchemy import ColumnElement, func, select
from sqlalchemy.orm import Session

T = TypeVar("T")


@dataclass(frozen=True)
class Page(Generic[T]):  # noqa: UP046 (Python 3.11)
    items: list[T]
    total: int
    limit: int
    offset: int


def paginate(db: Session, model: type[T], where: Sequence[ColumnElement[bool]],
             order_by: Sequence[Any], limit: int, offset: int) -> Page[T]:
    """Rows of `model` matching every condition in `where`, ordered by `order_by`: `limit` of
    them from `offset`, with the total number that match."""
    total = db.scalar(select(func.count()).select_from(model).where(*where)) or 0
    rows = db.scalars(select(model).where(*where).order_by(*order_by).limit(limit)
                      .offset(offset))
    return Page(items=list(rows), total=int(total), limit=limit, offset=offset)
