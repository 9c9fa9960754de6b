"""Every endpoint with each role: 401 without a key, 403 below its role, neither at or above."""
from __future__ import annotations

import httpx

ROLES = ("reader", "operator", "admin")
MISSING = 999_999
ENDPOINTS = {
    ("GET", "/marker-sets"): "reader",
    ("POST", "/marker-sets"): "admin",
    ("GET", "/marker-sets/{marker_set_id}"): "reader",
    ("GET", "/marker-sets/{marker_set_id}/trials"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/trials"): "operator",
    ("GET", "/marker-sets/{marker_set_id}/models"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/models"): "operator",
    ("GET", "/marker-sets/{marker_set_id}/models/{version}"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/models/{version}/archive"): "admin",
    ("GET", "/marker-sets/{marker_set_id}/aliases"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/aliases/{alias}"): "admin",
    ("POST", "/marker-sets/{marker_set_id}/aliases/{alias}/rollback"): "admin",
    ("GET", "/marker-sets/{marker_set_id}/alias-events"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/audit"): "operator",
    ("GET", "/marker-sets/{marker_set_id}/findings"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/findings/{finding_id}/dismiss"): "operator",
    ("GET", "/marker-sets/{marker_set_id}/sessions"): "reader",
    ("POST", "/marker-sets/{marker_set_id}/sessions"): "operator",
    ("GET", "/sessions/{session_id}"): "reader",
    ("PATCH", "/sessions/{session_id}"): "operator",
    ("POST", "/sessions/{session_id}/relabel"): "operator",
    ("POST", "/captures/{capture_id}/relabel"): "operator",
    ("GET", "/captures/{capture_id}"): "reader",
    ("GET", "/captures/{capture_id}/labelled.c3d"): "reader",
    ("GET", "/captures/{capture_id}/report"): "reader",
    ("GET", "/captures/{capture_id}/marker-count.png"): "reader",
    ("GET", "/captures/{capture_id}/trajectories"): "reader",
    ("POST", "/captures/{capture_id}/corrections"): "operator",
    ("GET", "/captures/{capture_id}/revisions"): "reader",
    ("POST", "/captures/{capture_id}/revisions/{number}/restore"): "operator",
    ("POST", "/captures/{capture_id}/review"): "operator",
    ("POST", "/captures/{capture_id}/promote-to-training"): "operator",
    ("POST", "/sessions/{session_id}/promote-to-training"): "operator",
    ("GET", "/jobs"): "reader",
    ("GET", "/jobs/{job_id}"): "reader",
    ("POST", "/jobs/{job_id}/cancel"): "operator",
    ("GET", "/schedules"): "reader",
    ("POST", "/schedules"): "operator",
    ("GET", "/schedules/{schedule_id}"): "reader",
    ("PATCH", "/schedules/{schedule_id}"): "operator",
    ("DELETE", "/schedules/{schedule_id}"): "operator",
    ("GET", "/schedules/{schedule_id}/runs"): "reader",
    ("GET", "/keys"): "admin",
    ("POST", "/keys"): "admin",
    ("DELETE", "/keys/{key_id}"): "admin",
}
OPEN = {("GET", "/health")}


def test_every_endpoint_is_in_the_matrix(api_server):
    spec = httpx.get(f"{api_server.url}/openapi.json").json()
    served = {(method.upper(), path.removeprefix("/api/v1"))
              for path, operations in spec["paths"].items() for method in operations}
    assert served == set(ENDPOINTS) | OPEN


def test_each_role_on_each_endpoint(api):
    clients = {role: api(role) for role in (None, *ROLES)}
    for (method, path), needed in ENDPOINTS.items():
        url = path.format(marker_set_id=MISSING, session_id=MISSING, capture_id=MISSING,
                          job_id=MISSING, key_id=MISSING, version=MISSING, alias="production",
                          schedule_id=MISSING, number=MISSING, finding_id=MISSING)
        for role, client in clients.items():
            status = client.request(method, url).status_code
            if role is None:
                expected = "401"
            elif ROLES.index(role) < ROLES.index(needed):
                expected = "403"
            else:
                expected = "allowed"
            got = str(status) if status in (401, 403) else "allowed"
            assert got == expected, f"{method} {path} as {role}: {status}"
    assert clients[None].get("/health").status_code == 200


def test_a_revoked_or_unknown_key_is_refused(api, api_keys):
    admin = api("admin")
    reader_id = next(k["id"] for k in admin.get("/keys").json()["items"] if k["role"] == "reader")
    assert api("reader").get("/jobs").status_code == 200
    assert admin.delete(f"/keys/{reader_id}").json()["revoked_at"] is not None
    refused = api("reader").get("/jobs")
    assert refused.status_code == 401 and refused.headers["www-authenticate"] == "Bearer"
    assert refused.headers["content-type"] == "application/problem+json"
    base = str(admin.base_url).rstrip("/")
    assert httpx.get(f"{base}/jobs", headers={"Authorization": "Bearer al_wrong"}).status_code == 401
    created = admin.post("/keys", json={"name": "lab PC", "role": "operator"}).json()
    fresh = httpx.get(f"{base}/jobs", headers={"Authorization": f"Bearer {created['key']}"})
    assert fresh.status_code == 200
    assert "key" not in admin.get("/keys").json()["items"][-1]
