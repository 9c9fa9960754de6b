"""Schemathesis against the running app's OpenAPI: no 5xx, and every response as documented.

Each operation gets its own Hypothesis run here (Schemathesis' pytest plugin does not load under
pytest 9); a failure shows the operation and the smallest request that fails.
"""
from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import checks

CHECKS = [checks.not_a_server_error, checks.status_code_conformance,
          checks.content_type_conformance, checks.response_schema_conformance]


def test_no_server_errors_and_responses_match_the_schema(api_server, api, api_keys, data):
    admin = api("admin")
    admin.post("/marker-sets", json={"name": "m", "labels": ["A", "B", "C"]})
    trial = data / "hamner2013-running" / "subject01" / "Run_3.trc"
    files = [("files", (trial.name, trial.read_bytes(), "text/plain"))]
    admin.post("/marker-sets/1/sessions?when=nightly", files=files, data={"name": "s"})
    schema = schemathesis.openapi.from_url(f"{api_server.url}/openapi.json")
    headers = {"Authorization": f"Bearer {api_keys['admin']}"}
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 16

    for operation in operations:
        @given(case=operation.as_strategy())
        @settings(max_examples=30, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))
        def check(case):
            case.call_and_validate(headers=headers, checks=CHECKS)

        check()
