"""`neckhead up`: the whole stack as local processes, specs for the supervisor (`neckhead.stack.supervisor`).

In dependency order: the broker (a reachable Redis, or the embedded farm: nothing to start), the datagen and the
train workers, the inference API over the registry's newest models as N replicas (`UpSettings.inference_replicas`,
NECKHEAD_UP_INFERENCE_REPLICAS, default 2; each health-checked and restarted on its own), the internal nginx that
balances them (`inference-lb`: the one URL the simulation service and the console use, so a dying replica costs
them nothing), the simulation service with named controllers pointing at it, the console, and nginx as the one
origin (its /api/inference/ is the same upstream of replicas). Everything is checked before anything starts (`plan`):
a port in use, an explicit broker that does not answer, no nginx, no built web app are one `neckhead: error:` line.

An empty registry gets a small model first (`bootstrap_steps`): a tiny dataset on the farm (or out/demo-data when
`make demo` left one) and a short SdA run, registered; both are one-shot commands with their progress in the log.
How small is `neckhead.stack.settings.BootstrapSettings` (NECKHEAD_UP_BOOTSTRAP_*: the grid, the time cap, ...).
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from neckhead.errors import NeckheadError
from neckhead.stack.nginx import (
    FAIL_TIMEOUT_S,
    INSTALL_HINT,
    Upstreams,
    find_nginx,
    nginx_argv,
    render_config,
    render_lb_config,
    write_prefix,
)
from neckhead.stack.settings import BootstrapSettings, UpSettings
from neckhead.stack.supervisor import ServiceSpec, free_port, http_probe, port_free

REPO_ROOT = Path(__file__).resolve().parents[3]
WEB_DIST = REPO_ROOT / "web" / "dist"
CELERY_READY = r"\S+@\S+ ready\.$"
ARCH_CONTROLLERS = ("sda", "shallow", "state")
"""Named controllers of the viewer's switch, each the newest registered model of that architecture."""


class StackError(NeckheadError):
    """`neckhead up` cannot start: a port in use, an unreachable broker, no nginx, no web build, a bad registry."""


@dataclass(frozen=True)
class UpConfig:
    port: int = 8080
    host: str = "127.0.0.1"
    broker: str | None = None
    """--broker: a redis:// URL or 'embedded'; None: $NECKHEAD_BROKER_URL if set, else embedded."""
    registry: Path | str = Path("out/registry")
    """A directory, or an fsspec URL (s3://bucket/prefix: credentials from the environment, as `serve` takes)."""
    data_root: Path = Path("out/data")
    runs_root: Path = Path("out/runs")
    state_dir: Path = Path("out/stack")
    web_dir: Path = WEB_DIST
    datagen_concurrency: int = 1
    restart: bool = True
    env: Mapping[str, str] = field(default_factory=lambda: dict(os.environ))


@dataclass(frozen=True)
class Broker:
    url: str | None
    """None: the embedded farm."""
    explicit: bool

    def describe(self) -> str:
        from neckhead.queue_common import redact

        return "embedded" if self.url is None else redact(self.url)


@dataclass(frozen=True)
class Models:
    serve: list[str]
    """Registry names the inference API serves (each its promoted version, else its newest)."""
    controllers: dict[str, str]
    """Controller name (sda, shallow, state) -> registry name."""
    newest: str


@dataclass
class Plan:
    cfg: UpConfig
    broker: Broker
    nginx: str
    ports: dict[str, int]
    env: dict[str, str]
    bootstrap: list[ServiceSpec]
    replicas: int = 2
    """Inference API replicas: ports `inference-1` ... in `ports`; `inference` is their internal balancer's."""

    @property
    def url(self) -> str:
        return f"http://{self.cfg.host}:{self.cfg.port}"


# --- checks ------------------------------------------------------------------------------------------------------


