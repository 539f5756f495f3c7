"""docker-compose.yml, checked statically (no Docker engine here): structure, healthchecks, no published Redis."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from neckhead.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    return data


def test_redis_port_is_never_published(compose: dict[str, Any]) -> None:
    assert "ports" not in compose["services"]["redis"]


def test_every_long_running_service_has_a_healthcheck(compose: dict[str, Any]) -> None:
    for name, service in compose["services"].items():
        if "jobs" not in service.get("profiles", []):
            assert "healthcheck" in service, name


def test_dependencies_wait_for_healthy_services(compose: dict[str, Any]) -> None:
    for name, service in compose["services"].items():
        for dep, cond in service.get("depends_on", {}).items():
            assert dep in compose["services"], (name, dep)
            assert cond == {"condition": "service_healthy"}, (name, dep)


def test_build_files_and_mounted_configs_exist(compose: dict[str, Any]) -> None:
    for service in compose["services"].values():
        if "build" in service:
            assert (ROOT / service["build"]["context"] / service["build"]["dockerfile"]).is_file()
        for volume in service.get("volumes", []):
            source = volume.split(":")[0]
            if source.startswith("./"):
                assert (ROOT / source).is_file(), source


def test_service_commands_are_real_neckhead_commands(compose: dict[str, Any]) -> None:
    parser = build_parser()
    for name in ("datagen-worker", "datagen"):
        service = compose["services"][name]
        entry = service.get("entrypoint", ["neckhead"])[1:]
        parser.parse_args([*entry, *service["command"]])  # SystemExit on an unknown command or option


def test_inference_service_serves_from_the_registry_volume_without_torch(compose: dict[str, Any]) -> None:
    service = compose["services"]["inference"]
    assert service["build"]["args"]["EXTRAS"] == "inference"
    args = build_parser().parse_args(service["command"])
    assert args.command == "serve" and args.host == "0.0.0.0"
    env = service["environment"]
    mounts = {v.split(":")[1]: v.split(":")[0] for v in service["volumes"]}
    assert env["NECKHEAD_REGISTRY_DIR"] in mounts and mounts[env["NECKHEAD_REGISTRY_DIR"]] in compose["volumes"]
    assert any(p.endswith(":8000") for p in service["ports"])


def test_inference_service_runs_as_prod_with_the_api_key_from_the_environment(compose: dict[str, Any]) -> None:
    env = compose["services"]["inference"]["environment"]
    assert env["NECKHEAD_ENV"].startswith("${NECKHEAD_ENV:-prod")
    assert env["NECKHEAD_API_KEY"].startswith("${NECKHEAD_API_KEY")  # never a literal key in the file


def test_inference_healthcheck_probes_readiness_and_shutdown_drains(compose: dict[str, Any]) -> None:
    service = compose["services"]["inference"]
    assert "/v2/health/ready" in " ".join(service["healthcheck"]["test"])
    assert service["stop_signal"] == "SIGTERM"
    grace = int(service["stop_grace_period"].rstrip("s"))
    assert grace > float(service["environment"]["NECKHEAD_DRAIN_TIMEOUT_S"])
