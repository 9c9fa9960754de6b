"""The API's boundary under hostile but fair use (issue 14, defects 7-9; issue 15, the session's
queries): a real uvicorn on SQLite and PostgreSQL."""
from __future__ import annotations

import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from urllib.parse import quote

import httpx
import numpy as np
import pytest
from sqlalchemy import event

from autolabel import read_trial
from service.blobs import service as blobs
from service.registry import service as registry
from service.sessions.models import Capture, LabellingResult
from service.sessions.service import label_capture


@pytest.fixture
def walking(data):
    """A short labelled walking trial (259 KB, 52 markers)."""
    return data / "schreiber2019-walking" / "2014001" / "2014001_C5_01.c3d"


def upload(path, name=None):
    return ("files", (name or path.name, path.read_bytes(), "application/octet-stream"))


def marker_set(client, labels, name="walking") -> dict:
    response = client.post("/marker-sets", json={"name": name, "labels": labels})
    assert response.status_code == 201, response.text
    return response.json()


def nightly_session(client, marker_set_id, files) -> dict:
    response = client.post(f"/marker-sets/{marker_set_id}/sessions?when=nightly", files=files,
                           data={"name": "session"})
    assert response.status_code == 201, response.text
    return response.json()


def store_result(db, capture_id: int, report: dict) -> None:
    """A labelling result as a worker saves one, with a stand-in model: the labelled file is the
    capture itself, and the capture's label job is the result's."""
    with db.transaction() as session:
        capture = session.get(Capture, capture_id)
        marker_set_id = capture.session.marker_set_id
        version = registry.resolve(session, marker_set_id, registry.PRODUCTION) or \
            registry.create_version(session, marker_set_id, params={}, library_versions={},
                                    dataset=[], metrics={},
                                    artifact_sha256=blobs.store_bytes(session, b"model").sha256)
        job = label_capture(session, capture, version.id)
        session.add(LabellingResult(capture_id=capture.id, model_version_id=version.id, job_id=job.id,
                                    labelled_sha256=capture.blob_sha256, report=report))


def report_of(path) -> dict:
    """A report for the trial at `path` whose first section has no trusted seed."""
    trial = read_trial(path)
    counts = (~np.isnan(trial.points).any(axis=2)).sum(axis=1).tolist()
    half = trial.n_frames // 2
    return {"frames": trial.n_frames, "point_counts": counts,
            "sections": [{"start": 0, "stop": half, "seed": None},
                         {"start": half, "stop": trial.n_frames, "seed": half + 1}]}


def test_downloads_of_a_capture_with_an_unseeded_section_and_a_non_latin1_name(api, db, walking):
    """Defect 7: the marker-count plot draws sections without a seed; the labelled C3D's name
    goes out as RFC 6266 `filename*`, with an ASCII `filename` beside it."""
    admin, reader = api("admin"), api("reader")
    ms = marker_set(admin, read_trial(walking).labels)
    (capture,) = nightly_session(api("operator"), ms["id"], [upload(walking, "läuf_日本.c3d")])["captures"]
    store_result(db, capture["id"], report_of(walking))

    plot = reader.get(f"/captures/{capture['id']}/marker-count.png")
    assert plot.status_code == 200, plot.text
    assert plot.content[:8] == b"\x89PNG\r\n\x1a\n"
    download = reader.get(f"/captures/{capture['id']}/labelled.c3d")
    assert download.status_code == 200, download.text
    assert download.content == walking.read_bytes()
    disposition = download.headers["content-disposition"]
    assert disposition.isascii()
    assert f"filename*=UTF-8''{quote('läuf_日本.labelled.c3d')}" in disposition
    assert 'filename="l_uf___.labelled.c3d"' in disposition


def test_concurrent_uploads_of_one_trial_and_creates_of_one_name(api, walking):
    """Defect 8: 16 simultaneous uploads of the same trial give the one trial; 10 simultaneous
    creates of one marker-set name give one 201 and 409s; none is a 500."""
    admin, operator = api("admin"), api("operator")
    labels = read_trial(walking).labels
    first, second = marker_set(admin, labels, "first"), marker_set(admin, labels, "second")
    # the file is stored already, so that every upload goes straight to the trial row
    assert operator.post(f"/marker-sets/{first['id']}/trials", files=[upload(walking)]).status_code == 201

    def at_once(n, request):
        start = threading.Barrier(n)

        def run(_):
            start.wait()
            return request()

        with ThreadPoolExecutor(n) as pool:
            return list(pool.map(run, range(n)))

    trials = at_once(16, lambda: operator.post(f"/marker-sets/{second['id']}/trials",
                                               files=[upload(walking)]))
    assert [r.status_code for r in trials] == [201] * 16, [r.text for r in trials if r.status_code != 201]
    assert len({r.json()[0]["id"] for r in trials}) == 1
    assert operator.get(f"/marker-sets/{second['id']}/trials").json()["total"] == 1

    body = {"name": "raced", "labels": labels}
    created = at_once(10, lambda: admin.post("/marker-sets", json=body))
    codes = sorted(r.status_code for r in created)
    assert codes == [201] + [409] * 9, [r.text for r in created]
    assert all("raced" in r.json()["detail"] for r in created if r.status_code == 409)
    assert [m["name"] for m in admin.get("/marker-sets").json()["items"]].count("raced") == 1


