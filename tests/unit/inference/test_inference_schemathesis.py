"""Schemathesis against the app's own OpenAPI (in process, real models loaded): every operation with generated
valid requests, and with invalid ones wherever there is something to make invalid (a body or a query); the path's
model name is generated freely and also fixed to each served model (random names only ever reach the 404), and the
admin route is called with and without the API key. All of Schemathesis' checks run: no 5xx, responses within the
documented status codes, content types, headers and schemas, invalid data refused, valid data accepted.

One exemption, on the two inference routes: which bodies are valid depends on the model that serves them (on /v1
the SdA takes gaze_error_deg + activations, the shallow net target_forward; on /v2 the input's name and width and a
data length equal to the shape's product) and on constraints JSON Schema cannot state (unit vectors, that length),
so a schema-valid body may be refused with a 4xx naming what that model takes. There the "valid data accepted"
check is off; every other check runs.
(Schemathesis' pytest plugin does not run on pytest 9, so the cases are drawn here with Hypothesis.)"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from inference_fixtures import API_KEY, DEEP, SHALLOW, ModelSet, copy_registry, make_settings
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import positive_data_acceptance

from neckhead.inference.app import build_manager, create_app
from neckhead.inference.settings import InferenceSettings

EXAMPLES = 20
_SPEC = create_app(InferenceSettings(models=["x"])).openapi()  # the routes' documentation needs no model
OPERATIONS = sorted((method.upper(), path) for path, ops in _SPEC["paths"].items() for method in ops)
MODEL_DEPENDENT_BODY = {
    ("POST", "/v1/activations"),
    ("POST", "/v2/models/{name}/infer"),
    ("POST", "/v2/models/{name}/versions/{version}/infer"),
}


def _has_input(method: str, path: str) -> bool:
    op = _SPEC["paths"][path][method.lower()]
    return "requestBody" in op or any(q["in"] == "query" for q in op.get("parameters", []))


CASES: list[tuple[str, str, GenerationMode, str | None, bool]] = []
for _m, _p in OPERATIONS:
    for _mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
        if _mode is GenerationMode.NEGATIVE and not _has_input(_m, _p):
            continue  # nothing to make invalid (path parameters are strings whatever they hold)
        for _name in [None, DEEP, SHALLOW] if "{name}" in _p else [None]:
            for _auth in [False, True] if _p.endswith("/promote") else [False]:
                CASES.append((_m, _p, _mode, _name, _auth))


def _case_id(case: tuple[str, str, GenerationMode, str | None, bool]) -> str:
    m, p, mode, name, auth = case
    return (
        f"{m} {p} {'valid' if mode is GenerationMode.POSITIVE else 'invalid'}"
        + (f" name={name}" if name else "")
        + (" with-key" if auth else "")
    )


@pytest.fixture(scope="module")
def api_schema(models: ModelSet, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Its own app over its own registry copy: with the key, the fuzzer may promote versions."""
    registry = copy_registry(models, tmp_path_factory.mktemp("schemathesis") / "registry")
    settings = make_settings(registry)
    manager = build_manager(settings)
    manager.load_all(settings.models)
    return schemathesis.openapi.from_asgi("/openapi.json", create_app(settings, manager))


def drive(
    operation: Any, mode: GenerationMode, name: str | None, auth: bool, excluded: list[Callable[..., Any]]
) -> tuple[list[int], list[str]]:
    failures: list[str] = []
    statuses: list[int] = []
    kwargs: dict[str, Any] = {}
    if name is not None:
        kwargs["path_parameters"] = {"name": name}
    if auth:
        kwargs["headers"] = {"X-API-Key": API_KEY}

    @given(case=operation.as_strategy(generation_mode=mode, **kwargs))
    @settings(
        max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True, database=None
    )
    def run(case: Any) -> None:
        try:
            statuses.append(case.call_and_validate(excluded_checks=excluded).status_code)
        except Exception as exc:  # a failed check: collect them all, report every distinct one
            message = f"{type(exc).__name__}: {exc}"
            if message not in failures:
                failures.append(message)

    run()
    return statuses, failures


@pytest.mark.parametrize(("method", "path", "mode", "name", "auth"), CASES, ids=[_case_id(c) for c in CASES])
def test_the_api_conforms_to_its_openapi(
    api_schema: Any, method: str, path: str, mode: GenerationMode, name: str | None, auth: bool
) -> None:
    excluded = [positive_data_acceptance] if (method, path) in MODEL_DEPENDENT_BODY else []
    statuses, failures = drive(api_schema[path][method], mode, name, auth, excluded)
    assert not failures, "\n\n".join(failures)
    assert statuses, "no request was made"
    assert max(statuses) < 500
    if (
        name is not None
        and mode is GenerationMode.POSITIVE
        and (method, path) not in MODEL_DEPENDENT_BODY
        and "{version}" not in path
        and not path.endswith("/promote")
    ):
        assert 200 in statuses, f"a served model never answered 200: {statuses}"


