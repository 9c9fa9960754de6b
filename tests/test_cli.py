"""The method's console commands, run as a lab engineer runs them."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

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


def test_a_trial_in_metres_whose_header_says_mm_is_refused(model_file, data, tmp_path):
    """It was labelled as "0.0 % of samples labelled" (exit 0) and trained on."""
    run = read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc")
    metres = tmp_path / "RUN.trc"
    write_trial(metres, dataclasses.replace(run, points=run.points / 1000))
    for args in (("train", "--out", tmp_path / "m.model", metres),
                 ("label", "--model", model_file, metres, "--out", tmp_path / "x.c3d")):
        result = autolabel(*args)
        assert result.returncode == 2, result.stderr
        assert f"error: {metres}: the points span only 1." in result.stderr and "(set Units to m)" in result.stderr
    assert not (tmp_path / "m.model").exists() and not (tmp_path / "x.c3d").exists()


def test_output_folders_are_checked_before_any_work(tmp_path):
    """Training ran to the end before `--out` failed; `label` left its C3D when `--report` failed."""
    junk = tmp_path / "junk.model"
    junk.write_bytes(b"junk")
    result = autolabel("train", "--out", "/nonexist/m.model", tmp_path / "absent.trc")  # no trial is read
    assert result.returncode == 2 and "error: --out /nonexist/m.model: no such folder /nonexist\n" in result.stderr
    half = tmp_path / "half.c3d"
    result = autolabel("label", "--model", junk, tmp_path / "absent.trc", "--out", half, "--report", "/nonexist/r.json")
    assert result.returncode == 2 and "error: --report /nonexist/r.json: no such folder /nonexist\n" in result.stderr
    assert not half.exists()
    result = autolabel("label", "--model", junk, tmp_path / "absent.trc", "--out", tmp_path)
    assert result.returncode == 2 and f"error: --out {tmp_path}: a folder, not a file\n" in result.stderr


def test_an_output_whose_writing_fails_leaves_no_other_output(model_file, data, tmp_path):
    capture = tmp_path / "capture.trc"
    write_trial(capture, read_trial(data / "hamner2013-running" / "subject08" / "Run_2.trc"))
    out = tmp_path / "labelled.c3d"
    result = autolabel("label", "--model", model_file, capture, "--out", out, "--report", "/dev/full")
    assert result.returncode == 2 and "No space left on device" in result.stderr
    assert not out.exists() and capture.exists() and Path("/dev/full").exists()


def test_an_output_never_replaces_an_input_or_another_output(tmp_path):
    capture = tmp_path / "X.trc"
    capture.write_bytes(b"the raw capture")
    junk = tmp_path / "junk.model"
    junk.write_bytes(b"junk")
    result = autolabel("label", "--model", junk, capture, "--out", "X.trc", cwd=tmp_path)
    assert result.returncode == 2 and f"error: --out X.trc: the same file as {capture} " in result.stderr
    result = autolabel("train", "--out", "./X.trc", capture, cwd=tmp_path)
    assert result.returncode == 2 and f"error: --out ./X.trc: the same file as {capture} " in result.stderr
    assert capture.read_bytes() == b"the raw capture"
    result = autolabel("label", "--model", junk, capture, "--out", "same", "--report", "../" + tmp_path.name + "/same",
                       cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert f"error: --report ../{tmp_path.name}/same: the same file as --out same " in result.stderr
    assert not (tmp_path / "same").exists()


def test_missing_files_are_named_as_given(tmp_path):
    (tmp_path / "sub").mkdir()
    result = autolabel("label", "--model", "nope.model", "sub/x.trc", "--out", "x.c3d", cwd=tmp_path)
    assert result.returncode == 2 and result.stderr == "autolabel: error: nope.model: no such file\n"
    result = autolabel("train", "--out", "m.model", "sub/absent.trc", cwd=tmp_path)
    assert result.returncode == 2 and result.stderr == "autolabel: error: sub/absent.trc: no such file\n"
