"""Typed dependencies: the request's transaction, the caller's key and role, path ids as rows.

"Services flush; the boundary commits": `DbSession` is one transaction per request, committed
when the handler returns (before the response is sent) and rolled back if it raises. A GET or
HEAD request gets a read transaction, which waits for no writer; the key is checked in a read
transaction of its own, so that a bad key is refused without waiting for the write lock.
"""
from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterator
from typing import Annotated

from fastapi import Depends, Path, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.routing import APIRoute
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from service.auth import service as keys
from service.auth.models import ApiKey
from service.errors import Problem, not_found
from service.jobs.models import Job
from service.markersets.models import MarkerSet
from service.registry import service as registry
from service.registry.models import ModelVersion
from service.sessions.models import Capture, CaptureSession
from service.settings import Settings


Id = Annotated[int, Path(ge=1, le=2**31 - 1, description="id of the resource")]
Limit = Annotated[int, Query(ge=1, le=500, description="items per page")]
Offset = Annotated[int, Query(ge=0, le=2**31 - 1, description="items to skip")]


READS = ("GET", "HEAD")


def _session(request: Request) -> Iterator[Session]:
    db = request.app.state.db
    with db.read() if request.method in READS else db.transaction() as session:
        yield session


DbSession = Annotated[Session, Depends(_session, scope="function")]


def _settings(request: Request) -> Settings:
    return request.app.state.settings


AppSettings = Annotated[Settings, Depends(_settings)]

_bearer = HTTPBearer(auto_error=False, description="an API key from `autolabel keys create`")


def _current_key(request: Request,
                 credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> ApiKey:
    challenge = {"WWW-Authenticate": "Bearer"}
    if credentials is None:
        raise Problem(401, "send an API key as `Authorization: Bearer <key>`",
                      kind="unauthenticated", headers=challenge)
    with request.app.state.db.read() as session:
        key = keys.authenticate(session, credentials.credentials)
    if key is None:
        raise Problem(401, "unknown or revoked API key", kind="unauthenticated", headers=challenge)
    return key


def _role(role: str):
    def check(key: Annotated[ApiKey, Depends(_current_key)]) -> ApiKey:
        if not keys.allows(key, role):
            raise Problem(403, f"this needs the {role} role; key {key.prefix}… has {key.role}",
                          kind="forbidden")
        return key

    return check


class KeyFirst(APIRoute):
    """A route that checks the API key before it reads a request body (FastAPI reads the body
    before it solves the dependencies), so that an upload without a valid key is refused unread."""

    def get_route_handler(self) -> Callable[[Request], Awaitable[Response]]:
        handle = super().get_route_handler()
        if self.body_field is None:
            return handle

        async def check_key_first(request: Request) -> Response:
            await run_in_threadpool(_current_key, request, await _bearer(request))
            return await handle(request)

        return check_key_first


Reader = Annotated[ApiKey, Depends(_role("reader"))]
Operator = Annotated[ApiKey, Depends(_role("operator"))]
Admin = Annotated[ApiKey, Depends(_role("admin"))]


def _row(model, what: str, key: object, session: Session):
    row = session.get(model, key)
    if row is None:
        raise not_found(what, key)
    return row


def _marker_set(marker_set_id: Id, session: DbSession) -> MarkerSet:
    return _row(MarkerSet, "marker set", marker_set_id, session)


def _capture_session(session_id: Id, session: DbSession) -> CaptureSession:
    return _row(CaptureSession, "session", session_id, session)


def _capture(capture_id: Id, session: DbSession) -> Capture:
    return _row(Capture, "capture", capture_id, session)


def _job(job_id: Id, session: DbSession) -> Job:
    return _row(Job, "job", job_id, session)


def _api_key(key_id: Id, session: DbSession) -> ApiKey:
    return _row(ApiKey, "API key", key_id, session)


MarkerSetDep = Annotated[MarkerSet, Depends(_marker_set)]
SessionDep = Annotated[CaptureSession, Depends(_capture_session)]
CaptureDep = Annotated[Capture, Depends(_capture)]
JobDep = Annotated[Job, Depends(_job)]
ApiKeyDep = Annotated[ApiKey, Depends(_api_key)]


def _model_version(marker_set: MarkerSetDep, version: Annotated[int, Path(ge=1, le=2**31 - 1)],
                   session: DbSession) -> ModelVersion:
    return registry.get_version(session, marker_set.id, version)


ModelVersionDep = Annotated[ModelVersion, Depends(_model_version)]