# ---- valid requests drawn per model (what the generic schema cannot generate) ----------------------------------
_unit = (
    st.tuples(*[st.floats(-1, 1)] * 3)
    .filter(lambda v: math.hypot(*v) > 0.2)
    .map(lambda v: [c / math.hypot(*v) for c in v])
)
_angles = st.tuples(st.floats(-180, 180), st.floats(-90, 90)).map(list)
_acts = st.lists(st.floats(0, 1), min_size=72, max_size=72)


def _v1_bodies(model: str) -> st.SearchStrategy[dict[str, Any]]:
    if model == SHALLOW:
        one = st.fixed_dictionaries({"target_forward": _unit})
    else:
        one = st.fixed_dictionaries({"gaze_error_deg": _angles, "activations": _acts})
    batch = st.lists(one, min_size=1, max_size=8).map(lambda rows: {k: [r[k] for r in rows] for k in rows[0]})
    return st.one_of(one, batch).map(lambda body: {**body, "model": model})


def _oip_cases(operation: Any, model: str, n_in: int) -> st.SearchStrategy[Any]:
    def build(rows: int, values: list[float], binary: bool, request_id: str | None) -> Any:
        x = np.resize(np.asarray(values, dtype=np.float32), (rows, n_in))
        request: dict[str, Any] = {"inputs": [{"name": "input", "shape": [rows, n_in], "datatype": "FP32"}]}
        if request_id is not None:
            request["id"] = request_id
        if not binary:
            request["inputs"][0]["data"] = x.ravel().tolist()
            return operation.Case(path_parameters={"name": model}, body=request, media_type="application/json")
        raw = x.tobytes()
        request["inputs"][0]["parameters"] = {"binary_data_size": len(raw)}
        request["outputs"] = [{"name": "activations", "parameters": {"binary_data": True}}]
        header = orjson.dumps(request)
        return operation.Case(
            path_parameters={"name": model},
            body=header + raw,
            media_type="application/octet-stream",
            headers={"Inference-Header-Content-Length": str(len(header))},
        )

    return st.builds(
        build,
        st.integers(1, 300),
        st.lists(st.floats(-10, 10, width=32), min_size=1, max_size=50),
        st.booleans(),
        st.none() | st.text(max_size=20),
    )


def drive_cases(strategy: st.SearchStrategy[Any]) -> tuple[list[int], list[str]]:
    failures: list[str] = []
    statuses: list[int] = []

    @given(case=strategy)
    @settings(
        max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True, database=None
    )
    def run(case: Any) -> None:
        try:
            statuses.append(case.call_and_validate().status_code)
        except Exception as exc:
            message = f"{type(exc).__name__}: {exc}"
            if message not in failures:
                failures.append(message)

    run()
    return statuses, failures


@pytest.mark.parametrize("model", [DEEP, SHALLOW])
def test_valid_v1_requests_for_each_model_are_answered_within_the_schema(api_schema: Any, model: str) -> None:
    operation = api_schema["/v1/activations"]["POST"]
    strategy = _v1_bodies(model).map(lambda body: operation.Case(body=body, media_type="application/json"))
    statuses, failures = drive_cases(strategy)
    assert not failures, "\n\n".join(failures)
    assert set(statuses) == {200}


@pytest.mark.parametrize(("model", "n_in"), [(DEEP, 74), (SHALLOW, 3)])
def test_valid_oip_requests_for_each_model_json_and_binary_are_answered_within_the_schema(
    api_schema: Any, model: str, n_in: int
) -> None:
    statuses, failures = drive_cases(_oip_cases(api_schema["/v2/models/{name}/infer"]["POST"], model, n_in))
    assert not failures, "\n\n".join(failures)
    assert set(statuses) == {200}


def test_the_fuzzer_finds_a_planted_server_error(api_schema: Any, models: ModelSet, tmp_path: Path) -> None:
    """The harness can fail: a server bug (500 on batches) is caught."""
    settings = make_settings(copy_registry(models, tmp_path / "registry"), models=[DEEP])
    manager = build_manager(settings)
    manager.load_all(settings.models)
    app = create_app(settings, manager)
    honest = app.state.service.run

    async def buggy(model: Any, x: Any) -> Any:
        if x.shape[0] > 1:
            raise RuntimeError("planted bug")
        return await honest(model, x)

    app.state.service.run = buggy
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    _, failures = drive_cases(_oip_cases(schema["/v2/models/{name}/infer"]["POST"], DEEP, 74))
    # in process the ASGI test client re-raises the app's exception; over HTTP it would be a 500 "Server error"
    assert any("planted bug" in f or "Server error" in f for f in failures), failures
