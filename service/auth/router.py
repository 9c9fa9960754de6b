"""`/keys`: create, list and revoke API keys (admin)."""
from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from service.auth import service as keys
from service.auth.models import ApiKey
from service.auth.schemas import KeyCreate, KeyOut, NewKeyOut
from service.deps import Admin, ApiKeyDep, DbSession, Limit, Offset
from service.errors import problems
from service.pagination import paginate
from service.schemas import Page

router = APIRouter(prefix="/keys", tags=["API keys"], responses=problems(401, 403, 422))


@router.post("", status_code=201, response_model=NewKeyOut)
def create_key(key: Admin, body: KeyCreate, session: DbSession) -> NewKeyOut:
    """Create a key; its secret is in this answer only."""
    created, secret = keys.create_key(session, body.name, body.role)
    return NewKeyOut(**KeyOut.model_validate(created).model_dump(), key=secret)


@router.get("", response_model=Page[KeyOut])
def list_keys(key: Admin, session: DbSession, limit: Limit = 50, offset: Offset = 0):
    """All keys, revoked ones included."""
    return paginate(session, select(ApiKey).order_by(ApiKey.id), KeyOut, limit, offset)


@router.delete("/{key_id}", response_model=KeyOut, responses=problems(404))
def revoke_key(key: Admin, revoked: ApiKeyDep) -> ApiKey:
    """Revoke a key; it stops working at once."""
    keys.revoke(revoked)
    return revoked
