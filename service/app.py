"""The FastAPI application: every resource under `/api/v1`, errors as problem details."""
from __future__ import annotations

import shutil
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from datetime import timedelta
from pathlib import Path

from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy import make_url, text
from sqlalchemy.exc import SQLAlchemyError

from service.auth.router import router as keys
from service.db import Database, Timeouts, unavailable
from service.errors import answer, document_problems, install_handlers
from service.jobs import workers
from service.jobs.router import router as jobs
from service.markersets.router import router as marker_sets
from service.metrics import router as metrics
from service.registry.router import aliases
from service.registry.router import router as models
from service.registry.service import NoTrials, RegistryError, UnknownVersion
from service.revisions.router import router as revisions
from service.schedules.router import router as schedules
from service.schedules.service import BadSchedule
from service.sessions.router import router as sessions
from service.settings import Settings
from service.trials.router import router as trials
from service import ui
from service.uploads import BodyLimit


class Health(BaseModel):
    """Whether the database takes a write, free disk space, and how many workers were seen
    recently; `problem` says what is wrong when it is unavailable."""

    status: str
    database: bool
    workers: int
    free_disk_bytes: int | None = None
    """Free space on the SQLite database's disk (None on PostgreSQL, whose disk is the server's)."""
    problem: str | None = None


health = APIRouter(tags=["health"])

WRITE_CHECK = text("UPDATE alembic_version SET version_num = version_num")
"""A write that changes nothing: it needs the write lock (SQLite) and a server that commits."""


def _free_disk_bytes(url: str) -> int | None:
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
        return None
    return shutil.disk_usage(Path(parsed.database).resolve().parent).free


@health.get("/health", response_model=Health, responses={503: {"model": Health}})
def get_health(request: Request):
    """Health, without auth: 200 when the database commits a write within the health timeout
    and its disk has the free space the settings ask for, else 503."""
    settings: Settings = request.app.state.settings
    free = _free_disk_bytes(settings.database_url)
    try:
        with request.app.state.health_db.transaction() as session:
            session.execute(WRITE_CHECK)
            seen = workers.count_recent(session, timedelta(seconds=3 * settings.heartbeat_seconds))
    except SQLAlchemyError as error:
        if not unavailable(error):
            raise
        return _unavailable(False, free, f"database: {getattr(error, 'orig', None) or error}",
                            settings)
    if free is not None and free < settings.min_free_disk_bytes:
        return _unavailable(True, free, f"disk: {free} bytes free, fewer than the "
                                        f"{settings.min_free_disk_bytes} needed", settings)
    return Health(status="ok", database=True, workers=seen, free_disk_bytes=free)


def _unavailable(database: bool, free: int | None, problem: str, settings: Settings):
    body = Health(status="unavailable", database=database, workers=0, free_disk_bytes=free,
                  problem=problem)
    return JSONResponse(body.model_dump(), status_code=503,
                        headers={"Retry-After": str(settings.database_retry_after_seconds)})


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    yield
    app.state.db.dispose()
    app.state.health_db.dispose()


def create_app(settings: Settings | None = None) -> FastAPI:
    """The application on the settings' database (the schema must be migrated)."""
    settings = settings or Settings()
    app = FastAPI(
        lifespan=_lifespan,
        title="autolabel",
        version="1",
        summary="Automatic labelling of optical motion-capture markers, for labs.",
        description="Train a model per marker set from labelled trials, upload sessions of "
                    "unlabelled captures, download them labelled. Send an API key as "
                    "`Authorization: Bearer <key>` (`autolabel keys create`).",
    )
    app.state.settings = settings
    app.state.db = Database.of(settings)
    within = settings.health_timeout_seconds
    app.state.health_db = Database(settings.database_url,
                                   Timeouts(lock=within, connect=within, pool=within, statement=within))
    install_handlers(app, settings.database_retry_after_seconds)
    answer(app, BadSchedule, 422, "invalid-schedule")
    answer(app, UnknownVersion, 404, "not-found")
    answer(app, NoTrials, 422, "no-trials")
    answer(app, RegistryError, 409, "conflict")
    for router in (health, marker_sets, trials, models, aliases, sessions, revisions, jobs, schedules,
                   keys):
        app.include_router(router, prefix="/api/v1")
    app.include_router(metrics)
    ui.install(app)
    app.add_middleware(BodyLimit, max_bytes=settings.max_upload_bytes)

    def openapi() -> dict:
        if app.openapi_schema is None:
            app.openapi_schema = document_problems(get_openapi(
                title=app.title, version=app.version, summary=app.summary,
                description=app.description, routes=app.routes))
        return app.openapi_schema

    app.openapi = openapi
    return app