def resolve_broker(cfg: UpConfig) -> Broker:
    """--broker, else $NECKHEAD_BROKER_URL, else embedded; a Redis URL given either way must answer a PING now."""
    given = cfg.broker if cfg.broker is not None else cfg.env.get("NECKHEAD_BROKER_URL") or None
    flag = "--broker" if cfg.broker is not None else "NECKHEAD_BROKER_URL"
    if given is None or given == "embedded":
        return Broker(None, explicit=given is not None)
    from urllib.parse import urlsplit

    from neckhead.queue_common import redact

    if urlsplit(given).scheme not in ("redis", "rediss"):
        raise StackError(f"{flag}: need redis://HOST:PORT/DB or 'embedded', got {redact(given)!r}")
    import redis

    try:
        redis.Redis.from_url(given, socket_connect_timeout=2.0, socket_timeout=2.0).ping()
    except (redis.RedisError, OSError, ValueError) as exc:
        raise StackError(
            f"{flag}: no Redis answers at {redact(given)} ({exc}); start it, or use --broker embedded"
        ) from exc
    return Broker(given, explicit=True)


def dataset_complete(path: Path) -> bool:
    try:
        manifest = json.loads((path / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("status") == "complete"


def registry_arg(registry: Path | str) -> str:
    """The registry as the services' --registry / NECKHEAD_REGISTRY_DIR: a URL as given, a directory absolute."""
    from neckhead.modelcard.registry import is_url

    return str(registry) if is_url(registry) else str(Path(registry).resolve())


def check_registry(registry: Path | str) -> None:
    """`Registry.check()` before anything starts: on S3 a missing bucket or refused credentials, locally a path that
    is not a directory; one StackError line. Nothing is created (an empty registry is bootstrapped later)."""
    from neckhead.modelcard.registry import Registry, RegistryError

    try:
        Registry(registry).check()
    except RegistryError as exc:
        raise StackError(f"--registry: {exc}") from exc


def choose_models(registry: Path | str) -> Models | None:
    """The newest model of the registry (by its card's created_utc), and per architecture the newest of that arch;
    None for an empty registry."""
    from neckhead.modelcard.registry import Registry, RegistryError

    reg = Registry(registry)
    cards: list[tuple[str, str, str]] = []  # (created_utc, arch, name)
    try:
        for name in reg.list():
            latest = reg.versions(name)[-1]
            cards.append((str(latest.card["created_utc"]), str(latest.card["arch"]), name))
    except RegistryError as exc:
        raise StackError(f"--registry: {exc}") from exc
    if not cards:
        return None
    cards.sort()
    newest = cards[-1][2]
    controllers = {}
    for arch in ARCH_CONTROLLERS:
        of_arch = [c for c in cards if c[1] == arch]
        if of_arch:
            controllers[arch] = of_arch[-1][2]
    serve = sorted({newest, *controllers.values()}, key=lambda n: (n != newest, n))
    return Models(serve, controllers, newest)


def child_env(cfg: UpConfig, broker: Broker) -> dict[str, str]:
    env = dict(cfg.env)
    for key in (
        "NECKHEAD_BROKER_URL",
        "NECKHEAD_RESULT_BACKEND_URL",
        "NECKHEAD_PORT",
        "NECKHEAD_HOST",
        "NECKHEAD_MODELS",
        "NECKHEAD_SIM_PORT",
        "NECKHEAD_SIM_HOST",
        "NECKHEAD_CONSOLE_PORT",
    ):
        env.pop(key, None)
    if broker.url is not None:
        env["NECKHEAD_BROKER_URL"] = broker.url
    env.update(
        {
            "NECKHEAD_REGISTRY_DIR": registry_arg(cfg.registry),
            "NECKHEAD_DATA_ROOT": str(cfg.data_root.resolve()),
            "NECKHEAD_RUNS_ROOT": str(cfg.runs_root.resolve()),
            "PYTHONUNBUFFERED": "1",
        }
    )
    return env


def plan(cfg: UpConfig) -> Plan:
    """Every check of `neckhead up`, before anything starts; the ports and the bootstrap steps."""
    if not port_free(cfg.host, cfg.port):
        raise StackError(f"--port: {cfg.host}:{cfg.port} is in use; choose another port (--port P)")
    nginx = find_nginx(cfg.env)
    if nginx is None:
        where = (
            f"NECKHEAD_NGINX={cfg.env['NECKHEAD_NGINX']} is not an executable"
            if cfg.env.get("NECKHEAD_NGINX")
            else "no nginx found"
        )
        raise StackError(f"{where} (the stack's one origin is a real reverse proxy): {INSTALL_HINT}")
    if not (cfg.web_dir / "index.html").is_file() or not (cfg.web_dir / "console" / "index.html").is_file():
        raise StackError(
            f"the web app is not built ({cfg.web_dir} lacks index.html or console/index.html): "
            "npm ci --prefix web && npm run --prefix web build (`make setup`)"
        )
    broker = resolve_broker(cfg)
    with registry_env(cfg.env):
        check_registry(cfg.registry)
    with _settings_checked():
        boot, shape = _check_settings(cfg, broker)
    env = child_env(cfg, broker)
    ports = {"inference": free_port(), "sim": free_port(), "console": free_port()}
    ports.update({replica_name(i): free_port() for i in range(1, shape.inference_replicas + 1)})
    with registry_env(cfg.env):
        models = choose_models(cfg.registry)
    bootstrap = [] if models is not None else bootstrap_steps(cfg, env, boot)
    return Plan(cfg, broker, nginx, ports, env, bootstrap, shape.inference_replicas)


@contextmanager
def registry_env(env: Mapping[str, str]) -> Iterator[None]:
    """This process reads a registry on an object store with the stack's credentials (`cfg.env`'s AWS_*), as the
    services will: that environment swapped in for the check and the listing, fsspec's cached S3 clients dropped."""
    saved = dict(os.environ)
    try:
        os.environ.clear()
        os.environ.update(env)
        _clear_s3_clients()
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)
        _clear_s3_clients()


def _clear_s3_clients() -> None:
    s3fs = sys.modules.get("s3fs")  # only when a registry on S3 was opened
    if s3fs is not None:
        s3fs.S3FileSystem.clear_instance_cache()


def replica_name(i: int) -> str:
    """The service name of inference replica i (1-based): `inference-1`, `inference-2`, ..."""
    return f"inference-{i}"


@contextmanager
def _settings_checked() -> Iterator[None]:
    """pydantic's report of invalid NECKHEAD_* settings as one StackError line (its first problem)."""
    from pydantic import ValidationError

    try:
        yield
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        raise StackError(
            f"settings: {where + ': ' if where else ''}{str(first['msg']).removeprefix('Value error, ')}"
        ) from exc


def _check_settings(cfg: UpConfig, broker: Broker) -> tuple[BootstrapSettings, UpSettings]:
    """The services' own settings from the same environment, so a bad NECKHEAD_* value fails here, not mid-start;
    the bootstrap's settings and the stack's shape."""
    from neckhead.datagen.settings import DatagenSettings
    from neckhead.trainer_service.settings import TrainServiceSettings

    env = child_env(cfg, broker)
    saved = dict(os.environ)
    try:
        os.environ.clear()
        os.environ.update(env)
        DatagenSettings()
        TrainServiceSettings()
        return BootstrapSettings(), UpSettings()
    finally:
        os.environ.clear()
        os.environ.update(saved)


# --- the specs ---------------------------------------------------------------------------------------------------


def _neckhead(*args: str) -> list[str]:
    return [sys.executable, "-m", "neckhead.cli", *args]


def bootstrap_steps(cfg: UpConfig, env: dict[str, str], boot: BootstrapSettings | None = None) -> list[ServiceSpec]:
    """A small model for an empty registry: a dataset (out/demo-data if complete, else the bootstrap grid on the
    farm) and a short SdA run registered as `boot.name` (sda-fast)."""
    boot = boot or BootstrapSettings()
    steps = []
    if dataset_complete(boot.demo_data):
        data = boot.demo_data
    else:
        data = cfg.data_root / ("stack-tiny" if boot.grid == "tiny" else "stack-bootstrap")
        steps.append(
            ServiceSpec(
                "datagen",
                _neckhead(
                    "datagen", "--grid", boot.grid, "--out", str(data), "--workers", str(max(1, os.cpu_count() or 1))
                ),
                env=env,
                stop_timeout_s=30.0,
            )
        )
    run = cfg.runs_root / time.strftime("stack-sda-%Y%m%d-%H%M%S")
    steps.append(
        ServiceSpec(
            "train",
            _neckhead(
                "train",
                "--data",
                str(data),
                "--out",
                str(run),
                *boot.train_flags(),
                "--register",
                registry_arg(cfg.registry),
                "--name",
                boot.name,
            ),
            env=env,
            stop_timeout_s=15.0,
        )
    )
    return steps


def service_specs(p: Plan, work: Path) -> tuple[list[ServiceSpec], Models]:
    """The services in dependency order (the registry is read now: after the bootstrap)."""
    from neckhead.datagen.settings import DatagenSettings
    from neckhead.trainer_service.settings import TrainServiceSettings

    cfg, env, ports = p.cfg, p.env, p.ports
    with registry_env(env):
        models = choose_models(cfg.registry)
    if models is None:
        raise StackError(f"--registry: {cfg.registry} holds no model")
    saved = dict(os.environ)
    try:
        os.environ.clear()
        os.environ.update(env)
        datagen, train = DatagenSettings(), TrainServiceSettings()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    loop = "127.0.0.1"
    inference_url = f"http://{loop}:{ports['inference']}"  # the replicas' internal balancer
    broker_flag = p.broker.url if p.broker.url is not None else "embedded"
    controllers = {arch: f"{inference_url}/{name}" for arch, name in models.controllers.items()}
    default_controller = "sda" if "sda" in controllers else next(iter(controllers), "reflex")
    if not controllers:  # only mlp models: the newest as a named controller
        controllers = {models.newest: f"{inference_url}/{models.newest}"}
        default_controller = models.newest
    prefix = work / "nginx"
    conf = write_prefix(
        prefix,
        render_config(
            listen_host=cfg.host,
            port=cfg.port,
            web_dir=cfg.web_dir.resolve(),
            prefix=prefix,
            up=_upstreams(p),
            user="root" if os.geteuid() == 0 else None,
        ),
    )
    specs = [
        ServiceSpec(
            "datagen",
            _neckhead(
                "worker",
                "--queue",
                "datagen",
                "--concurrency",
                str(cfg.datagen_concurrency),
                "--broker",
                broker_flag,
                "--loglevel",
                "INFO",
            ),
            env=env,
            ready_line=CELERY_READY,
            ready_timeout_s=90.0,
            stop_timeout_s=datagen.soft_shutdown_timeout_s + 15,
            restart=cfg.restart,
            detail=f"queue {datagen.queue}, {cfg.datagen_concurrency} pool process(es)",
        ),
        ServiceSpec(
            "train",
            _neckhead("worker", "--queue", "train", "--broker", broker_flag, "--loglevel", "INFO"),
            env=env,
            ready_line=CELERY_READY,
            ready_timeout_s=120.0,
            stop_timeout_s=train.train_soft_shutdown_timeout_s + 15,
            restart=cfg.restart,
            detail=f"queue {train.train_queue}, one run at a time",
        ),
        *inference_specs(p, models, work),
        ServiceSpec(
            "sim",
            _neckhead(
                "sim",
                "--host",
                loop,
                "--port",
                str(ports["sim"]),
                "--controllers",
                json.dumps(controllers),
                "--controller",
                default_controller,
            ),
            env={**env, "NECKHEAD_SIM_WEB_DIR": str(cfg.web_dir.resolve())},
            probe=http_probe(f"http://{loop}:{ports['sim']}/v1/health/ready"),
            ready_timeout_s=90.0,
            stop_timeout_s=20.0,
            restart=cfg.restart,
            url=f"http://{loop}:{ports['sim']}",
            detail="controllers " + ", ".join(f"{k}={v.rsplit('/', 1)[-1]}" for k, v in controllers.items()),
        ),
        ServiceSpec(
            "console",
            _neckhead(
                "console",
                "--host",
                loop,
                "--port",
                str(ports["console"]),
                "--broker",
                broker_flag,
                "--data-root",
                str(cfg.data_root.resolve()),
                "--runs-root",
                str(cfg.runs_root.resolve()),
                "--registry",
                registry_arg(cfg.registry),
                "--inference-url",
                inference_url,
            ),
            env={
                **env,
                "NECKHEAD_WEB_DIR": str(cfg.web_dir.resolve()),
                "NECKHEAD_STATE_DIR": str((cfg.state_dir / "console").resolve()),
            },
            probe=http_probe(f"http://{loop}:{ports['console']}/v1/health"),
            ready_timeout_s=60.0,
            stop_timeout_s=20.0,
            restart=cfg.restart,
            url=f"http://{loop}:{ports['console']}",
        ),
        ServiceSpec(
            "web",
            nginx_argv(p.nginx, prefix, conf),
            env=env,
            probe=http_probe(f"http://{_connect_host(cfg.host)}:{cfg.port}/healthz"),
            ready_timeout_s=20.0,
            stop_signal=signal.SIGQUIT,
            stop_timeout_s=10.0,
            restart=cfg.restart,
            url=p.url + "/",
            detail=f"nginx: / viewer, /console, /api/sim/, /api/console/, /api/inference/ ({conf})",
        ),
    ]
    return specs, models


def _upstreams(p: Plan) -> Upstreams:
    replicas = tuple(p.ports[replica_name(i)] for i in range(1, p.replicas + 1))
    return Upstreams(sim=p.ports["sim"], console=p.ports["console"], inference=replicas)


def inference_specs(p: Plan, models: Models, work: Path) -> list[ServiceSpec]:
    """The inference API as `p.replicas` processes (each probed and restarted on its own, as k8s's replicas: 2), then
    the internal nginx over them (`inference-lb`), ready once a request through it reaches a ready replica."""
    cfg, loop = p.cfg, "127.0.0.1"
    serve_args: list[str] = []
    for name in models.serve:
        serve_args += ["--model", name]
    specs = []
    for i in range(1, p.replicas + 1):
        url = f"http://{loop}:{p.ports[replica_name(i)]}"
        specs.append(
            ServiceSpec(
                replica_name(i),
                _neckhead(
                    "serve",
                    "--host",
                    loop,
                    "--port",
                    str(p.ports[replica_name(i)]),
                    "--registry",
                    registry_arg(cfg.registry),
                    *serve_args,
                ),
                env={"NECKHEAD_ACCESS_LOG": "false", **p.env},  # one line per request floods the log: opt in
                probe=http_probe(f"{url}/v2/health/ready"),
                ready_timeout_s=90.0,
                stop_timeout_s=40.0,
                restart=cfg.restart,
                url=url,
                detail=f"replica {i}/{p.replicas}, models " + ", ".join(models.serve),
            )
        )
    prefix = work / "inference-lb"
    lb_url = f"http://{loop}:{p.ports['inference']}"
    conf = write_prefix(
        prefix,
        render_lb_config(
            port=p.ports["inference"],
            prefix=prefix,
            up=_upstreams(p),
            user="root" if os.geteuid() == 0 else None,
        ),
    )
    specs.append(
        ServiceSpec(
            "inference-lb",
            nginx_argv(p.nginx, prefix, conf),
            env=p.env,
            probe=http_probe(f"{lb_url}/v2/health/ready"),
            ready_timeout_s=20.0,
            stop_signal=signal.SIGQUIT,
            stop_timeout_s=10.0,
            restart=cfg.restart,
            url=lb_url,
            detail=f"nginx over {p.replicas} replica(s), max_fails=1 fail_timeout={FAIL_TIMEOUT_S}s, "
            f"next replica on error/timeout/502/503 ({conf})",
        )
    )
    return specs


def _connect_host(host: str) -> str:
    return "127.0.0.1" if host in ("0.0.0.0", "") else ("::1" if host == "::" else host)


def describe_command(spec: ServiceSpec) -> str:
    return shlex.join(str(a) for a in spec.argv)
