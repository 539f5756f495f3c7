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
