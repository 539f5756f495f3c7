"""The console's routes on a real embedded backend (SQLite bookkeeping, kombu's filesystem queue, a real tiny
dataset): reads, bad input as problem+json naming the field with nothing changed, the admin key outside dev."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from neckhead.console.app import create_app
from neckhead.console.settings import ConsoleSettings
from neckhead.trainer_service.runs import SqliteRuns

KEY = "k" * 24


def _settings(tmp_path: Path, **over: Any) -> ConsoleSettings:
    values: dict[str, Any] = {
        "data_root": tmp_path / "data",
        "runs_root": tmp_path / "runs",
        "registry_dir": tmp_path / "registry",
        "embedded_dir": tmp_path / "embedded",
        "state_dir": tmp_path / "state",
        "web_dir": tmp_path / "web",
        "broker_url": None,
        "inference_url": "http://127.0.0.1:9",
        "poll_s": 0.1,
    }
    values.update(over)
    return ConsoleSettings(**values)


@pytest.fixture
def roots(tmp_path: Path, tiny_data: Path) -> Path:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "tiny").symlink_to(tiny_data, target_is_directory=True)
    fake = tmp_path / "registry" / "sda-fast"
    (fake / "v1").mkdir(parents=True)
    (fake / "v2").mkdir()
    return tmp_path


@pytest.fixture
def client(roots: Path) -> Iterator[TestClient]:
    with TestClient(create_app(_settings(roots))) as c:
        yield c


@pytest.fixture
def prod(roots: Path) -> Iterator[TestClient]:
    with TestClient(create_app(_settings(roots, env="prod", api_key=KEY))) as c:
        yield c


def _problem(response: Any, status: int, field: str | None) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    body: dict[str, Any] = response.json()
    assert body["status"] == status and body["detail"]
    if field is not None:
        assert body.get("field") == field, body
    return body


def _nothing_changed(roots: Path) -> None:
    assert not (roots / "runs").exists() or not any((roots / "runs").iterdir())
    assert sorted(p.name for p in (roots / "data").iterdir()) == ["tiny"]
    db = roots / "embedded" / "train.sqlite"
    assert not db.exists() or SqliteRuns(db).records() == []


def test_health_says_embedded_and_the_version(client: TestClient) -> None:
    body = client.get("/v1/health").json()
    assert body["status"] == "ok" and body["broker"] == "embedded" and body["env"] == "dev"


def test_jobs_list_the_dataset_in_storage_with_the_farm_figures(client: TestClient) -> None:
    jobs = client.get("/v1/jobs").json()["jobs"]
    (job,) = jobs
    assert job["id"] == "tiny" and job["manifest_status"] == "complete" and job["grid"] == "tiny"
    assert job["shards_committed"] == job["shards"] and job["poses_committed"] == job["poses"] == 1089
    assert job["dead_letters"] == [] and set(job["farm"]) >= {
        "shards_done",
        "running",
        "queued",
        "poses_per_s",
        "eta_s",
        "workers_alive",
    }
    assert client.get("/v1/jobs/tiny").json()["job_id"] == job["job_id"]


def test_jobs_list_and_detail_name_the_shard_ids_done_running_and_dead(client: TestClient) -> None:
    (listed,) = client.get("/v1/jobs").json()["jobs"]
    detail = client.get("/v1/jobs/tiny").json()
    every = list(range(listed["shards"]))
    for view in (listed, detail):
        assert view["shard_ids"] == {"done": every, "running": [], "dead": []}
    assert listed["detail"] is False and detail["detail"] is True


def test_the_jobs_list_reads_no_shard_record_the_detail_does(roots: Path, tiny_data: Path) -> None:
    """The list counts a shard by its record's name (cheap on the 301-shard paper grid); only the detail reads the
    records, so a record made unreadable still counts in the list and not in the detail."""
    import shutil

    (roots / "data" / "tiny").unlink()
    shutil.copytree(tiny_data, roots / "data" / "tiny")
    (roots / "data" / "tiny" / "shards" / "shard-000001.json").write_text("{not json")
    with TestClient(create_app(_settings(roots))) as c:
        (listed,) = c.get("/v1/jobs").json()["jobs"]
        detail = c.get("/v1/jobs/tiny").json()
    assert 1 in listed["shard_ids"]["done"] and listed["shards_committed"] == listed["shards"]
    assert 1 not in detail["shard_ids"]["done"] and detail["shards_committed"] == detail["shards"] - 1


def test_unknown_job_run_and_endpoint_are_404_problems(client: TestClient) -> None:
    _problem(client.get("/v1/jobs/nope"), 404, "id")
    _problem(client.get("/v1/runs/nope"), 404, "id")
    _problem(client.post("/v1/runs/nope/cancel"), 404, "id")
    _problem(client.post("/v1/jobs/nope/resume"), 404, "id")
    _problem(client.get("/v1/nothing"), 404, None)


@pytest.mark.parametrize(
    ("body", "status", "field"),
    [
        ({"id": "r1", "data": "tiny", "config": {"batch_size": 0}}, 422, "config.batch_size"),
        ({"id": "r1", "data": "tiny", "config": {"arch": "cnn"}}, 422, "config.arch"),
        ({"id": "r1", "data": "tiny", "config": {"arch": "mlp", "pretrain": True}}, 422, "config"),
        ({"id": "r1", "data": "tiny", "config": {"learning_rate": 0.1}}, 422, "config.learning_rate"),
        ({"id": "r1", "data": "tiny", "config": {}, "colour": "red"}, 422, "colour"),
        ({"id": "../r1", "data": "tiny"}, 422, "id"),
        ({"id": "r1", "data": "missing"}, 422, "data"),
        ({"id": "r1", "data": "tiny", "register": {"name": "Bad!"}}, 422, "register.name"),
        ({"id": "r1", "data": "tiny", "resume": True}, 409, "resume"),
        ({"data": "tiny"}, 422, "id"),
        ({"id": "r1", "data": "tiny", "aggregate": {"rounds": 0}}, 422, "aggregate.rounds"),
        ({"id": "r1", "data": "tiny", "aggregate": {"scenario_duration_s": 0.5}}, 422, "aggregate.scenario_duration_s"),
        ({"id": "r1", "data": "tiny", "aggregate": {"rounds": 1, "epochz": 2}}, 422, "aggregate.epochz"),
        (
            {
                "id": "r1",
                "data": "tiny",
                "aggregate": {"model": {"mjcf": "/no/such.xml", "head_body": "h", "base_body": "b"}},
            },
            422,
            "aggregate.model.mjcf",
        ),
    ],
)
def test_bad_runs_are_refused_naming_the_field_and_change_nothing(
    client: TestClient, roots: Path, body: dict[str, Any], status: int, field: str
) -> None:
    _problem(client.post("/v1/runs", json=body), status, field)
    _nothing_changed(roots)


@pytest.mark.parametrize(
    ("body", "status", "field"),
    [
        ({"name": "j1", "grid": "huge"}, 422, "grid"),
        ({"name": "j1", "grid": "head=-50:50:0,shoulders=0:0:1,shard=5"}, 422, "grid"),
        ({"name": "j1", "grid": "/etc/passwd"}, 422, "grid"),
        (
            {"name": "j1", "grid": "tiny", "model": {"mjcf": "/nope.xml", "head_body": "h", "base_body": "b"}},
            422,
            "model.mjcf",
        ),
        ({"name": "tiny", "grid": "tiny"}, 409, "name"),
        ({"name": "j 1", "grid": "tiny"}, 422, "name"),
        ({"name": "j1", "grid": "tiny", "workers": 3}, 422, "workers"),
    ],
)
def test_bad_jobs_are_refused_naming_the_field_and_change_nothing(
    client: TestClient, roots: Path, body: dict[str, Any], status: int, field: str
) -> None:
    _problem(client.post("/v1/jobs", json=body), status, field)
    _nothing_changed(roots)


def test_promote_of_a_missing_version_or_model_is_404_naming_it(client: TestClient) -> None:
    _problem(client.post("/v1/models/sda-fast/promote", json={"version": 7}), 404, "version")
    _problem(client.post("/v1/models/nope/promote", json={"version": 1}), 404, "name")
    _problem(client.post("/v1/models/sda-fast/promote", json={"version": 0}), 422, "version")
    _problem(client.post("/v1/models/sda-fast/promote", json={"version": 1, "x": 1}), 422, "x")
    # an existing version, with the inference API away: 502, said so
    body = _problem(client.post("/v1/models/sda-fast/promote", json={"version": 1}), 502, None)
    assert "did not answer" in body["detail"]


def test_models_say_the_inference_api_is_down(client: TestClient) -> None:
    body = client.get("/v1/models").json()
    assert body["inference"]["status"] == "down"
    assert [m["name"] for m in body["models"]] == ["sda-fast"]


def test_prod_refuses_every_action_without_the_right_key(prod: TestClient, roots: Path) -> None:
    actions = [
        ("/v1/jobs", {"name": "j1", "grid": "tiny"}),
        ("/v1/jobs/tiny/resume", None),
        ("/v1/runs", {"id": "r1", "data": "tiny"}),
        ("/v1/runs/r1/cancel", None),
        ("/v1/models/sda-fast/promote", {"version": 1}),
    ]
    for path, body in actions:
        _problem(prod.post(path, json=body), 401, None)
        _problem(prod.post(path, json=body, headers={"Authorization": "Bearer wrong"}), 401, None)
        _problem(prod.post(path, json=body, headers={"X-API-Key": KEY, "Authorization": "Bearer wrong"}), 401, None)
    _nothing_changed(roots)
    assert prod.get("/v1/health").status_code == 200  # reads stay open
    ok = prod.post(
        "/v1/runs", json={"id": "r1", "data": "tiny", "config": {"batch_size": 0}}, headers={"X-API-Key": KEY}
    )
    _problem(ok, 422, "config.batch_size")  # the right key gets to validation


def test_prod_settings_refuse_a_missing_or_weak_key(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="NECKHEAD_API_KEY must be set"):
        _settings(tmp_path, env="prod")
    with pytest.raises(ValueError, match="too weak"):
        _settings(tmp_path, env="test", api_key="short")


def test_a_run_submitted_on_the_embedded_queue_is_recorded_listed_and_cancellable(
    client: TestClient, roots: Path
) -> None:
    config = {"arch": "shallow", "pairs_per_epoch": 4096, "finetune_max_epochs": 2, "threads": 1}
    record = client.post("/v1/runs", json={"id": "r1", "data": "tiny", "config": config})
    assert record.status_code == 202, record.text
    assert record.json()["status"] == "queued" and record.json()["config"]["arch"] == "shallow"
    queued = list((roots / "embedded" / "queue").glob("*.neckhead.train.msg"))
    assert len(queued) == 1 and json.loads(queued[0].read_text())["headers"]["task"] == "neckhead.train.run"
    _problem(client.post("/v1/runs", json={"id": "r1", "data": "tiny"}), 409, "id")  # queued already
    assert [r["id"] for r in client.get("/v1/runs").json()["runs"]] == ["r1"]
    assert client.get("/v1/runs/r1").json()["record"]["status"] == "queued"
    assert client.post("/v1/runs/r1/cancel").json()["cancel_requested"] is True


def test_console_placeholder_until_the_web_app_is_built_then_its_page(roots: Path) -> None:
    with TestClient(create_app(_settings(roots))) as c:
        page = c.get("/console")
        assert page.status_code == 200 and "npm run build" in page.text
    (roots / "web").mkdir()
    (roots / "web" / "console.html").write_text("<html>the dashboard</html>")
    with TestClient(create_app(_settings(roots))) as c:
        assert "the dashboard" in c.get("/console").text


def test_importing_the_console_loads_no_torch_and_no_mujoco() -> None:
    code = (
        "import sys; from neckhead.console.app import create_app; from neckhead.console.settings import "
        "ConsoleSettings; create_app(ConsoleSettings()); import neckhead.cli.console; "
        "bad = [m for m in ('torch', 'mujoco', 'onnxruntime', 'neckhead.trainer', 'neckhead.biomech', "
        "'neckhead.simulation', 'neckhead.trainer_service.core') if m in sys.modules]; print(bad)"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_actions_are_rate_limited_per_address_with_retry_after(roots: Path) -> None:
    with TestClient(create_app(_settings(roots, action_rate_per_s=0.01, action_burst=2))) as c:
        answers = [c.post("/v1/models/nope/promote", json={"version": 1}) for _ in range(3)]
        assert [a.status_code for a in answers] == [404, 404, 429]  # refused attempts count too
        body = _problem(answers[-1], 429, None)
        assert "retry in" in body["detail"] and int(answers[-1].headers["Retry-After"]) >= 1
        assert c.get("/v1/models").status_code == 200  # reads are never limited
