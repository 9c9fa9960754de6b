"""`/jobs`: follow and cancel jobs."""
from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from service.deps import DbSession, JobDep, Limit, Offset, Operator, Reader
from service.errors import Problem, problems
from service.jobs.models import Job
from service.jobs.queue import cancel
from service.jobs.schemas import JobOut, State
from service.pagination import paginate
from service.schemas import Name, Page

router = APIRouter(prefix="/jobs", tags=["jobs"], responses=problems(401, 403, 422))


@router.get("", response_model=Page[JobOut])
def list_jobs(key: Reader, session: DbSession, state: State | None = None,
              kind: Name | None = None, limit: Limit = 50, offset: Offset = 0):
    """Jobs, newest first, optionally of one state and kind."""
    query = select(Job).order_by(Job.id.desc())
    if state:
        query = query.where(Job.state == state)
    if kind:
        query = query.where(Job.kind == kind)
    return paginate(session, query, JobOut, limit, offset)


@router.get("/{job_id}", response_model=JobOut, responses=problems(404))
def get_job(key: Reader, job: JobDep) -> Job:
    """One job."""
    return job


@router.post("/{job_id}/cancel", response_model=JobOut, responses=problems(404, 409))
def cancel_job(key: Operator, job: JobDep, session: DbSession) -> Job:
    """Cancel a job: a waiting one never starts, a running one stops at its next progress point."""
    if not cancel(session, job):
        raise Problem(409, f"job {job.id} has {job.state} already", kind="conflict")
    return job
