"""The `autolabel` console script, the composition root: no layer imports it.

It registers the method's commands (`autolabel.cli`) and the service's (`service.cli`), and adds
the two that start workers: `worker`, and `run` (the API and a worker pool together).
"""
from __future__ import annotations

import argparse
import gc
import sys

from autolabel import cli as method_cli
from service import cli as service_cli
from service.cli import one_line_errors


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="autolabel", description="Label motion-capture markers.")
    commands = parser.add_subparsers(dest="command", required=True)
    method_cli.add_commands(commands)
    service_cli.add_commands(commands)
    add_worker_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    code = method_cli.run(args)
    # The process ends next: frozen, the objects numba made are not walked by the collections of
    # the interpreter's exit (0.15 s of `autolabel label`).
    gc.freeze()
    return code


def add_worker_commands(commands: argparse._SubParsersAction) -> None:
    """Register `worker` and `run` (the workers are imported only when they run)."""
    worker = commands.add_parser("worker", help="run the job worker pool")
    worker.add_argument("--concurrency", "-c", type=int, default=None,
                        help="worker processes (default: AUTOLABEL_WORKER_CONCURRENCY)")
    worker.set_defaults(handler=_worker)

    run = commands.add_parser("run", help="migrate, create the first admin key, then serve the "
                                          "API and a worker pool until Ctrl-C")
    run.add_argument("--concurrency", "-c", type=int, default=None,
                     help="worker processes (default: AUTOLABEL_WORKER_CONCURRENCY, 2)")
    run.set_defaults(handler=_run)


@one_line_errors
def _worker(args: argparse.Namespace) -> None:
    from service.db import require_current
    from service.logs import configure_logging
    from service.settings import Settings
    from worker.pool import run_pool

    settings = Settings()
    concurrency = args.concurrency or settings.worker_concurrency
    if concurrency < 1:
        raise ValueError("--concurrency must be at least 1")
    require_current(settings.database_url)
    configure_logging(settings.log_level)
    run_pool(settings, concurrency)


@one_line_errors
def _run(args: argparse.Namespace) -> None:
    """Migrate, make the first admin key if there is none, then serve and work until a signal."""
    import signal
    import subprocess
    import time

    from service.db import upgrade
    from service.settings import Settings

    settings = Settings()
    upgrade(settings.database_url)
    if first := _first_admin_key(settings):
        print(f"first admin key (shown once, keep it safe): {first}", flush=True)
    stopping = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda signum, _: stopping.append(signum))
    # Each child in its own process group: Ctrl-C reaches only this process, which stops them.
    command = [sys.executable, "-m", "console"]
    concurrency = str(args.concurrency or settings.worker_concurrency)
    children = [subprocess.Popen(argv, process_group=0)
                for argv in ([*command, "serve"], [*command, "worker", "-c", concurrency])]
    while not stopping and all(child.poll() is None for child in children):
        time.sleep(0.2)
    for child in children:
        if child.poll() is None:
            child.terminate()
    serve, worker = (child.wait() for child in children)
    if serve == -signal.SIGTERM:  # uvicorn shuts down, then re-raises the signal it caught
        serve = 0
    if not stopping or serve or worker:
        what = "stopped" if stopping else "a child process exited"
        raise RuntimeError(f"{what}: exit codes serve {serve}, worker {worker}")


def _first_admin_key(settings) -> str | None:
    """The secret of a new admin key if the settings' database has no key yet, else None."""
    from sqlalchemy import select

    from service.auth.models import ApiKey
    from service.auth.service import create_key
    from service.db import Database

    db = Database.of(settings)
    with db.transaction() as session:
        first = None if session.scalar(select(ApiKey.id).limit(1)) else \
            create_key(session, "first admin key", "admin")[1]
    db.dispose()
    return first
