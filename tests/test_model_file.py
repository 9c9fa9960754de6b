"""Model files (npz, read without torch), the parameter spec, and the processes that never import torch."""
from __future__ import annotations

import dataclasses
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autolabel import LabelOptions, Labeller, ModelFileError, NotFittedError, ParameterError, read_trial, write_trial
from autolabel.params import TrainingParams
from autolabel.simulate import simulate_capture


@pytest.fixture(scope="module")
def small(data):
    """A small, briefly trained model and a simulated capture with occlusions and ghosts."""
    runs = data / "hamner2013-running"
    trials = [read_trial(runs / s / "Run_3.trc") for s in ("subject01", "subject02")]
    model = Labeller(hidden=(32,), epochs=2, seed=3).fit(trials)
    capture, _ = simulate_capture(read_trial(runs / "subject04" / "Run_3.trc"), model.markers_,
                                  occlusion_rate=0.5, ghost_rate=0.3, heading=None, seed=1)
    return model, capture


def test_a_saved_and_reloaded_model_labels_bit_for_bit_as_before(small, tmp_path):
    model, capture = small
    before, report = model.label(capture)
    path = tmp_path / "running.model"
    model.save(path)
    again = Labeller.load(path)
    after, again_report = again.label(capture)
    assert again.get_params() == model.get_params() and again.markers_ == model.markers_
    assert again.metrics_ == model.metrics_ and again.versions_ == model.versions_
    assert after.labels == before.labels and np.array_equal(after.filled, before.filled)
    assert np.array_equal(after.points, before.points, equal_nan=True)
    assert again_report == report
    with np.load(path, allow_pickle=False) as npz:  # plain arrays, no pickle
        assert {"meta", "weight_0", "bias_1", "reference_shape"} <= set(npz.files)


def capture_box_format(model: Labeller) -> bytes:
    """`model` saved as format 2 did, before the subject-sized sensor box: no `box` array."""
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files if key != "box"}
    meta = json.loads(str(arrays.pop("meta")))
    older = io.BytesIO()
    np.savez(older, meta=np.array(json.dumps({**meta, "format": "autolabel-model/2"})), **arrays)
    return older.getvalue()


def test_a_model_file_of_the_capture_box_format_is_refused_with_how_to_retrain(small, tmp_path):
    """Files saved before the subject-sized sensor box (format 2) hold a network trained in
    each trial's own box, which labelling no longer gives it."""
    path = tmp_path / "older.model"
    path.write_bytes(capture_box_format(small[0]))
    with pytest.raises(ModelFileError, match="older.model.*autolabel-model/2.*train the model again"):
        Labeller.load(path)


def test_a_torch_model_file_of_the_old_format_is_refused_with_how_to_retrain(tmp_path):
    import torch

    old = tmp_path / "old.model"
    torch.save({"format": "autolabel-model/1", "params": {}, "weights": {"w": torch.zeros(2)}}, old)
    with pytest.raises(ModelFileError, match="old.model.*autolabel-model/1.*train the model again"):
        Labeller.load(old)


@pytest.mark.parametrize("content", [b"not a model", b"PK\x03\x04broken zip", b""])
def test_a_file_that_is_not_a_model_is_a_clear_error(content):
    file = io.BytesIO(content)
    file.name = "model.bin"
    with pytest.raises(ModelFileError, match="model.bin"):
        Labeller.load(file)


def test_an_unfitted_labeller_says_so(small):
    _, capture = small
    with pytest.raises(NotFittedError, match="not trained"):
        Labeller().label(capture)
    with pytest.raises(NotFittedError):
        Labeller().save(io.BytesIO())


def test_parameters_are_keyword_only_and_checked_in_fit(small):
    with pytest.raises(TypeError):
        Labeller(None, 1)
    with pytest.raises(TypeError):
        Labeller(max_gap=0.3)  # a labelling option, not a training parameter
    for bad, name in [({"epochs": 0}, "epochs"), ({"grid": (3, 2)}, "grid"), ({"learning_rate": 2.0}, "learning_rate"),
                      ({"hidden": (64, 0)}, "hidden"), ({"vertical": 3}, "vertical"), ({"seed": 1.5}, "seed")]:
        with pytest.raises(ParameterError, match=name):
            Labeller(**bad).fit([])
    with pytest.raises(ParameterError, match="min_confidence"):
        LabelOptions(min_confidence=1.5)


