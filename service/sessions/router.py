"""`/marker-sets/{id}/sessions`, `/sessions/{id}` and `/captures/{id}`: upload captures to be
labelled, follow them, and download the results."""
from __future__ import annotations

import datetime as dt
import io
import json
import threading
from collections import OrderedDict
import re
from pathlib import PurePath
from typing import Annotated, Literal
from urllib.parse import quote

from fastapi import APIRouter, File, Form, Query, Request, UploadFile
from fastapi.responses import Response, StreamingResponse
import numpy as np
from sqlalchemy import select

from autolabel import read_trial
from autolabel.report import Report
from service.blobs import service as blobs
from service.deps import (CaptureDep, DbSession, KeyFirst, Limit, MarkerSetDep, Offset, Operator,
                          Reader, SessionDep)
from service.errors import Problem, problems
from service.pagination import paginate
from service.registry import service as registry
from service.schemas import Name, Page, Text
from service.sessions.models import CaptureSession
from service.jobs.models import Job
from service.jobs.schemas import JobOut
from service.sessions.schemas import CaptureOut, Relabel, SessionChange, SessionOut, SessionSummaryOut
from service.sessions.service import (add_capture, capture_out, label_capture, revision, session_out,
                                      set_static, static_first, static_index)
from service.uploads import CaptureLimits, read_uploads

router = APIRouter(tags=["sessions and captures"], responses=problems(401, 403, 404, 422),
                   route_class=KeyFirst)


@router.post("/marker-sets/{marker_set_id}/sessions", status_code=201, response_model=SessionOut,
             responses=problems(409, 413))
def upload_session(
    key: Operator,
    marker_set: MarkerSetDep,
    session: DbSession,
    limits: CaptureLimits,
    files: Annotated[list[UploadFile], File(description="unlabelled C3D or TRC captures")],
    name: Annotated[Name, Form()],
    subject: Annotated[Name | None, Form()] = None,
    date: Annotated[dt.date | None, Form()] = None,
    notes: Annotated[Text, Form()] = "",
    static: Annotated[Name | None, Form(
        description="the file name of the session's static (calibration) trial, one of `files`: "
                    "its labelling calibrates the subject for the other captures")] = None,
    when: Annotated[Literal["now", "nightly"], Query(
        description="`nightly`: leave the captures pending for the marker set's schedule")] = "now",
) -> SessionOut:
    """Upload a session's captures; each gets a label job (the static trial's first), unless
    `when=nightly`."""
    uploads = read_uploads(files, limits)
    static_at = static_index(uploads, static)
    if when == "now" and registry.resolve(session, marker_set.id, registry.PRODUCTION) is None:
        raise Problem(409, f"marker set {marker_set.name!r} has no production model yet: train one "
                           "first, or upload with ?when=nightly", kind="no-model")
    lab_session = CaptureSession(marker_set_id=marker_set.id, name=name, subject=subject,
                                 date=date, notes=notes)
    session.add(lab_session)
    session.flush()
    captures = [add_capture(session, lab_session, upload) for upload in uploads]
    if static_at is not None:
        lab_session.static_capture_id = captures[static_at].id
    if when == "now":
        for capture in static_first(lab_session, captures):
            label_capture(session, capture)
    session.refresh(lab_session)
    return session_out(session, lab_session)


@router.get("/marker-sets/{marker_set_id}/sessions", response_model=Page[SessionSummaryOut])
def list_sessions(key: Reader, marker_set: MarkerSetDep, session: DbSession,
                  limit: Limit = 50, offset: Offset = 0):
    """The marker set's sessions, newest first."""
    query = (select(CaptureSession).where(CaptureSession.marker_set_id == marker_set.id)
             .order_by(CaptureSession.id.desc()))
    return paginate(session, query, SessionSummaryOut, limit, offset)


@router.get("/sessions/{session_id}", response_model=SessionOut)
def get_session(key: Reader, lab_session: SessionDep, session: DbSession) -> SessionOut:
    """A session with its captures."""
    return session_out(session, lab_session)


@router.patch("/sessions/{session_id}", response_model=SessionOut)
def change_session(key: Operator, lab_session: SessionDep, body: SessionChange,
                   session: DbSession) -> SessionOut:
    """Choose the session's static trial (or none). Captures labelled before keep their
    labelling: relabel them to use the new calibration."""
    set_static(session, lab_session, body.static_capture_id)
    return session_out(session, lab_session)


@router.get("/captures/{capture_id}", response_model=CaptureOut)
def get_capture(key: Reader, capture: CaptureDep, session: DbSession) -> CaptureOut:
    """A capture, its label job and its latest result."""
    return capture_out(session, capture)


def _version_to_pin(session, marker_set_id: int, number: int | None) -> int | None:
    """The id of the marker set's version `number` (None: production, when the job starts)."""
    if number is None:
        if registry.resolve(session, marker_set_id, registry.PRODUCTION) is None:
            raise Problem(409, f"marker set {marker_set_id} has no production model yet",
                          kind="no-model")
        return None
    version = registry.get_version(session, marker_set_id, number)
    if version.archived:
        raise Problem(409, f"version {number} is archived", kind="conflict")
    return version.id


@router.post("/captures/{capture_id}/relabel", status_code=202, response_model=JobOut,
             responses=problems(409))
def relabel_capture(key: Operator, capture: CaptureDep, body: Relabel, session: DbSession) -> Job:
    """Label the capture again, with the given version or the production one."""
    version_id = _version_to_pin(session, capture.session.marker_set_id, body.version)
    return label_capture(session, capture, version_id)


