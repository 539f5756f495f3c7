"""`GET /v1/models`: what reveals storage (the dataset's URL, the model's reference: a registry path or a model
directory) is shown only with the admin key; a wrong key is 401; everything else is public as before."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from inference_fixtures import API_KEY, DEEP, ModelSet, make_settings

from neckhead.inference.app import create_app
from neckhead.modelcard.registry import Registry


def _storage_strings(models: ModelSet) -> list[str]:
    card = Registry(models.registry).version(DEEP, 2).card
    return [card["dataset"]["url"], str(models.registry)]


def test_without_the_key_no_dataset_url_and_no_storage_path(client: TestClient, models: ModelSet) -> None:
    for response in (client.get("/v1/models"), client.get(f"/v1/models/{DEEP}")):
        assert response.status_code == 200
        text = response.text
        for secret in _storage_strings(models):
            assert secret not in text
        body = response.json()
        for info in body.get("models", [body]):
            assert "ref" not in info and "url" not in info["dataset"]
            assert {"id", "grid", "n_samples"} <= set(info["dataset"])  # what the data is stays public


@pytest.mark.parametrize("headers", [{"X-API-Key": API_KEY}, {"Authorization": f"Bearer {API_KEY}"}])
def test_with_the_admin_key_the_storage_fields_are_shown(
    client: TestClient, models: ModelSet, headers: dict[str, str]
) -> None:
    card = Registry(models.registry).version(DEEP, 2).card
    deep = client.get(f"/v1/models/{DEEP}", headers=headers).json()
    assert deep["dataset"]["url"] == card["dataset"]["url"] and deep["ref"] == DEEP
    listed = {m["name"]: m for m in client.get("/v1/models", headers=headers).json()["models"]}
    assert listed[DEEP]["dataset"] == card["dataset"]


def test_a_wrong_key_is_401_not_a_silent_public_answer(client: TestClient) -> None:
    for path in ("/v1/models", f"/v1/models/{DEEP}"):
        r = client.get(path, headers={"X-API-Key": "wrong" * 5})
        assert r.status_code == 401 and r.headers["content-type"] == "application/problem+json"
        assert r.headers["www-authenticate"] == "Bearer"


def test_without_a_configured_key_nobody_sees_the_storage_fields(client: TestClient, models: ModelSet) -> None:
    manager = client.app.state.service.manager  # type: ignore[attr-defined]
    app = create_app(make_settings(models.registry, api_key=None), manager)
    with TestClient(app) as c:
        r = c.get(f"/v1/models/{DEEP}", headers={"X-API-Key": API_KEY})
        assert r.status_code == 200 and "url" not in r.json()["dataset"] and "ref" not in r.json()