def _answer_to_a_partial_upload(url: str, path: str, headers: dict[str, str]) -> bytes:
    """Send the head of a 200 MB multipart upload and 64 KiB of its body, then wait up to 10 s
    for the answer (the status line and headers)."""
    host, port = url.removeprefix("http://").split(":")
    head = "".join(f"{k}: {v}\r\n" for k, v in {
        "Host": host, "Content-Type": "multipart/form-data; boundary=b", "Content-Length": "200000000",
        **headers}.items())
    with socket.create_connection((host, int(port))) as connection:
        connection.sendall(f"POST /api/v1{path} HTTP/1.1\r\n{head}\r\n".encode())
        connection.sendall(b"--b\r\nContent-Disposition: form-data; name=files; filename=x.c3d\r\n\r\n")
        connection.sendall(b"\x00" * 65536)
        connection.settimeout(10)
        answer = b""
        try:
            while b"\r\n\r\n" not in answer and (part := connection.recv(65536)):
                answer += part
        except TimeoutError:
            pass
        return answer


def test_an_upload_without_a_valid_key_is_refused_before_its_body(api_server, api):
    """Defect 9a: the key is checked before the body is read, so a 200 MB upload without a
    valid key gets its 401 after 64 KiB."""
    ms = marker_set(api("admin"), ["A", "B", "C"])
    for path in (f"/marker-sets/{ms['id']}/trials", f"/marker-sets/{ms['id']}/sessions"):
        for headers in ({}, {"Authorization": "Bearer al_unknown"}):
            answer = _answer_to_a_partial_upload(api_server.url, path, headers)
            assert answer.startswith(b"HTTP/1.1 401 "), (path, headers, answer)
            assert b"application/problem+json" in answer


def test_a_chunked_upload_over_the_limit_is_a_problem_of_its_type(database_url, start_api_server,
                                                                 api_keys, walking):
    """Defect 9b: a body without Content-Length that passes the limit gets the same 413 problem
    as one that declares its length."""
    server = start_api_server(database_url, AUTOLABEL_MAX_UPLOAD_BYTES="100000")
    headers = {"Authorization": f"Bearer {api_keys['operator']}"}
    url = f"{server.url}/api/v1/marker-sets/1/trials"
    data = walking.read_bytes()

    def chunked():
        for start in range(0, len(data), 16384):
            yield data[start:start + 16384]

    declared = httpx.post(url, content=data, headers=headers, timeout=30)
    streamed = httpx.post(url, content=chunked(), timeout=30,
                          headers={**headers, "Content-Type": "multipart/form-data; boundary=b"})
    assert "content-length" not in streamed.request.headers
    for response in (declared, streamed):
        assert response.status_code == 413
        assert response.headers["content-type"] == "application/problem+json"
        assert response.json()["type"] == "urn:autolabel:problem:too-large"
        assert "100,000 bytes" in response.json()["detail"]


def test_labels_are_stripped_as_the_file_readers_strip_them(api, walking):
    """Defect 9c: a marker set's labels and links lose leading and trailing spaces, so files
    match them; labels that are equal once stripped, or blank, are refused."""
    admin, operator = api("admin"), api("operator")
    labels = read_trial(walking).labels
    body = {"name": "spaced", "labels": [f" {label}\t" for label in labels],
            "links": [[f"{labels[0]} ", f" {labels[1]}"]]}
    ms = admin.post("/marker-sets", json=body)
    assert ms.status_code == 201, ms.text
    assert (ms.json()["labels"], ms.json()["links"]) == (labels, [labels[:2]])
    trials = operator.post(f"/marker-sets/{ms.json()['id']}/trials", files=[upload(walking)])
    assert trials.status_code == 201 and trials.json()[0]["labels_missing"] == [], trials.text
    for bad in (["A", "A ", "B"], ["A", " ", "B"]):
        response = admin.post("/marker-sets", json={"name": "bad", "labels": bad})
        assert response.status_code == 422, response.text


@pytest.fixture
def counted_server(database_url):
    """The app in this process behind a real uvicorn, and the SQL statements it executes."""
    import uvicorn

    from service.app import create_app
    from service.settings import Settings

    app = create_app(Settings(database_url=database_url))
    statements: list[str] = []
    event.listen(app.state.db.engine, "before_cursor_execute",
                 lambda conn, cursor, statement, *rest: statements.append(statement))
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "uvicorn did not start"
    yield f"http://127.0.0.1:{port}/api/v1", app.state.db, statements
    server.should_exit = True
    thread.join(30)


def test_a_sessions_queries_do_not_grow_with_its_captures(counted_server, walking):
    """Issue 15: `GET /sessions/{id}` reads a session of 1 or of 10 labelled captures with the
    same number of SQL statements."""
    from service.auth.service import create_key

    url, db, statements = counted_server
    with db.transaction() as session:
        secret = create_key(session, "test", "admin")[1]
    client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {secret}"}, timeout=60)
    ms = marker_set(client, read_trial(walking).labels)
    counts, selects = {}, {}
    for n in (1, 10):
        lab_session = nightly_session(client, ms["id"], [upload(walking, f"{i}.c3d") for i in range(n)])
        for capture in lab_session["captures"]:
            store_result(db, capture["id"], report_of(walking))
        statements.clear()
        shown = client.get(f"/sessions/{lab_session['id']}")
        counts[n] = len(statements)
        selects[n] = sum(statement.lstrip().upper().startswith("SELECT") for statement in statements)
        assert shown.status_code == 200
        assert [c["result"]["version"] for c in shown.json()["captures"]] == [1] * n
        assert {c["state"] for c in shown.json()["captures"]} == {"queued"}
    client.close()
    print(f"SQL statements per GET /sessions/{{id}} ({db.engine.dialect.name}), by captures: "
          f"{counts}, of which SELECT: {selects}")
    assert counts[10] == counts[1], counts
