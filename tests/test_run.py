"""The README's two commands from a clean clone: `make run` comes up and Ctrl-C stops it all."""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _processes() -> dict[int, tuple[int, int]]:
    """Every process: pid -> (parent pid, process group)."""
    ps = subprocess.run(["ps", "-eo", "pid=,ppid=,pgid="], capture_output=True, text=True).stdout
    return {pid: (ppid, pgid) for pid, ppid, pgid in (map(int, l.split()) for l in ps.splitlines())}


def _descendants(root: int) -> dict[int, int]:
    """The processes below `root`: pid -> process group."""
    table, found, frontier = _processes(), {}, [root]
    while frontier:
        parent = frontier.pop()
        for pid, (ppid, pgid) in table.items():
            if ppid == parent:
                found[pid] = pgid
                frontier.append(pid)
    return found


def test_make_run_from_a_clean_clone(tmp_path):
    clone = tmp_path / "autolabel"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    assert subprocess.run(["make", "-n", "test"], cwd=clone, capture_output=True).returncode == 0

    # The clone makes its own .venv (about a minute from the wheels and pip cache on disk);
    # a port of its own keeps it clear of anything else on 8000.
    port = _free_port()
    env = {**os.environ, "AUTOLABEL_PORT": str(port)}
    env.pop("VIRTUAL_ENV", None)
    log = tmp_path / "make-run.log"
    with open(log, "wb") as out:
        make = subprocess.Popen(["make", "run"], cwd=clone, env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while True:  # up, with both workers seen
            assert make.poll() is None, f"make run exited:\n{log.read_text()}"
            assert time.monotonic() < deadline, f"not healthy within 300s:\n{log.read_text()}"
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=2)
                if health.status_code == 200 and health.json()["workers"] == 2:
                    break
            except httpx.TransportError:
                pass
            time.sleep(1)
        assert (clone / ".venv" / "bin" / "autolabel").exists()
        assert (clone / "data" / "autolabel.db").exists()
        (key,) = [line.split()[-1] for line in log.read_text().splitlines()
                  if line.startswith("first admin key")]
        keys = httpx.get(f"http://127.0.0.1:{port}/api/v1/keys",
                         headers={"Authorization": f"Bearer {key}"}, timeout=10)
        assert keys.status_code == 200 and keys.json()["total"] == 1
        tree = _descendants(make.pid)  # make, autolabel run, serve, the pool and its workers
        assert len(tree) >= 5 and len(set(tree.values())) >= 3, tree
        os.killpg(make.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the foreground group
        make.wait(60)
        deadline = time.monotonic() + 30
        while set(tree) & set(_processes()) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not set(tree) & set(_processes()), "every process stops"
    finally:
        for pgid in {make.pid, *_descendants(make.pid).values()}:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pgid, signal.SIGKILL)
    text = log.read_text()
    assert "Finished server process" in text and "stopping 2 worker processes" in text
    assert text.count("stopped") >= 2 and "killing it" not in text and "Traceback" not in text
    assert "error" not in text.lower().replace("uvicorn.error", ""), text
