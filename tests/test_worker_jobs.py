"""The train and label jobs on real trials, run by a real worker process, on both databases."""
from __future__ import annotations

import hashlib
import io

import pytest
from sqlalchemy import select

from autolabel import Labeller, read_trial, trial_bytes
from autolabel.simulate import simulate_capture
from service.blobs import service as blobs
from service.jobs.models import Job
from service.jobs.queue import enqueue
from service.markersets.models import MarkerSet
from service.registry import service as registry
from service.registry.models import Alias, AliasEvent, ModelVersion
from service.sessions.models import Capture, CaptureSession, LabellingResult
from service.trials.models import TrainingTrial
from tests.test_model_file import capture_box_format


@pytest.fixture(scope="module")
def running(data):
    folder = data / "hamner2013-running"
    return {subject: folder / subject / "Run_3.trc" for subject in ("subject01", "subject02", "subject03")}


def add_trial(session, marker_set, path, subject) -> TrainingTrial:
    data = path.read_bytes()
    trial = read_trial(path.name, data)
    row = TrainingTrial(marker_set_id=marker_set.id, blob_sha256=blobs.store_bytes(session, data).sha256,
                        file_name=path.name, subject=subject, labels=trial.labels,
                        frames=trial.n_frames, rate=trial.rate)
    session.add(row)
    session.flush()
    return row


def add_capture(session, lab_session, name, data, trial) -> Capture:
    capture = Capture(session_id=lab_session.id, blob_sha256=blobs.store_bytes(session, data).sha256,
                      file_name=name, frames=trial.n_frames, rate=trial.rate)
    session.add(capture)
    session.flush()
    return capture


def finished(db, job_id) -> Job | None:
    with db.transaction() as session:
        job = session.get(Job, job_id)
        return job if job.state in ("succeeded", "failed") else None


def test_train_then_label(database_url, db, worker_pool, wait_for, running):
    labels = read_trial(running["subject01"]).labels
    with db.transaction() as session:
        marker_set = MarkerSet(name="running", labels=labels, vertical_axis="y")
        session.add(marker_set)
        session.flush()
        trials = [add_trial(session, marker_set, running[s], s) for s in ("subject01", "subject02")]
        train = enqueue(session, "train", {"marker_set_id": marker_set.id,
                                           "trial_ids": [t.id for t in trials],
                                           "params": {"epochs": 1}, "cross_validate": True})
    pool = worker_pool(database_url, 1)

    trained = wait_for(lambda: finished(db, train.id), 300, interval=0.5, what="training")
    assert trained.state == "succeeded", trained.errors
    with db.transaction() as session:
        version = session.get(ModelVersion, trained.result["model_version_id"])
        assert (version.version, version.training_job_id) == (1, train.id)
        assert [d["trial_id"] for d in version.dataset] == [t.id for t in trials]
        assert version.dataset[0]["sha256"] == hashlib.sha256(running["subject01"].read_bytes()).hexdigest()
        assert version.params["epochs"] == 1 and version.params["markers"] == labels
        assert version.metrics["training_trials"] == 2 and "torch" in version.library_versions
        validation = version.metrics["cross_validation"]
        assert validation["possible"] and set(validation["subjects"]) == {"subject01", "subject02"}
        assert 0 < validation["overall"]["correct"] <= 1
        model = Labeller.load(io.BytesIO(blobs.read(session, version.artifact_sha256)))
        assert model.markers_ == labels
        alias = session.get(Alias, {"marker_set_id": marker_set.id, "name": "production"})
        assert alias.model_version_id == version.id
        event = session.scalars(select(AliasEvent)).one()
        assert (event.from_version_id, event.to_version_id, event.actor) == (None, version.id, "system")

    truth_trial = read_trial(running["subject03"])
    capture_trial, _ = simulate_capture(truth_trial, labels, seed=3)
    with db.transaction() as session:
        lab = CaptureSession(marker_set_id=marker_set.id, name="monday", subject="subject03")
        session.add(lab)
        session.flush()
        good = add_capture(session, lab, "run3.c3d", trial_bytes(capture_trial, "c3d"), capture_trial)
        bad = add_capture(session, lab, "broken.c3d", b"not a c3d file at all", capture_trial)
        good_job = enqueue(session, "label", {"capture_id": good.id})
        bad_job = enqueue(session, "label", {"capture_id": bad.id})

    labelled = wait_for(lambda: finished(db, good_job.id), 60, what="labelling")
    assert labelled.state == "succeeded", labelled.errors
    with db.transaction() as session:
        result = session.scalars(select(LabellingResult)).one()
        assert (result.capture_id, result.model_version_id, result.job_id) == (good.id, version.id, good_job.id)
        assert result.report["frames"] == truth_trial.n_frames
        output = read_trial("labelled.c3d", blobs.read(session, result.labelled_sha256))
    assert output.labels[: len(labels)] == labels
    assert labelled.result == {"result_id": result.id, "model_version_id": version.id, "version": 1}

    failed = wait_for(lambda: finished(db, bad_job.id), 60, what="the bad capture")
    assert (failed.state, failed.attempt) == ("failed", 1)
    assert "broken.c3d" in failed.errors[0]["error"]
    assert pool.stop() == 0


def test_a_label_job_with_a_model_file_of_an_older_format_fails_once_saying_how_to_retrain(
        database_url, db, worker_pool, wait_for, running):
    """A deployment upgraded past a model format: its stored versions' files are refused, the
    job failing for good with the version and how to retrain."""
    trial = read_trial(running["subject01"])
    model = Labeller(hidden=(16,), epochs=1).fit([trial])
    with db.transaction() as session:
        marker_set = MarkerSet(name="running", labels=trial.labels, vertical_axis="y")
        session.add(marker_set)
        session.flush()
        older = blobs.store_bytes(session, capture_box_format(model)).sha256
        version = registry.create_version(session, marker_set.id, params=model.get_params(), artifact_sha256=older,
                                          library_versions=model.versions_, dataset=[], metrics=model.metrics_)
        lab = CaptureSession(marker_set_id=marker_set.id, name="monday", subject="subject03")
        session.add(lab)
        session.flush()
        capture_trial = read_trial(running["subject03"])
        capture = add_capture(session, lab, "run3.c3d", trial_bytes(capture_trial, "c3d"), capture_trial)
        job = enqueue(session, "label", {"capture_id": capture.id})
    pool = worker_pool(database_url, 1)
    failed = wait_for(lambda: finished(db, job.id), 60, what="the label job")
    assert (failed.state, failed.attempt, len(failed.errors)) == ("failed", 1, 1)
    assert failed.errors[0]["error"].startswith(
        f"marker set {marker_set.id}'s model version {version.version}: a model file of format autolabel-model/2, "
        "which this version no longer reads: train the model again")
    with db.transaction() as session:
        assert session.scalar(select(LabellingResult)) is None
    assert pool.stop() == 0
