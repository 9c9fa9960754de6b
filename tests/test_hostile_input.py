"""Hostile files at upload (issue 14, defects 2 and 3): a real uvicorn on SQLite and PostgreSQL
answers 422 naming the file and the value, stores nothing, and does not grow with the file's
declared size."""
from __future__ import annotations

import re
import struct
from pathlib import Path

import httpx
import numpy as np

from autolabel import Trial, trial_bytes
from autolabel.c3dio import _records
from test_io import trc_text


def trc(labels: list[str], rows: int, rate: str = "100", cell: str = "500") -> bytes:
    """A TRC file of `rows` frames of `labels`, every coordinate `cell` but the first one's 1."""
    body = [f"{f}\t{(f - 1) / 100}\t1\t2\t3" + f"\t{cell}" * (3 * min(len(labels), 5) - 3) for f in range(1, rows + 1)]
    return trc_text(labels, body, rate)


def c3d_at_rate(rate: float) -> bytes:
    """A float C3D file of 3 points whose header and POINT:RATE say `rate`."""
    data = trial_bytes(Trial(["A", "B", "C"], np.ones((10, 3, 3)), rate=100.0, name="x.c3d"), "c3d")
    records = _records(data)[1]
    point = next(-group for _, _, group, name, _ in records if name == "POINT")
    field = next(f for _, f, group, name, _ in records if (group, name) == (point, "RATE"))
    out = bytearray(data)
    struct.pack_into("<f", out, 20, rate)
    struct.pack_into("<f", out, field + 4 + data[field + 3], rate)
    return bytes(out)


MANY_POINTS = [f"*{i}" for i in range(10_000)]
BAD_FILES = {  # name: (content, what the 422 must say)
    "labels.trc": (trc([f"M{i}" for i in range(100_000)], 100), "100,000 points per frame"),
    "rate0.trc": (trc(["A", "B", "C"], 10, rate="0"), "rate 0.0 Hz"),
    "rate-100.trc": (trc(["A", "B", "C"], 10, rate="-100"), "rate -100.0 Hz"),
    "rateinf.trc": (trc(["A", "B", "C"], 10, rate="inf"), "rate inf Hz"),
    "ratenan.trc": (trc(["A", "B", "C"], 10, rate="nan"), "rate nan Hz"),
    "rateinf.c3d": (c3d_at_rate(float("inf")), "rate inf Hz"),
    "coordinates.trc": (trc(["A", "B", "C"], 10, cell="inf"), "coordinate inf of 'B' in frame 1 is beyond"),
    "points.c3d": (trial_bytes(Trial(MANY_POINTS, np.ones((5, 10_000, 3)), rate=100.0), "c3d"),
                   "10,000 points per frame"),
    "frames.trc": (trc(["A", "B", "C"], 501), "501 frames, more than the limit of 500"),  # the setting's
    "metres.trc": (trc(["A", "B", "C"], 10, cell="0.5"), "the points span only 2.5 mm: values in metres"),
}


def _peak_rss_kb(pid: int) -> int:
    return int(re.search(r"VmHWM:\s+(\d+)", Path(f"/proc/{pid}/status").read_text()).group(1))


def test_bad_files_get_422_at_upload_naming_the_file_and_the_value(database_url, start_api_server, api_keys):
    server = start_api_server(database_url, AUTOLABEL_CAPTURE_LIMITS='{"max_frames": 500}')
    clients = {role: httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                                  headers={"Authorization": f"Bearer {api_keys[role]}"})
               for role in ("admin", "operator")}
    operator = clients["operator"]
    response = clients["admin"].post("/marker-sets", json={"name": "ab", "labels": ["A", "B", "C"]})
    assert response.status_code == 201, response.text
    ms = response.json()
    uploads = {f"/marker-sets/{ms['id']}/sessions?when=nightly": {"name": "hostile"},
               f"/marker-sets/{ms['id']}/trials": {}}
    Path(f"/proc/{server.process.pid}/clear_refs").write_text("5")  # its peak resident size from now
    resident = _peak_rss_kb(server.process.pid)
    for name, (content, says) in BAD_FILES.items():
        for url, form in uploads.items():
            response = operator.post(url, files=[("files", (name, content, "application/octet-stream"))], data=form)
            assert response.status_code == 422, (name, url, response.text)
            assert response.headers["content-type"] == "application/problem+json"
            problem = response.json()
            assert problem["errors"][0]["file"] == name and f"{name}: " in problem["detail"], problem
            assert says in problem["errors"][0]["message"], problem
    grown = (_peak_rss_kb(server.process.pid) - resident) / 1024
    assert grown < 100, f"the API grew by {grown:.0f} MB reading the bad files"

    for url in (f"/marker-sets/{ms['id']}/sessions", f"/marker-sets/{ms['id']}/trials"):
        assert operator.get(url).json()["total"] == 0, url
    good = ("files", ("good.trc", trc(["A", "B", "C"], 500), "text/plain"))
    for url, form in uploads.items():
        response = operator.post(url, files=[good], data=form)
        assert response.status_code == 201, response.text
    for client in clients.values():
        client.close()
