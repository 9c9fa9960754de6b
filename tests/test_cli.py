"""The method's console commands, run as a lab engineer runs them."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from autolabel import read_trial, write_trial
from autolabel.simulate import score, simulate_capture


def autolabel(*args, cwd=None) -> subprocess.CompletedProcess:
    command = [sys.executable, "-c", "import sys; from console import main; sys.exit(main())", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def model_file(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "running.model"
    runs = [data / "hamner2013-running" / s / f"Run_{r}.trc" for s in ("subject01", "subject02", "subject03") for r in (3, 4)]
    result = autolabel("train", "--out", out, "--epochs", "30", *runs)
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stdout
    return out


def test_train_then_label_writes_c3d_and_report(model_file, data, tmp_path):
    trial = read_trial(data / "hamner2013-running" / "subject08" / "Run_2.trc")
    markers = [m for m in trial.labels]
    capture, truth = simulate_capture(trial, markers, heading=None, seed=2)
    capture_file = tmp_path / "capture.c3d"
    write_trial(capture_file, capture)
    out, report = tmp_path / "labelled.c3d", tmp_path / "report.json"
    result = autolabel("label", "--model", model_file, capture_file, "--out", out, "--report", report)
    assert result.returncode == 0, result.stderr
    labelled = read_trial(out)
    common = [m for m in labelled.labels if m in markers]
    truth = truth[:, [markers.index(m) for m in common]]
    assert score(labelled, truth, common)["correct"] >= 0.999
    content = json.loads(report.read_text())
    assert content["sections"] and set(content["markers"]) >= set(common)
    trc = tmp_path / "labelled.trc"
    assert autolabel("label", "--model", model_file, capture_file, "--out", trc).returncode == 0
    assert read_trial(trc).labels == labelled.labels[: len(content["markers"])]


def test_evaluate_prints_a_table_per_trial_and_overall(data):
    runs = data / "hamner2013-running"
    result = autolabel("evaluate", "--epochs", "10", "--train", runs / "subject01" / "Run_3.trc",
                       "--test", runs / "subject04" / "Run_3.trc", "--occlusion-rate", "0.5")
    assert result.returncode == 0, result.stderr
    labelling, gap_filling = result.stdout.strip().split("\n\n")
    lines = labelling.splitlines()
    assert lines[0].split() == ["trial", "samples", "correct", "wrong", "missing", "ends", "review", "flagged", "w<=m"]
    assert "Run_3.trc" in lines[1] and lines[-2].startswith("overall")
    assert 0 <= float(lines[-2].split()[2].rstrip("%")) <= 100
    rows = [line.split() for line in gap_filling.splitlines()[1:]]
    assert {(r[0], r[1]) for r in rows} >= {("0.30", "rigid"), ("0.30", "spline"), ("0.30", "chosen")}
    assert all(float(r[3]) > 0 for r in rows)


@pytest.mark.parametrize("problem", ["missing", "garbage", "model"])
def test_errors_are_one_line_naming_the_file(problem, tmp_path, model_file):
    bad = tmp_path / "broken.c3d"
    if problem == "garbage":
        bad.write_bytes(b"\x00" * 100)
    if problem == "model":
        args = ("label", "--model", bad, model_file, "--out", tmp_path / "x.c3d")
        bad.write_bytes(b"junk")
    else:
        args = ("train", "--out", tmp_path / "m.model", bad)
    result = autolabel(*args)
    assert result.returncode == 2
    assert "broken.c3d" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_usage_errors_exit_non_zero():
    result = autolabel("train", "--out", "x", "--grid", "3x2", "a.trc")
    assert result.returncode == 2 and "grid" in result.stderr
    assert np.isfinite(1.0)
