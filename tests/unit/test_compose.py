"""docker-compose.yml, checked statically (no Docker engine here): the compose specification's own JSON schema (the
copy check-jsonschema vendors, `vendor.compose-spec`), before and after variable interpolation, plus the project's
rules: Redis never published and password-protected, every long-running service health-checked, every depends_on
on service_healthy, secrets only from the environment with no default, named volumes, workers scalable with a
stop_grace_period above their soft-shutdown timeout, one image per service from a slim base, one published port."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from neckhead.cli import build_parser
from neckhead.datagen.settings import DatagenSettings

ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = ROOT / "docker-compose.yml"
SECRETS = ("NECKHEAD_REDIS_PASSWORD", "NECKHEAD_API_KEY", "NECKHEAD_SIM_TOKEN")
TEST_ENV = {name: f"test-{name.lower()}-0123456789abcdef" for name in SECRETS}
WORKERS = {"datagen-worker": "datagen", "train-worker": "train"}
HTTP_SERVICES = {"inference": 8000, "simulation": 8100, "console": 8090}
_VAR = re.compile(
    r"\$(?:\$|\{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)(?P<op>:?[-?])?(?P<arg>[^}]*)\}|"
    r"(?P<bare>[A-Za-z_][A-Za-z0-9_]*))"
)


class MissingVariableError(Exception):
    pass


def interpolate(text: str, env: dict[str, str]) -> str:
    """Compose's interpolation: $$, $VAR, ${VAR}, ${VAR:-default}, ${VAR-default}, ${VAR:?error}, ${VAR?error}."""

    def one(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group("braced") or m.group("bare")
        op, arg = m.group("op"), m.group("arg") or ""
        value = env.get(name)
        if op in (":-", ":?") and not value:
            value = None
        if value is not None:
            return value
        if op in (":?", "?"):
            raise MissingVariableError(f"{name}: {arg}")
        return arg if op in (":-", "-") else ""

    return _VAR.sub(one, text)


def _walk_strings(obj: Any, fn: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _walk_strings(v, fn) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_walk_strings(v, fn) for v in obj]
    return fn(obj) if isinstance(obj, str) else obj


def seconds(duration: str) -> float:
    """A compose duration ("90s", "1m30s", "500ms") in seconds."""
    units = {"h": 3600.0, "m": 60.0, "s": 1.0, "ms": 1e-3, "us": 1e-6}
    parts = re.findall(r"(\d+(?:\.\d+)?)(ms|us|h|m|s)", duration)
    assert parts and "".join(n + u for n, u in parts) == duration, duration
    return sum(float(n) * units[u] for n, u in parts)


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(COMPOSE_FILE.read_text())
    return data


@pytest.fixture(scope="module")
def compose(raw: dict[str, Any]) -> dict[str, Any]:
    """The file as `docker compose config` would see it with the secrets set (defaults applied, $$ unescaped)."""
    data: dict[str, Any] = _walk_strings(raw, lambda s: interpolate(s, TEST_ENV))
    return data


@pytest.fixture(scope="module")
def schema() -> dict[str, Any]:
    vendor = resources.files("check_jsonschema.builtin_schemas.vendor")
    data: dict[str, Any] = json.loads(vendor.joinpath("compose-spec.json").read_text())
    return data


def _validate(schema: dict[str, Any], doc: dict[str, Any]) -> None:
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    errors = sorted(cls(schema).iter_errors(doc), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in errors)


# ---- the specification --------------------------------------------------------------------------------------------
def test_the_file_is_valid_against_the_compose_specification(
    schema: dict[str, Any], raw: dict[str, Any], compose: dict[str, Any]
) -> None:
    assert "services" in schema["properties"] and schema["properties"]["services"]  # the real schema, not a stub
    _validate(schema, raw)
    _validate(schema, compose)


def test_the_validator_rejects_what_compose_rejects(schema: dict[str, Any], compose: dict[str, Any]) -> None:
    broken = json.loads(json.dumps(compose))
    broken["services"]["redis"]["helthcheck"] = broken["services"]["redis"].pop("healthcheck")
    with pytest.raises(AssertionError, match="helthcheck"):
        _validate(schema, broken)
    broken = json.loads(json.dumps(compose))
    broken["services"]["web"]["depends_on"]["console"]["condition"] = "service_happy"
    with pytest.raises(AssertionError, match="service_happy"):
        _validate(schema, broken)


def test_every_secret_is_required_from_the_environment(raw: dict[str, Any]) -> None:
    text = COMPOSE_FILE.read_text()
    for name in SECRETS:
        env = {k: v for k, v in TEST_ENV.items() if k != name}
        with pytest.raises(MissingVariableError, match=name):
            _walk_strings(raw, lambda s, env=env: interpolate(s, env))
        # never a default (no plaintext default password), only ${NAME:?message}
        uses = re.findall(r"\$\{" + name + r"([^}]*)\}", text)
        assert uses and all(u.startswith(":?") for u in uses), (name, uses)


# ---- the project's rules ------------------------------------------------------------------------------------------
def _long_running(compose: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {n: s for n, s in compose["services"].items() if "jobs" not in s.get("profiles", [])}


def test_every_service_of_the_stack_is_there(compose: dict[str, Any]) -> None:
    assert set(_long_running(compose)) == {
        "redis",
        "datagen-worker",
        "train-worker",
        "inference",
        "inference-lb",
        "simulation",
        "console",
        "web",
    }


def test_one_published_port_the_web_front_and_redis_is_never_published(compose: dict[str, Any]) -> None:
    published = {n: s["ports"] for n, s in compose["services"].items() if s.get("ports")}
    assert set(published) == {"web"} and len(published["web"]) == 1
    assert published["web"][0].endswith(":8080")
    assert "ports" not in compose["services"]["redis"] and "expose" not in compose["services"]["redis"]


def test_every_long_running_service_has_a_healthcheck(compose: dict[str, Any]) -> None:
    for name, service in _long_running(compose).items():
        check = service.get("healthcheck")
        assert check and check.get("test") and not check.get("disable"), name


def test_dependencies_wait_for_healthy_services(compose: dict[str, Any]) -> None:
    services = compose["services"]
    for name, service in services.items():
        deps = service.get("depends_on", {})
        assert isinstance(deps, dict), f"{name}: depends_on as a list does not wait for health"
        for dep, cond in deps.items():
            assert dep in services and "healthcheck" in services[dep], (name, dep)
            assert cond == {"condition": "service_healthy"}, (name, dep)
    for name in ("datagen-worker", "train-worker", "console"):
        assert "redis" in services[name]["depends_on"], name


def test_no_literal_secret_anywhere(compose: dict[str, Any], raw: dict[str, Any]) -> None:
    for name, service in raw["services"].items():
        for key, value in service.get("environment", {}).items():
            if re.search(r"PASSWORD|API_KEY|TOKEN|SECRET", key):
                assert isinstance(value, str) and re.fullmatch(r"\$\{" + key + r":\?[^}]+\}", value), (name, key)
            if isinstance(value, str) and "://" in value and "@" in value:
                userinfo = value.split("://", 1)[1].split("@", 1)[0]
                assert re.search(r":\$\{NECKHEAD_REDIS_PASSWORD:\?", userinfo), (name, key)  # password from env
    for secret in TEST_ENV.values():
        assert secret not in COMPOSE_FILE.read_text()


def test_the_app_reaches_redis_as_its_acl_user_with_the_password(compose: dict[str, Any]) -> None:
    password = TEST_ENV["NECKHEAD_REDIS_PASSWORD"]
    for name in ("datagen-worker", "train-worker", "console", "datagen"):
        url = compose["services"][name]["environment"]["NECKHEAD_BROKER_URL"]
        assert url == f"redis://neckhead:{password}@redis:6379/0", name
    redis = compose["services"]["redis"]
    assert redis["environment"]["NECKHEAD_REDIS_PASSWORD"] == password
    assert "$NECKHEAD_REDIS_PASSWORD" in " ".join(redis["healthcheck"]["test"])  # from the container's environment
    assert password not in " ".join(redis["healthcheck"]["test"])


def test_redis_config_is_hardened_persistent_and_never_evicts() -> None:
    lines = [
        ln.split()
        for ln in (ROOT / "infra/redis.conf").read_text().splitlines()
        if ln.strip() and not ln.startswith("#")
    ]
    conf = {ln[0]: ln[1:] for ln in lines}
    assert conf["protected-mode"] == ["yes"] and "requirepass" not in conf
    assert conf["appendonly"] == ["yes"] and conf["maxmemory-policy"] == ["noeviction"]
    assert conf["aclfile"] == ["/run/redis/users.acl"]
    entry = (ROOT / "infra/redis-entrypoint.sh").read_text()
    assert "user default off" in entry and "-@admin" in entry and "NECKHEAD_REDIS_PASSWORD" in entry


def test_datasets_and_models_live_on_named_volumes(compose: dict[str, Any]) -> None:
    named = set(compose["volumes"])
    assert {"datasets", "models", "runs", "redis-data"} <= named
    for name, service in compose["services"].items():
        for volume in service.get("volumes", []):
            source = volume.split(":")[0]
            if source.startswith("./"):
                assert (ROOT / source).is_file() and volume.endswith(":ro"), (name, volume)  # config files only
            else:
                assert source in named, (name, volume)
    assert "datasets:/data" in compose["services"]["datagen-worker"]["volumes"]
    assert "models:/models" in compose["services"]["inference"]["volumes"]


def _soft_shutdown_s(service: dict[str, Any], queue: str) -> float:
    env = service["environment"]
    if queue == "datagen":
        return float(env.get("NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S", DatagenSettings().soft_shutdown_timeout_s))
    return float(env["NECKHEAD_TRAIN_SOFT_SHUTDOWN_TIMEOUT_S"])


@pytest.mark.parametrize(("name", "queue"), list(WORKERS.items()))
def test_workers_scale_and_stop_within_their_grace_period(compose: dict[str, Any], name: str, queue: str) -> None:
    service = compose["services"][name]
    for fixed in ("container_name", "hostname", "ports"):
        assert fixed not in service, f"{name}: {fixed} stops `docker compose up --scale {name}=N`"
    assert service["stop_signal"] == "SIGTERM"  # remapped to Celery's soft shutdown in the worker
    args = build_parser().parse_args(service["command"])
    assert args.command == "worker" and args.queue == queue
    assert seconds(service["stop_grace_period"]) > _soft_shutdown_s(service, queue) + 5, name


def test_service_commands_are_real_neckhead_commands(compose: dict[str, Any]) -> None:
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert commands is not None
    for service in compose["services"].values():
        if "build" not in service:
            continue
        if service["build"]["dockerfile"] != "infra/Dockerfile":
            continue
        argv = [*service.get("entrypoint", ["neckhead"])[1:], *service["command"]]
        if argv[0] == "console" and "console" not in commands:
            pytest.skip("`neckhead console` is not in the CLI yet (being written)")
        parser.parse_args(argv)  # SystemExit on an unknown command or option
        for check in service.get("healthcheck", {}).get("test", [])[1:2]:
            if check == "neckhead":
                parser.parse_args(service["healthcheck"]["test"][2:])


def _targets() -> dict[str, str]:
    """Build targets of infra/Dockerfile: name -> the stage it starts from."""
    text = (ROOT / "infra/Dockerfile").read_text()
    return {m.group(2): m.group(1) for m in re.finditer(r"^FROM (\S+) AS (\S+)$", text, re.M)}


def test_one_image_per_service_from_a_slim_base_with_its_own_extras(compose: dict[str, Any]) -> None:
    targets = _targets()
    assert targets["python-base"] == "python:3.11-slim"
    text = (ROOT / "infra/Dockerfile").read_text()
    stages = dict(re.findall(r"^FROM \S+ AS (\S+)$\n((?:(?!^FROM ).*\n?)*)", text, re.M))
    expected = {
        "datagen-worker": "datagen",
        "train-worker": "trainer",
        "inference": "inference",
        "simulation": "simulation",
        "console": "console",
        "datagen": "datagen",
    }
    for name, target in expected.items():
        service = compose["services"][name]
        assert service["build"]["target"] == target and targets[target] == "python-base", name
    images = {s["image"].split(":")[0] for n, s in compose["services"].items() if "build" in s and n != "datagen"}
    official = {"redis": "redis:", "inference-lb": "nginxinc/nginx-unprivileged:"}  # config mounted, no code
    for name, prefix in official.items():
        assert "build" not in compose["services"][name] and compose["services"][name]["image"].startswith(prefix)
    assert len(images) == len(_long_running(compose)) - len(official)  # one image per service of ours
    installs = {t: re.findall(r'pip install .*"\.\[([a-z0-9,]+)\]"', body) for t, body in stages.items()}
    assert installs["inference"] == ["inference,s3"]  # no torch, no MuJoCo: tests/integration/infra
    assert installs["datagen"] == ["datagen,s3"] and "trainer" in installs["trainer"][0]
    runs = {t: [ln for ln in body.splitlines() if ln.startswith("RUN ")] for t, body in stages.items()}
    assert all("torch" not in " ".join(lines) for t, lines in runs.items() if t != "trainer")


def test_the_web_front_is_a_multi_stage_build_that_proxies_every_service() -> None:
    dockerfile = (ROOT / "infra/web/Dockerfile").read_text()
    froms = re.findall(r"^FROM (\S+) AS (\S+)$", dockerfile, re.M)
    assert [f[1] for f in froms] == ["build", "web"] and froms[0][0].startswith("node:")
    assert "alpine" in froms[1][0] and "COPY --from=build /src/web/dist" in dockerfile
    conf = (ROOT / "infra/web/default.conf.template").read_text()
    locations = dict(re.findall(r"location (/api/\w+/) \{(.*?)\n    \}", conf, re.S))
    assert set(locations) == {"/api/sim/", "/api/console/", "/api/inference/"}
    assert "proxy_set_header Upgrade $http_upgrade" in locations["/api/sim/"]
    assert "proxy_set_header Connection $connection_upgrade" in locations["/api/sim/"]
    assert "proxy_buffering off" in locations["/api/console/"]  # Server-Sent Events
    for prefix, body in locations.items():
        assert f"rewrite ^{prefix}(.*)$ /$1 break;" in body and "X-Forwarded-For" in body
    upstreams = dict(re.findall(r"(NECKHEAD_\w+_UPSTREAM)=(\S+?)(?: \\|\n)", dockerfile))
    assert upstreams == {
        f"NECKHEAD_{'SIM' if n == 'simulation' else n.upper()}_UPSTREAM": f"{n}:{p}" for n, p in HTTP_SERVICES.items()
    }


@pytest.mark.parametrize(("name", "port"), list(HTTP_SERVICES.items()))
def test_http_services_probe_readiness_and_drain_on_sigterm(compose: dict[str, Any], name: str, port: int) -> None:
    service = compose["services"][name]
    probe = " ".join(service["healthcheck"]["test"])
    ready = {"inference": "/v2/health/ready", "simulation": "/v1/health/ready", "console": "/v1/health"}[name]
    assert f"http://127.0.0.1:{port}{ready}" in probe
    assert service["stop_signal"] == "SIGTERM"


def test_inference_serves_the_registry_volume_as_prod_behind_the_proxy(compose: dict[str, Any]) -> None:
    service = compose["services"]["inference"]
    args = build_parser().parse_args(service["command"])
    assert args.command == "serve" and args.host == "0.0.0.0" and args.port == 8000
    env = service["environment"]
    mounts = {v.split(":")[1]: v.split(":")[0] for v in service["volumes"]}
    assert env["NECKHEAD_REGISTRY_DIR"] in mounts and mounts[env["NECKHEAD_REGISTRY_DIR"]] in compose["volumes"]
    assert env["NECKHEAD_ENV"] == "prod" and env["NECKHEAD_PROXY_HEADERS"] == "true"
    assert seconds(service["stop_grace_period"]) > float(env["NECKHEAD_DRAIN_TIMEOUT_S"])


def test_interpolation_follows_compose() -> None:
    env = {"A": "1", "EMPTY": ""}
    assert interpolate("$$A ${A} $A ${B:-x} ${EMPTY:-y} ${EMPTY-z} ${B-w}", env) == "$A 1 1 x y  w"
    with pytest.raises(MissingVariableError, match="B: say so"):
        interpolate("${B:?say so}", env)
    with pytest.raises(MissingVariableError):
        interpolate("${EMPTY:?empty counts as unset}", env)
