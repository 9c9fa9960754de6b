"""Job kinds for tests and benchmarks of the queue itself, kept out of the production handlers
(as procrastinate keeps its test tasks under tests/acceptance). A worker claims them only when
its settings name this module: `AUTOLABEL_WORKER_HANDLER_MODULES='["tests.job_kinds"]'`, run
from the repository root (the test fixtures and `bench.queue` do this)."""
from __future__ import annotations

import os
import time

from autolabel import TrialError
from service.jobs.queue import Save
from worker.handlers import JobContext, handles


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
