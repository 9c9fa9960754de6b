"""Every job kind and its handler, registered in `HANDLERS`.

A handler takes a `JobContext`, does the work (calling `context.progress` now and then, which
raises if the job must stop) and returns a `Save`: a function that writes its results, called in
the transaction that marks the job succeeded, after the lease is checked. `None` means no result.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autolabel.trial import TrialError
from service.db import Database
from service.jobs.queue import Lease, Save


@dataclass(frozen=True)
class JobContext:
    """What a handler gets: the leased job, the database and the progress callback."""

    lease: Lease
    db: Database
    progress: Callable[[float, str], None]

    @property
    def payload(self) -> dict[str, Any]:
        return self.lease.payload


Handler = Callable[[JobContext], Save | None]
HANDLERS: dict[str, Handler] = {}


def handles(kind: str) -> Callable[[Handler], Handler]:
    """Register the decorated function as the handler of `kind`."""

    def register(handler: Handler) -> Handler:
        HANDLERS[kind] = handler
        return handler

    return register


# Kinds for tests and benchmarks of the queue itself.


@handles("noop")
def noop(context: JobContext) -> None:
    """Do nothing; with `trace` (a file path), append one line `job attempt worker` to it."""
    if trace := context.payload.get("trace"):
        line = f"{context.lease.job_id} {context.lease.attempt} {context.lease.owner}\n"
        with open(trace, "a") as file:
            file.write(line)


@handles("sleep")
def sleep(context: JobContext) -> Save:
    """Sleep `seconds` in `steps` steps, reporting progress after each."""
    seconds, steps = float(context.payload.get("seconds", 1.0)), int(context.payload.get("steps", 10))
    for step in range(steps):
        time.sleep(seconds / steps)
        context.progress((step + 1) / steps, f"slept {step + 1} of {steps}")
    return lambda session: {"slept": seconds, "worker": context.lease.owner}


@handles("crash")
def crash(context: JobContext) -> None:
    """Kill the worker process abruptly, as a segfault or the OOM killer would."""
    os._exit(70)


@handles("fail")
def fail(context: JobContext) -> None:
    """Raise: a `TrialError` (bad input) when `bad_input`, else a transient error."""
    if context.payload.get("bad_input"):
        raise TrialError(context.payload.get("message", "bad.c3d: not a C3D file"))
    raise RuntimeError(context.payload.get("message", "transient failure"))
