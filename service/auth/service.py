"""Creating, checking and revoking API keys; only their sha256 is stored."""
from __future__ import annotations

import hashlib
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from service.auth.models import ROLES, ApiKey
from service.db import utcnow

RANK = {role: rank for rank, role in enumerate(reversed(ROLES))}
"""reader < operator < admin: a role may do everything the roles below it may."""


def _hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def create_key(session: Session, name: str, role: str) -> tuple[ApiKey, str]:
    """A new key (flushed) and its secret, which is shown once and never stored."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; one of {', '.join(ROLES)}")
    secret = "al_" + secrets.token_urlsafe(32)
    key = ApiKey(name=name, role=role, key_hash=_hash(secret), prefix=secret[:10])
    session.add(key)
    session.flush()
    return key, secret


def authenticate(session: Session, secret: str) -> ApiKey | None:
    """The live key with this secret, if any."""
    query = select(ApiKey).where(ApiKey.key_hash == _hash(secret), ApiKey.revoked_at.is_(None))
    return session.scalars(query).one_or_none()


def allows(key: ApiKey, role: str) -> bool:
    """Whether `key` has `role` or a higher one."""
    return RANK[key.role] >= RANK[role]


def revoke(key: ApiKey) -> None:
    """Revoke the key from now on."""
    if key.revoked_at is None:
        key.revoked_at = utcnow()