@router.post("/sessions/{session_id}/relabel", status_code=202, response_model=list[JobOut],
             responses=problems(409))
def relabel_session(key: Operator, lab_session: SessionDep, body: Relabel,
                    session: DbSession) -> list[Job]:
    """Label every capture of the session again, with the given version or the production one
    (the static trial first)."""
    version_id = _version_to_pin(session, lab_session.marker_set_id, body.version)
    return [label_capture(session, capture, version_id)
            for capture in static_first(lab_session, lab_session.captures)]


RevisionNumber = Annotated[int | None, Query(alias="revision", ge=1, le=2**31 - 1,
                                              description="the revision (default: the latest)")]


@router.get("/captures/{capture_id}/labelled.c3d", response_class=StreamingResponse,
            responses={200: {"content": {"application/octet-stream": {}},
                             "description": "the labelled C3D file"}})
def download_labelled(key: Reader, capture: CaptureDep, session: DbSession, request: Request,
                      revision_number: RevisionNumber = None):
    """The labelled C3D of the capture's latest revision, or of `revision`."""
    result = revision(session, capture, revision_number)
    name = f"{PurePath(capture.file_name).stem}.labelled.c3d"
    return StreamingResponse(blobs.stream(request.app.state.db, result.labelled_sha256),
                             media_type="application/octet-stream",
                             headers={"Content-Disposition": _attachment(name)})


def _attachment(name: str) -> str:
    """A Content-Disposition for a download named `name` (RFC 6266): `filename*` in UTF-8, and
    `filename` in printable ASCII for clients that lack it."""
    fallback = re.sub(r'[^\x20-\x7e]|["\\]', "_", name)
    return f"attachment; filename=\"{fallback}\"; filename*=UTF-8''{quote(name, safe='')}"


@router.get("/captures/{capture_id}/report")
def get_report(key: Reader, capture: CaptureDep, session: DbSession,
               revision_number: RevisionNumber = None) -> Report:
    """The report of the latest revision (or of `revision`): per marker how much was labelled
    and filled, the fragments, the sections."""
    return revision(session, capture, revision_number).report


TRAJECTORIES_CACHE_BYTES = 64 * 1024 * 1024  # playback bodies kept in memory, newest first
_trajectories: OrderedDict[tuple[str, int], bytes] = OrderedDict()
_trajectories_lock = threading.Lock()


@router.get("/captures/{capture_id}/trajectories", response_class=Response,
            responses={200: {"content": {"application/json": {}}, "description": "the positions"}})
def get_trajectories(key: Reader, capture: CaptureDep, session: DbSession, limits: CaptureLimits,
                     revision_number: RevisionNumber = None) -> Response:
    """The positions per frame of the latest revision (or of `revision`), for playback:
    `{labels, rate, frames, positions, filled, revision}`. `labels` are the marker set's, then
    the revision's unlabelled points `*N`; `positions[frame][point]` is `[x, y, z]` in mm, or
    null where the point has no value; `filled` gives each label's filled `[start, stop)` ranges.

    A revision never changes, so its body is built once and kept (within
    `TRAJECTORIES_CACHE_BYTES`), not rebuilt for every request.
    """
    result = revision(session, capture, revision_number)
    cache_key = (result.labelled_sha256, result.number)
    with _trajectories_lock:
        body = _trajectories.get(cache_key)
    if body is None:
        trial = read_trial("labelled.c3d", blobs.read(session, result.labelled_sha256), limits=limits)
        points = np.round(trial.points, 1)
        positions = [[None if np.isnan(p[0]) else p.tolist() for p in frame] for frame in points]
        filled = {label: [[start, stop] for start, stop, _ in marker["gaps_filled"]]
                  for label, marker in result.report.get("markers", {}).items()}
        body = json.dumps({"labels": trial.labels, "rate": trial.rate, "frames": trial.n_frames,
                           "positions": positions, "filled": filled, "revision": result.number},
                          separators=(",", ":")).encode()
    with _trajectories_lock:
        _trajectories[cache_key] = body
        _trajectories.move_to_end(cache_key)
        while sum(map(len, _trajectories.values())) > TRAJECTORIES_CACHE_BYTES and len(_trajectories) > 1:
            _trajectories.popitem(last=False)
    return Response(body, media_type="application/json")


@router.get("/captures/{capture_id}/marker-count.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}, "description": "the plot"}})
def marker_count_plot(key: Reader, capture: CaptureDep, session: DbSession,
                      revision_number: RevisionNumber = None):
    """Visible points per frame, the sections, and the trusted seed frames (the paper's Fig. 6)."""
    report = revision(session, capture, revision_number).report
    return Response(_plot(report, capture.file_name), media_type="image/png")


def _plot(report: Report, title: str) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    counts = report["point_counts"]
    figure = Figure(figsize=(10, 3.5), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.plot(range(len(counts)), counts, color="black", linewidth=0.8, label="visible points")
    for part in report["sections"][1::2]:
        axes.axvspan(part["start"], part["stop"], color="0.9", linewidth=0)
    seeds = [part["seed"] for part in report["sections"] if part["seed"] is not None]
    if seeds:
        axes.vlines(seeds, 0, 1, transform=axes.get_xaxis_transform(), color="tab:red",
                    linewidth=0.8, label="seed frame")
    axes.set(xlabel="frame", ylabel="points", title=f"{title}: {len(report['sections'])} sections")
    axes.legend(loc="lower right")
    figure.tight_layout()
    output = io.BytesIO()
    figure.savefig(output, format="png")
    return output.getvalue()
