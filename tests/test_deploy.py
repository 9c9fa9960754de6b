"""The deployment: the compose file and Dockerfile against the CLI and the pins, and one API
with two worker commands on PostgreSQL, all started from the CLI, labelling a session."""
from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
import yaml

from autolabel import read_trial
from console import build_parser

ROOT = Path(__file__).resolve().parents[1]
SUBJECTS = ("subject01", "subject02", "subject03")


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_compose_services_run_real_commands(compose):
    services = compose["services"]
    assert set(services) == {"postgres", "migrate", "api", "worker"}
    handlers = {name: build_parser().parse_args(services[name]["command"][1:]).handler.__name__
                for name in ("migrate", "api", "worker")}
    assert handlers == {"migrate": "_db_upgrade", "api": "_serve", "worker": "_worker"}
    for name in ("migrate", "api", "worker"):
        service = services[name]
        assert service["command"][0] == "autolabel" and service["build"] == "."
        url = service["environment"]["AUTOLABEL_DATABASE_URL"]
        assert url.startswith("postgresql+psycopg://") and "@postgres:5432/" in url
        assert service["depends_on"]["postgres"]["condition"] == "service_healthy"
    for name in ("api", "worker"):
        assert services[name]["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
    assert services["migrate"]["restart"] == "no"
    assert "/api/v1/health" in " ".join(services["api"]["healthcheck"]["test"])
    assert "pg_isready" in " ".join(services["postgres"]["healthcheck"]["test"])
    (volume,) = services["postgres"]["volumes"]
    assert volume.split(":")[0] in compose["volumes"]
    worker = services["worker"]
    assert not {"container_name", "ports"} & set(worker), "--scale worker=N needs neither"
    assert worker["stop_grace_period"] == "45s", "longer than the workers' 30 s shutdown grace"


def test_the_image_installs_the_pins_of_make():
    dockerfile = (ROOT / "Dockerfile").read_text()
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^PIP_FLAGS := -c constraints.txt", makefile, re.M)
    assert re.match(r"(#.*\n)*FROM python:3\.11-slim\n", dockerfile)
    installs = re.findall(r"^RUN pip install (.*)$", dockerfile, re.M)
    assert installs and all(line.startswith("-c constraints.txt ") for line in installs)
    assert "--index-url https://download.pytorch.org/whl/cpu torch" in installs[0]
    assert "COPY constraints.txt ./" in dockerfile
    assert "constraints.txt" not in (ROOT / ".dockerignore").read_text()
    (user,) = re.findall(r"^USER (\S+)$", dockerfile, re.M)
    assert user not in ("root", "0")
    assert re.search(r"torch==\d", (ROOT / "constraints.txt").read_text())


def finished(client: httpx.Client, job_id: int):
    job = client.get(f"/jobs/{job_id}").json()
    return job if job["state"] in ("succeeded", "failed", "cancelled") else None


@pytest.mark.parametrize("database_url", ["postgresql"], indirect=True)
def test_an_api_and_two_worker_commands_on_postgresql(database_url, start_api_server, worker_pool,
                                                      api_keys, wait_for, data):
    running = data / "hamner2013-running"
    server = start_api_server(database_url)
    pools = [worker_pool(database_url, 1), worker_pool(database_url, 1)]
    api = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                       headers={"Authorization": f"Bearer {api_keys['admin']}"})
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    ms = api.post("/marker-sets", json={"name": "running", "labels": labels,
                                        "vertical_axis": "y"}).json()
    files = [("files", (f"{s}.trc", (running / s / "Run_3.trc").read_bytes())) for s in SUBJECTS]
    assert api.post(f"/marker-sets/{ms['id']}/trials", files=files,
                    data={"subjects": list(SUBJECTS)}).status_code == 201
    train = api.post(f"/marker-sets/{ms['id']}/models",
                     json={"params": {"epochs": 8, "seed": 1}, "cross_validate": False}).json()
    assert wait_for(lambda: finished(api, train["id"]), 300, interval=1)["state"] == "succeeded"

    captures = [("files", (f"run{r}.trc", (running / "subject08" / f"Run_{r}.trc").read_bytes()))
                for r in (3, 4)]
    session = api.post(f"/marker-sets/{ms['id']}/sessions", files=captures,
                       data={"name": "tuesday"}).json()
    jobs = [wait_for(lambda: finished(api, c["job"]["id"]), 120, interval=0.5)
            for c in session["captures"]]
    assert [job["state"] for job in jobs] == ["succeeded", "succeeded"]
    for capture in session["captures"]:
        labelled = read_trial("labelled.c3d", api.get(f"/captures/{capture['id']}/labelled.c3d").content)
        assert labelled.labels[:len(labels)] == labels
    assert api.get("/health").json()["workers"] == 2

    metrics = httpx.get(f"{server.url}/metrics", headers=api.headers, timeout=10).text
    assert 'autolabel_jobs{kind="label",state="succeeded"} 2.0' in metrics
    assert 'autolabel_job_duration_seconds_count{kind="train"} 1.0' in metrics
    frames = sum(c["frames"] for c in session["captures"])
    assert f"autolabel_labelled_frames_total {frames}.0" in metrics

    assert [pool.stop() for pool in pools] == [0, 0]
    logs = "".join(pool.log() for pool in pools)
    for job in (train, *jobs):
        lines = [line for line in logs.splitlines() if f"job {job['id']} " in line]
        assert lines and all(f" job={job['id']} kind={job['kind']}:" in line for line in lines)
    api.close()


