"""The model registry and schedules over HTTP, on SQLite and PostgreSQL."""
from __future__ import annotations

from sqlalchemy import event

from service.blobs import service as blobs
from service.markersets.models import MarkerSet
from service.pagination import paginate
from service.registry import service as registry
from service.registry.schemas import AliasEventOut, AliasOut
from service.trials.models import TrainingTrial


def add_versions(db, marker_set_id, accuracies) -> None:
    """Versions 1, 2, ... with these cross-validated accuracies (the artifact is a stand-in)."""
    with db.transaction() as session:
        for i, correct in enumerate(accuracies):
            registry.create_version(
                session, marker_set_id, artifact_sha256=blobs.store_bytes(session, b"model %d" % i).sha256,
                params={}, library_versions={}, dataset=[],
                metrics={"cross_validation": {"possible": True, "overall": {"correct": correct}}})


def test_promote_rollback_history_and_the_gate(api, db):
    admin, operator = api("admin"), api("operator")
    ms = admin.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).json()
    add_versions(db, ms["id"], [0.990, 0.995, 0.980])
    base = f"/marker-sets/{ms['id']}"
    assert [(a["name"], a["version"]) for a in admin.get(f"{base}/aliases").json()["items"]] == [("production", 1)]

    moved = admin.post(f"{base}/aliases/production", json={"version": 2, "reason": "more data"})
    assert moved.status_code == 200, moved.text
    assert (moved.json()["from_version"], moved.json()["to_version"], moved.json()["actor"]) == (1, 2, "test admin")
    gate = admin.post(f"{base}/aliases/production", json={"version": 3, "reason": "try"})
    assert gate.status_code == 409 and "force" in gate.json()["detail"]
    assert admin.post(f"{base}/aliases/production", json={"version": 3, "force": True}).status_code == 200
    back = admin.post(f"{base}/aliases/production/rollback", json={"reason": "worse in the lab"}).json()
    assert (back["from_version"], back["to_version"]) == (3, 2)
    assert admin.post(f"{base}/aliases/candidate", json={"version": 3}).status_code == 200

    history = admin.get(f"{base}/alias-events", params={"alias": "production"}).json()["items"]
    assert [(e["from_version"], e["to_version"], e["reason"]) for e in history] == [
        (3, 2, "worse in the lab"), (2, 3, ""), (1, 2, "more data"), (None, 1, "first version")]
    assert operator.post(f"{base}/aliases/production", json={"version": 1}).status_code == 403

    assert admin.post(f"{base}/models/3/archive").status_code == 409, "candidate points at it"
    archived = admin.post(f"{base}/models/1/archive")
    assert archived.status_code == 200 and archived.json()["archived"]
    assert admin.post(f"{base}/aliases/production", json={"version": 1, "force": True}).status_code == 409
    shown = admin.get(f"{base}/models/2").json()
    assert (shown["version"], shown["aliases"]) == (2, ["production"])
    assert admin.get(f"{base}/models/9").status_code == 404


def test_training_requests_and_registry_errors_are_problems(api, db):
    operator, admin = api("operator"), api("admin")
    ms = admin.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).json()
    models = f"/marker-sets/{ms['id']}/models"
    none = operator.post(models, json={})
    assert (none.status_code, none.json()["type"]) == (422, "urn:autolabel:problem:no-trials")
    assert "no training trials: upload some first" in none.json()["detail"]
    with db.transaction() as session:
        trial = TrainingTrial(marker_set_id=ms["id"], blob_sha256=blobs.store_bytes(session, b"t").sha256,
                              file_name="t.trc", subject="s1", labels=["A", "B", "C"], frames=1, rate=100)
        session.add(trial)
        session.flush()
        trial_id = trial.id
    unknown = operator.post(models, json={"trial_ids": [trial_id, 999]})
    assert (unknown.status_code, unknown.json()["detail"]) == (422, "marker set 'm' has no trials [999]")
    job = operator.post(models, json={"trial_ids": [trial_id, trial_id], "cross_validate": False})
    assert job.status_code == 202, job.text
    assert (job.json()["payload"]["trial_ids"], job.json()["payload"]["cross_validate"]) == ([trial_id], False)

    add_versions(db, ms["id"], [0.99])
    missing = admin.post(f"/marker-sets/{ms['id']}/aliases/candidate", json={"version": 7})
    assert (missing.status_code, missing.json()["type"]) == (404, "urn:autolabel:problem:not-found")
    assert missing.json()["detail"] == f"marker set {ms['id']}: version 7 does not exist"
    conflict = admin.post(f"{models}/1/archive")
    assert (conflict.status_code, conflict.json()["type"]) == (409, "urn:autolabel:problem:conflict")
    assert conflict.json()["detail"] == "version 1 is the target of production"


def test_alias_lists_take_the_same_queries_for_1_or_12_moves(db):
    """The versions of aliases and of alias moves are read with the page, not one by one."""
    with db.transaction() as session:
        marker_set = MarkerSet(name="m", labels=["A", "B", "C"])
        session.add(marker_set)
        session.flush()
    add_versions(db, marker_set.id, [0.9] * 14)
    statements: list[str] = []
    event.listen(db.engine, "before_cursor_execute",
                 lambda connection, cursor, statement, *rest: statements.append(statement))
    counts, moved = {}, 0
    for moves in (1, 12):
        with db.transaction() as session:
            for _ in range(moves):
                moved += 1
                version = registry.get_version(session, marker_set.id, moved + 1)
                registry.move_alias(session, version, f"alias-{moved}", actor="test", reason="")
        statements.clear()
        with db.transaction() as session:
            history = paginate(session, registry.alias_events(marker_set.id), AliasEventOut, 50, 0,
                               convert=registry.event_out)
            shown = paginate(session, registry.aliases(marker_set.id), AliasOut, 50, 0,
                             convert=registry.alias_out)
        counts[moves] = len(statements)
        assert [e.to_version for e in history.items][:2] == [moved + 1, moved]
        assert len(shown.items) == moved + 1
    assert counts[12] == counts[1], counts


def test_schedules_can_be_made_listed_changed_and_deleted(api):
    admin, operator = api("admin"), api("operator")
    ms = admin.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]}).json()
    body = {"marker_set_id": ms["id"], "cron": "0 2 * * *", "timezone": "Europe/Vienna"}
    created = operator.post("/schedules", json=body)
    assert created.status_code == 201, created.text
    schedule = created.json()
    assert schedule["action"] == "label-pending" and schedule["enabled"]
    assert schedule["next_fire_at"].endswith(("T01:00:00Z", "T00:00:00Z"))
    for bad in ({"cron": "every night"}, {"timezone": "Mars/Olympus"}, {"marker_set_id": 999}):
        response = operator.post("/schedules", json={**body, **bad})
        assert response.status_code in (404, 422), response.text
    changed = operator.patch(f"/schedules/{schedule['id']}", json={"enabled": False}).json()
    assert (changed["enabled"], changed["next_fire_at"]) == (False, None)
    assert operator.get("/schedules").json()["total"] == 1
    assert operator.get(f"/schedules/{schedule['id']}/runs").json()["items"] == []
    assert operator.delete(f"/schedules/{schedule['id']}").status_code == 204
    assert operator.get(f"/schedules/{schedule['id']}").status_code == 404
