"""The FastAPI application: every resource under `/api/v1`, errors as problem details."""
from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from datetime import timedelta

from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError

from service.auth.router import router as keys
from service.db import Database
from service.errors import document_problems, install_handlers
from service.jobs import workers
from service.jobs.router import router as jobs
from service.markersets.router import router as marker_sets
from service.metrics import router as metrics
from service.registry.router import aliases
from service.registry.router import router as models
from service.schedules.router import router as schedules
from service.sessions.router import router as sessions
from service.settings import Settings
from service.trials.router import router as trials
from service import ui
from service.uploads import BodyLimit


class Health(BaseModel):
    """Whether the database answers, and how many workers were seen recently."""

    status: str
    database: bool
    workers: int


health = APIRouter(tags=["health"])


@health.get("/health", response_model=Health, responses={503: {"model": Health}})
def get_health(request: Request):
    """Health, without auth: 200 when the database answers, else 503."""
    settings: Settings = request.app.state.settings
    try:
        with request.app.state.db.transaction() as session:
            session.execute(text("SELECT 1"))
            seen = workers.count_recent(session, timedelta(seconds=3 * settings.heartbeat_seconds))
    except DBAPIError:
        return JSONResponse(Health(status="unavailable", database=False, workers=0).model_dump(),
                            status_code=503)
    return Health(status="ok", database=True, workers=seen)


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    yield
    app.state.db.dispose()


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
    app.state.db = Database(settings.database_url, settings.sqlite_busy_timeout_seconds)
    install_handlers(app)
    for router in (health, marker_sets, trials, models, aliases, sessions, jobs, schedules, keys):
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