def test_metrics_are_read_from_the_job_table(db):
    from datetime import timedelta

    from prometheus_client import generate_latest
    from prometheus_client.registry import CollectorRegistry

    from service.db import utcnow
    from service.jobs.models import Job
    from service.metrics import DatabaseCollector

    start = utcnow()
    with db.transaction() as session:
        for seconds in (0.3, 2, 100):
            session.add(Job(kind="label", state="succeeded", started_at=start,
                            finished_at=start + timedelta(seconds=seconds)))
        session.add_all([Job(kind="label", state="failed"), Job(kind="label", state="queued"),
                         Job(kind="train", state="running", started_at=start)])
    with db.transaction() as session:
        registry = CollectorRegistry()
        registry.register(DatabaseCollector(session))
        text = generate_latest(registry).decode()
    expected = [
        'autolabel_jobs{kind="label",state="succeeded"} 3.0',
        'autolabel_jobs{kind="label",state="queued"} 1.0',
        'autolabel_jobs{kind="label",state="scheduled"} 0.0',
        'autolabel_jobs{kind="train",state="running"} 1.0',
        'autolabel_job_failures_total{kind="label"} 1.0',
        'autolabel_job_failures_total{kind="train"} 0.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="0.1"} 0.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="0.5"} 1.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="5.0"} 2.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="60.0"} 2.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="300.0"} 3.0',
        'autolabel_job_duration_seconds_bucket{kind="label",le="+Inf"} 3.0',
        'autolabel_job_duration_seconds_count{kind="label"} 3.0',
        "autolabel_labelled_frames_total 0.0",
    ]
    assert [line for line in expected if line not in text] == [], text
    total = float(re.search(r'_duration_seconds_sum\{kind="label"\} (\S+)', text).group(1))
    assert total == pytest.approx(102.3, abs=0.01)
    assert 'kind="train",le=' not in text, "a running job has no duration yet"


def test_the_readme_names_every_setting_compose_passes_on(compose):
    """The README said every setting could go in `.env`, and called compose's host port
    AUTOLABEL_PORT, the port `autolabel serve` listens on."""
    readme = (ROOT / "README.md").read_text()
    deploy = readme[readme.index("## Deploy"):readme.index("## Web UI")]
    passed = set(re.findall(r"\$\{(\w+)", (ROOT / "docker-compose.yml").read_text()))
    assert {"POSTGRES_PASSWORD", "AUTOLABEL_WORKER_CONCURRENCY"} <= passed
    assert [name for name in passed if f"`{name}`" not in deploy] == []
    settings = {name for service in compose["services"].values() for name in service.get("environment", {})}
    for name in passed - {"POSTGRES_PASSWORD"}:  # a setting keeps its name; others are compose's own
        assert (name in settings) == name.startswith("AUTOLABEL_"), name
