"""Uploaded files: read and checked before anything is stored, and the request size limit."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import PurePath
from typing import Annotated, BinaryIO

from fastapi import Depends, Request, UploadFile
from starlette.exceptions import HTTPException

from autolabel import TrialError, read_trial
from autolabel.trial import Limits
from service.errors import Problem, problem_response


@dataclass
class Upload:
    """An uploaded file that reads as a trial, with what the trial says about itself."""

    name: str
    file: BinaryIO
    labels: list[str]
    frames: int
    rate: float
    subject: str | None


def file_name(upload: UploadFile) -> str:
    """The upload's file name without folders or NUL characters."""
    name = PurePath((upload.filename or "").replace("\x00", "").replace("\\", "/")).name
    return name[:500] or "upload"


def _capture_limits(request: Request) -> Limits:
    return request.app.state.settings.capture_limits


CaptureLimits = Annotated[Limits, Depends(_capture_limits)]
"""The settings' `Limits` of the captures read at upload and download."""


def read_uploads(files: list[UploadFile], limits: Limits) -> list[Upload]:
    """Read every file as a trial within `limits`; if any cannot be read, a 422 names each such
    file."""
    uploads, errors = [], []
    for upload in files:
        name = file_name(upload)
        upload.file.seek(0)
        try:
            trial = read_trial(name, upload.file.read(), limits=limits)
        except TrialError as error:
            errors.append({"file": name, "message": str(error)})
            continue
        uploads.append(Upload(name, upload.file, trial.labels, trial.n_frames, float(trial.rate),
                              trial.subject))
    if errors:
        raise Problem(422, "; ".join(e["message"] for e in errors), kind="invalid-file",
                      errors=errors)
    return uploads


class BodyLimit:
    """ASGI middleware: a request body over `max_bytes` gets the 413 problem `too-large`, by its
    Content-Length or as soon as that many bytes have arrived."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def _refuse(self, scope, receive, send) -> None:
        detail = f"the upload exceeds the limit of {self.max_bytes:,} bytes"
        await problem_response(Request(scope), 413, detail, kind="too-large")(scope, receive, send)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length", b"")
        if length.isdigit() and int(length) > self.max_bytes:
            return await self._refuse(scope, receive, send)
        received, over, replaced = 0, False, False

        async def counted():
            nonlocal received, over
            message = await receive()
            received += len(message.get("body", b""))
            if received > self.max_bytes:
                over = True
                raise HTTPException(413)  # stops the app's read; its answer is replaced below
            return message

        async def answer(message):
            nonlocal replaced
            if over and message["type"] == "http.response.start":
                replaced = True
                await self._refuse(scope, receive, send)
            elif not replaced:
                await send(message)

        await self.app(scope, counted, answer)
