"""The pool behind `autolabel worker`: N long-lived worker processes, restarted if they die."""
from __future__ import annotations

import importlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from typing import Any

from service.logs import configure_logging
from service.settings import Settings

log = logging.getLogger("autolabel.pool")

RESTART_DELAY = 1.0
"""Seconds before a slot whose process died gets a new one."""


def process_main(settings_data: dict[str, Any], parent_pid: int, threads: int) -> None:
    """Entry point of one worker process: import the library once, then run jobs."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the pool, which sends SIGTERM
    settings = Settings(**settings_data)
    configure_logging(settings.log_level)
    import torch

    from worker.handlers import HANDLERS  # imports autolabel, once per process
    from worker.runner import Worker

    for module in settings.worker_handler_modules:  # more kinds, registered as they are imported
        importlib.import_module(module)
    torch.set_num_threads(threads)

    worker = Worker(settings, HANDLERS, parent_pid=parent_pid)
    signal.signal(signal.SIGTERM, lambda *_: worker.stop())
    worker.run()


def run_pool(settings: Settings, concurrency: int) -> None:
    """Run `concurrency` worker processes until SIGTERM or SIGINT, then stop them gracefully:
    each finishes or releases its job; any still running after the grace period is killed."""
    context = multiprocessing.get_context("spawn")
    settings_data = settings.model_dump()
    threads = max(1, (os.cpu_count() or 1) // concurrency)  # torch threads per process
    stopping = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stopping.set())

    def start(slot: int) -> multiprocessing.Process:
        process = context.Process(target=process_main, args=(settings_data, os.getpid(), threads),
                                  name=f"worker-{slot}")
        process.start()
        return process

    processes = [start(slot) for slot in range(concurrency)]
    log.info("started %d worker processes", concurrency)
    died_at: dict[int, float] = {}
    while not stopping.wait(0.2):
        for slot, process in enumerate(processes):
            if process.exitcode is None:
                continue
            if slot not in died_at:
                log.warning("worker process %d exited with code %s", process.pid, process.exitcode)
                died_at[slot] = time.monotonic()
            elif time.monotonic() - died_at[slot] >= RESTART_DELAY:
                del died_at[slot]
                processes[slot] = start(slot)
    log.info("stopping %d worker processes", concurrency)
    for process in processes:
        if process.exitcode is None:
            os.kill(process.pid, signal.SIGTERM)
    deadline = time.monotonic() + settings.shutdown_grace_seconds
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.exitcode is None:
            log.warning("worker process %d did not stop in time; killing it", process.pid)
            process.kill()
            process.join()
