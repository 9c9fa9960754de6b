"""Errors as RFC 9457 problem details (`application/problem+json`), with a message for people."""
from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import SQLAlchemyError
from starlette.exceptions import HTTPException

from service.db import unavailable

log = logging.getLogger("autolabel.api")

PROBLEM_JSON = "application/problem+json"


class ProblemDetail(BaseModel):
    """An RFC 9457 problem: `errors` lists the single problems where there are several."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str | None = None
    errors: list[dict[str, Any]] | None = None


class Problem(Exception):
    """Raise to answer with a problem; `kind` becomes the type `urn:autolabel:problem:<kind>`."""

    def __init__(self, status: int, detail: str, *, kind: str | None = None,
                 errors: list[dict[str, Any]] | None = None, headers: dict[str, str] | None = None):
        super().__init__(detail)
        self.status, self.detail, self.kind, self.errors = status, detail, kind, errors
        self.headers = headers


_MEANINGS = {
    401: "no API key, or an unknown or revoked one",
    403: "the key's role may not do this",
    404: "no such resource",
    409: "conflicts with the resource's state",
    413: "the upload is over the size limit",
    422: "invalid request, or a file that cannot be used",
    503: "the database is unavailable for now: retry after `Retry-After` seconds",
}


def problems(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for these problem status codes."""
    return {code: {"model": ProblemDetail, "description": _MEANINGS[code]} for code in codes}


def document_problems(schema: dict[str, Any]) -> dict[str, Any]:
    """Move the problem responses of an OpenAPI schema to `application/problem+json`; every
    operation that has problems may also answer 503 (the database unavailable)."""
    reference = {"$ref": "#/components/schemas/ProblemDetail"}
    for operation in (op for path in schema["paths"].values() for op in path.values()):
        if any(code != "503" and code.startswith(("4", "5")) for code in operation.get("responses", {})):
            operation["responses"].setdefault("503", {
                "description": _MEANINGS[503], "content": {"application/json": {"schema": reference}}})
        for response in operation.get("responses", {}).values():
            content = response.get("content", {})
            if content.get("application/json", {}).get("schema") == reference:
                content[PROBLEM_JSON] = content.pop("application/json")
    return schema


def not_found(what: str, key: object) -> Problem:
    """The problem for a path id that names nothing."""
    return Problem(404, f"{what} {key} does not exist", kind="not-found")


def problem_response(request: Request, status: int, detail: str, *, kind: str | None = None,
                     errors: list[dict[str, Any]] | None = None,
                     headers: dict[str, str] | None = None) -> JSONResponse:
    """A problem-details response for `request`."""
    body = ProblemDetail(
        type=f"urn:autolabel:problem:{kind}" if kind else "about:blank",
        title=HTTPStatus(status).phrase,
        status=status,
        detail=detail,
        instance=request.url.path,
        errors=errors,
    )
    return JSONResponse(body.model_dump(exclude_none=True), status_code=status,
                        media_type=PROBLEM_JSON, headers=headers)


def answer(app: FastAPI, error_type: type[Exception], status: int, kind: str) -> None:
    """Answer a domain error of `app` with a problem of `status` and `kind`, its message as
    the detail."""

    async def on_error(request: Request, error: Exception):
        return problem_response(request, status, str(error), kind=kind)

    app.add_exception_handler(error_type, on_error)


def install_handlers(app: FastAPI, retry_after_seconds: int) -> None:
    """Answer every error of `app` with problem details; an unavailable database (down,
    stuck, locked or full) with 503 and `Retry-After`."""

    @app.exception_handler(Problem)
    async def on_problem(request: Request, error: Problem):
        return problem_response(request, error.status, error.detail, kind=error.kind,
                                errors=error.errors, headers=error.headers)

    @app.exception_handler(HTTPException)
    async def on_http(request: Request, error: HTTPException):
        detail = error.detail if isinstance(error.detail, str) else HTTPStatus(error.status_code).phrase
        return problem_response(request, error.status_code, detail,
                                headers=getattr(error, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def on_invalid(request: Request, error: RequestValidationError):
        errors = [{"location": list(e["loc"]), "message": e["msg"]} for e in error.errors()]
        where = ", ".join(".".join(map(str, e["location"])) for e in errors)
        return problem_response(request, 422, f"invalid request: {where}", kind="invalid-request",
                                errors=errors)

    @app.exception_handler(SQLAlchemyError)
    async def on_database(request: Request, error: SQLAlchemyError):
        if not unavailable(error):
            return await on_bug(request, error)
        log.warning("%s %s: database unavailable: %s", request.method, request.url.path,
                    getattr(error, "orig", None) or error)
        return problem_response(request, 503, "the database is unavailable (down, busy or out of "
                                f"space): try again in {retry_after_seconds} s",
                                kind="database-unavailable",
                                headers={"Retry-After": str(retry_after_seconds)})

    @app.exception_handler(Exception)
    async def on_bug(request: Request, error: Exception):
        log.exception("%s %s failed", request.method, request.url.path)
        return problem_response(request, 500, "internal error; the service log has the details")