def test_the_api_schema_and_the_command_line_derive_from_the_spec():
    from autolabel.cli import CUSTOM
    from service.registry.schemas import TrainParams

    declared = {f.name for f in dataclasses.fields(TrainingParams)}
    assert set(TrainParams.model_fields) == declared - {"markers", "vertical"}
    assert TrainParams.model_json_schema()["properties"]["grid"]["anyOf"][0]["items"]["maximum"] == 16
    train = _run("-c", "import sys; from console import main; sys.exit(main())", "train", "--help")
    options = {f"--{name.replace('_', '-')}" for name in declared - CUSTOM}
    assert all(option in train.stdout for option in options)
    label = _run("-c", "import sys; from console import main; sys.exit(main())", "label", "--help")
    assert all(f"--{f.name.replace('_', '-')}" in label.stdout for f in dataclasses.fields(LabelOptions))
    bad = _run("-c", "import sys; from console import main; sys.exit(main())", "train", "--out", "m", "--epochs", "0",
               "a.trc")
    assert bad.returncode == 2 and "epochs: must be >= 1" in bad.stderr


def _run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, env=env)


def _modules(importtime_stderr: str) -> set[str]:
    """Modules named by `python -X importtime`'s lines."""
    return {line.rsplit("|", 1)[1].strip() for line in importtime_stderr.splitlines()
            if line.startswith("import time:") and "|" in line}


def _imported(importtime_stderr: str) -> set[str]:
    """Top-level packages named by `python -X importtime`'s lines."""
    return {name.split(".")[0] for name in _modules(importtime_stderr)}


def test_labelling_and_the_command_line_never_import_torch(small, tmp_path):
    model, capture = small
    model.save(tmp_path / "m.model")
    write_trial(tmp_path / "capture.c3d", capture)
    console = "import sys; from console import main; sys.exit(main())"
    label = _run("-X", "importtime", "-c", console, "label", "--model", str(tmp_path / "m.model"),
                 str(tmp_path / "capture.c3d"), "--out", str(tmp_path / "out.c3d"), "--min-confidence", "0.1")
    assert label.returncode == 0 and (tmp_path / "out.c3d").exists(), label.stderr[-2000:]
    labelling = _imported(label.stderr)
    assert "autolabel" in labelling and "numba" in labelling and "torch" not in labelling
    assert "scipy.linalg" not in _modules(label.stderr)  # numba's check for BLAS, answered by autolabel.jit
    env = {**__import__("os").environ, "AUTOLABEL_DATABASE_URL": f"sqlite:///{tmp_path / 'keys.db'}"}
    assert _run("-c", console, "db", "upgrade", env=env).returncode == 0
    keys = _run("-X", "importtime", "-c", console, "keys", "list", env=env)
    assert keys.returncode == 0, keys.stderr[-2000:]
    assert not {"torch", "numba", "scipy", "numpy", "alembic"} & _imported(keys.stderr)


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_api_process_parses_uploads_without_torch_or_numba(api, api_server, data):
    """The real server, after parsing a training trial and a capture: no torch or numba library
    is mapped into its memory."""
    admin = api("admin")
    trial = data / "hamner2013-running" / "subject01" / "Run_3.trc"
    ms = admin.post("/marker-sets", json={"name": "r", "labels": read_trial(trial).labels, "vertical_axis": "y"}).json()
    files = [("files", (trial.name, trial.read_bytes(), "text/plain"))]
    assert admin.post(f"/marker-sets/{ms['id']}/trials", files=files).status_code == 201
    response = admin.post(f"/marker-sets/{ms['id']}/sessions?when=nightly", files=files, data={"name": "s"})
    assert response.status_code == 201, response.text
    maps = Path(f"/proc/{api_server.process.pid}/maps").read_text()
    assert "/numpy/" in maps  # the check sees the libraries that parsing loads
    assert "/torch/" not in maps and "/numba/" not in maps
