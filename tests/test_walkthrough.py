"""The README's curl walk-through and Python client, run against a real server and workers."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from autolabel import read_trial

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_block(info: str) -> str:
    """The README's one fenced block opened with ```<info>."""
    (block,) = re.findall(rf"^```{info}\n(.*?)^```$", README.read_text(), re.M | re.S)
    return block


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_readme_walkthrough(database_url, start_api_server, worker_pool, api_keys, data,
                                tmp_path):
    server = start_api_server(database_url)
    worker_pool(database_url, 2)
    env = {**os.environ, "AUTOLABEL_URL": server.url, "AUTOLABEL_KEY": api_keys["admin"],
           "DATA": str(data)}
    script = "set -euo pipefail\n" + readme_block("sh walkthrough") + readme_block("sh review")
    done = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}"
    assert re.search(r"job \d+: succeeded\n.*\n.*job \d+: succeeded", done.stdout), done.stdout
    promoted = re.search(r'^\{"id":\d+,"file_name":"Run_3.labelled.c3d","subject":"subject08"\}$', done.stdout, re.M)
    assert promoted and '"edits":4,' in done.stdout, done.stdout  # the review block's correction, promoted

    labels = read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc").labels
    labelled = read_trial(tmp_path / "labelled.c3d")
    assert labelled.labels[:len(labels)] == labels and labelled.points.shape[0] > 300

    headers = {"Authorization": f"Bearer {api_keys['reader']}"}
    assert httpx.get(f"{server.url}/metrics", timeout=10).status_code == 401
    metrics = httpx.get(f"{server.url}/metrics", headers=headers, timeout=10)
    assert metrics.headers["content-type"].startswith("text/plain")
    text = metrics.text
    assert re.search(rf"^autolabel_labelled_frames_total {labelled.points.shape[0]}\.0$", text, re.M), text
    for kind in ("train", "label"):
        assert f'autolabel_jobs{{kind="{kind}",state="succeeded"}} 1.0' in text, text
        assert f'autolabel_jobs{{kind="{kind}",state="queued"}} 0.0' in text
        assert f'autolabel_job_failures_total{{kind="{kind}"}} 0.0' in text
        assert f'autolabel_job_duration_seconds_count{{kind="{kind}"}} 1.0' in text
        assert f'autolabel_job_duration_seconds_bucket{{kind="{kind}",le="+Inf"}} 1.0' in text
    client = subprocess.run([sys.executable, "-c", readme_block("python client")], cwd=tmp_path,
                            env=env, capture_output=True, text=True, timeout=600)
    assert client.returncode == 0, f"{client.stdout}\n{client.stderr}"
    assert read_trial(tmp_path / "labelled-python.c3d").labels[:len(labels)] == labels

    seconds = float(re.search(r'^autolabel_job_duration_seconds_sum\{kind="train"\} (\S+)$', text,
                              re.M).group(1))
    assert 0.5 < seconds < 600, "training took a real, positive time"
