"""infra/k8s, checked statically: the base and the dev overlay rendered (a small kustomize renderer for what these
files use, held equal to `kubectl kustomize` wherever kubectl is installed), every built-in object validated
against the Kubernetes OpenAPI schemas (kubernetes-validate, strict: unknown fields are errors, offline), KEDA's
objects against KEDA's CRD types (cloudcoil-models-keda, generated from the KEDA v2.16.1 CRDs; unknown fields are
errors too), plus the project's rules: probes, resources, PodDisruptionBudgets, Redis reachable only from the app,
secrets only by reference, KEDA on the queues' Redis lists without scale to zero, grace periods above the soft
shutdown."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

import kubernetes_validate
import pytest
import yaml

from neckhead.datagen.settings import DatagenSettings
from neckhead.trainer_service.settings import TRAIN_QUEUE

ROOT = Path(__file__).resolve().parents[3]
K8S = ROOT / "infra" / "k8s"
KUBE_VERSION = "1.32.0"
"""The oldest Kubernetes these manifests target (kubernetes-validate ships its schemas)."""
LAYOUTS = {"base": ("neckhead", K8S / "base"), "dev": ("neckhead-dev", K8S / "overlays" / "dev")}
HTTP = {
    "inference": ("/v2/health/live", "/v2/health/ready"),
    "simulation": ("/v1/health/live", "/v1/health/ready"),
    "console": ("/v1/health", "/v1/health"),
    "web": ("/healthz", "/healthz"),
}
QUEUES = {"datagen-worker": DatagenSettings().queue, "train-worker": TRAIN_QUEUE}
SOFT_SHUTDOWN_ENV = {
    "datagen-worker": "NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S",
    "train-worker": "NECKHEAD_TRAIN_SOFT_SHUTDOWN_TIMEOUT_S",
}


# ---- rendering ----------------------------------------------------------------------------------------------------
def _pointer(path: str) -> list[str]:
    return [p.replace("~1", "/").replace("~0", "~") for p in path.lstrip("/").split("/")]


def _json_patch(obj: dict[str, Any], ops: list[dict[str, Any]]) -> None:
    """RFC 6902 add / replace / remove (what the overlays use); a missing path is an error, as in kustomize."""
    for op in ops:
        *parents, last = _pointer(op["path"])
        node: Any = obj
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node[part]
        key: Any = int(last) if isinstance(node, list) and last != "-" else last
        exists = key < len(node) if isinstance(node, list) and key != "-" else key in node
        if op["op"] == "replace":
            assert exists, f"patch path {op['path']} does not exist"
            node[key] = op["value"]
        elif op["op"] == "add":
            if isinstance(node, list) and key == "-":
                node.append(op["value"])
            elif isinstance(node, list):
                node.insert(key, op["value"])
            else:
                node[key] = op["value"]
        elif op["op"] == "remove":
            del node[key]
        else:
            raise AssertionError(f"unsupported patch op {op['op']!r}")


def render(directory: Path) -> list[dict[str, Any]]:
    kust = yaml.safe_load((directory / "kustomization.yaml").read_text())
    supported = {"apiVersion", "kind", "namespace", "resources", "patches"}
    assert set(kust) <= supported, f"{directory}: the renderer knows only {supported}"
    objects: list[dict[str, Any]] = []
    for resource in kust.get("resources", []):
        path = directory / resource
        if path.is_dir():
            objects += render(path)
        else:
            objects += [d for d in yaml.safe_load_all(path.read_text()) if d]
    for patch in kust.get("patches", []):
        target, ops = patch["target"], yaml.safe_load(patch["patch"])
        hits = [o for o in objects if o["kind"] == target["kind"] and o["metadata"]["name"] == target["name"]]
        assert len(hits) == 1, f"patch target {target} matches {len(hits)} objects"
        _json_patch(hits[0], ops)
    if "namespace" in kust:
        for obj in objects:
            obj["metadata"]["namespace"] = kust["namespace"]
    return objects


def _key(obj: dict[str, Any]) -> tuple[str, str]:
    return obj["kind"], obj["metadata"]["name"]


@pytest.fixture(scope="module", params=list(LAYOUTS))
def layout(request: pytest.FixtureRequest) -> tuple[str, str, list[dict[str, Any]]]:
    namespace, directory = LAYOUTS[request.param]
    return request.param, namespace, render(directory)


def _by_kind(objects: list[dict[str, Any]], kind: str) -> dict[str, dict[str, Any]]:
    return {o["metadata"]["name"]: o for o in objects if o["kind"] == kind}


# ---- the renderer against kustomize itself --------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(LAYOUTS))
def test_the_render_equals_kubectl_kustomize(name: str) -> None:
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        pytest.skip("kubectl not installed: the Python render alone is validated")
    out = subprocess.run(
        [kubectl, "kustomize", str(LAYOUTS[name][1])], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    theirs = {_key(d): d for d in yaml.safe_load_all(out) if d}
    ours = {_key(d): d for d in render(LAYOUTS[name][1])}
    assert theirs == ours


# ---- the schemas --------------------------------------------------------------------------------------------------
def test_every_built_in_object_is_valid_against_the_kubernetes_schemas(layout: Any) -> None:
    _, _, objects = layout
    built_in = [o for o in objects if not o["apiVersion"].startswith("keda.sh/")]
    assert {o["kind"] for o in built_in} == {
        "Deployment",
        "Service",
        "PodDisruptionBudget",
        "NetworkPolicy",
        "ConfigMap",
        "PersistentVolumeClaim",
    }
    for obj in built_in:
        kubernetes_validate.validate(obj, KUBE_VERSION, strict=True)  # raises ValidationError with the path


def test_the_validator_is_strict_about_unknown_fields_and_types() -> None:
    deployment = _by_kind(render(LAYOUTS["base"][1]), "Deployment")["inference"]
    typo = copy.deepcopy(deployment)
    typo["spec"]["template"]["spec"]["containers"][0]["readinesProbe"] = {"httpGet": {"path": "/", "port": 80}}
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(typo, KUBE_VERSION, strict=True)
    wrong = copy.deepcopy(deployment)
    wrong["spec"]["replicas"] = "two"
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(wrong, KUBE_VERSION, strict=True)


def _keda_check(obj: dict[str, Any]) -> None:
    """Validate against KEDA's CRD types; a field they drop (unknown to the CRD) is an error too."""
    from cloudcoil.models.keda import v1alpha1

    model = {"ScaledObject": v1alpha1.ScaledObject, "TriggerAuthentication": v1alpha1.TriggerAuthentication}
    parsed = model[obj["kind"]].model_validate(obj)
    back = json.loads(parsed.model_dump_json(by_alias=True, exclude_unset=True))
    assert back == obj, f"{obj['kind']}/{obj['metadata']['name']}: fields unknown to KEDA's CRD"


def test_keda_objects_are_valid_against_keda_crd_types(layout: Any) -> None:
    _, _, objects = layout
    keda = [o for o in objects if o["apiVersion"].startswith("keda.sh/")]
    assert sorted(_key(o) for o in keda) == [
        ("ScaledObject", "datagen-worker"),
        ("ScaledObject", "train-worker"),
        ("TriggerAuthentication", "neckhead-redis"),
    ]
    for obj in keda:
        _keda_check(obj)


def test_the_keda_check_rejects_what_keda_rejects() -> None:
    from pydantic import ValidationError

    scaled = _by_kind(render(LAYOUTS["base"][1]), "ScaledObject")["datagen-worker"]
    for mutate in (
        lambda s: s["spec"].pop("scaleTargetRef"),
        lambda s: s["spec"].update(minReplicaCount="one"),
        lambda s: s["spec"]["triggers"][0].pop("type"),
        lambda s: s["spec"].update(minReplicas=1),
    ):
        broken = copy.deepcopy(scaled)
        mutate(broken)
        with pytest.raises((ValidationError, AssertionError)):
            _keda_check(broken)


# ---- the project's rules ------------------------------------------------------------------------------------------
def _containers(deployment: dict[str, Any]) -> list[dict[str, Any]]:
    containers: list[dict[str, Any]] = deployment["spec"]["template"]["spec"]["containers"]
    return containers


def _env(container: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {e["name"]: e for e in container.get("env", [])}


def test_every_service_is_deployed_with_resources_and_a_disruption_budget(layout: Any) -> None:
    _, _, objects = layout
    deployments, pdbs = _by_kind(objects, "Deployment"), _by_kind(objects, "PodDisruptionBudget")
    assert set(deployments) == {"redis", "datagen-worker", "train-worker", "inference", "simulation", "console", "web"}
    for name, deployment in deployments.items():
        for container in _containers(deployment):
            resources = container["resources"]
            assert {"cpu", "memory"} <= set(resources["requests"]) and {"cpu", "memory"} <= set(resources["limits"])
        if name != "redis":  # one replica on one AOF volume (Recreate): a budget would only block node drains
            selector = pdbs[name]["spec"]["selector"]["matchLabels"]
            assert selector == deployment["spec"]["selector"]["matchLabels"], name
    services = _by_kind(objects, "Service")
    assert set(services) == {"redis", *HTTP}


@pytest.mark.parametrize("name", list(HTTP))
def test_http_services_probe_liveness_and_readiness_separately(layout: Any, name: str) -> None:
    _, _, objects = layout
    container = _containers(_by_kind(objects, "Deployment")[name])[0]
    live, ready = HTTP[name]
    assert container["livenessProbe"]["httpGet"]["path"] == live
    assert container["readinessProbe"]["httpGet"]["path"] == ready
    port = container["ports"][0]
    assert container["readinessProbe"]["httpGet"]["port"] == port["name"]
    service = _by_kind(objects, "Service")[name]
    assert service["spec"]["ports"][0]["targetPort"] == port["name"]


def test_redis_is_reachable_only_from_the_apps_pods(layout: Any) -> None:
    _, _, objects = layout
    policy = _by_kind(objects, "NetworkPolicy")["redis-clients-only"]
    assert policy["spec"]["podSelector"]["matchLabels"] == {"app.kubernetes.io/name": "redis"}
    assert policy["spec"]["policyTypes"] == ["Ingress"]
    sources = policy["spec"]["ingress"][0]["from"]
    assert sources[0] == {"podSelector": {"matchLabels": {"neckhead.io/redis-client": "true"}}}
    assert sources[1]["namespaceSelector"]["matchLabels"] == {"kubernetes.io/metadata.name": "keda"}
    for name, deployment in _by_kind(objects, "Deployment").items():
        labels = deployment["spec"]["template"]["metadata"]["labels"]
        uses_redis = any("NECKHEAD_BROKER_URL" in _env(c) for c in _containers(deployment))
        assert (labels.get("neckhead.io/redis-client") == "true") == uses_redis, name


def test_secrets_only_by_reference_and_the_broker_url_carries_the_acl_user(layout: Any) -> None:
    _, _, objects = layout
    assert not [o for o in objects if o["kind"] == "Secret"]  # created out of band, never in the repository
    refs = set()
    for deployment in _by_kind(objects, "Deployment").values():
        for container in _containers(deployment):
            env = _env(container)
            for name, entry in env.items():
                if any(word in name for word in ("PASSWORD", "API_KEY", "TOKEN", "SECRET")):
                    ref = entry["valueFrom"]["secretKeyRef"]
                    assert "value" not in entry and ref["name"] == "neckhead-secrets", name
                    refs.add(ref["key"])
            if "NECKHEAD_BROKER_URL" in env:
                assert env["NECKHEAD_BROKER_URL"]["value"] == "redis://neckhead:$(NECKHEAD_REDIS_PASSWORD)@redis:6379/0"
                names = list(env)
                assert names.index("NECKHEAD_REDIS_PASSWORD") < names.index("NECKHEAD_BROKER_URL")  # $(VAR) order
    assert refs == {"redis-password", "api-key", "sim-token"}
    auth = _by_kind(objects, "TriggerAuthentication")["neckhead-redis"]
    assert auth["spec"]["secretTargetRef"] == [
        {"parameter": "password", "name": "neckhead-secrets", "key": "redis-password"}
    ]


def test_redis_runs_the_same_config_and_entrypoint_as_compose(layout: Any) -> None:
    _, _, objects = layout
    data = _by_kind(objects, "ConfigMap")["redis-config"]["data"]
    assert data["redis.conf"] == (ROOT / "infra/redis.conf").read_text()
    assert data["redis-entrypoint.sh"] == (ROOT / "infra/redis-entrypoint.sh").read_text()
    redis = _by_kind(objects, "Deployment")["redis"]
    assert redis["spec"]["replicas"] == 1 and redis["spec"]["strategy"] == {"type": "Recreate"}


@pytest.mark.parametrize("name", list(QUEUES))
def test_keda_scales_workers_on_their_queue_list_and_never_to_zero(layout: Any, name: str) -> None:
    _, namespace, objects = layout
    scaled = _by_kind(objects, "ScaledObject")[name]
    spec = scaled["spec"]
    assert spec["scaleTargetRef"] == {"name": name} and name in _by_kind(objects, "Deployment")
    assert spec["minReplicaCount"] >= 1 and "idleReplicaCount" not in spec  # no scale to zero (see the manifest)
    trigger = spec["triggers"][0]
    assert trigger["type"] == "redis" and trigger["metadata"]["listName"] == QUEUES[name]
    assert trigger["metadata"]["address"] == f"redis.{namespace}.svc.cluster.local:6379"  # KEDA's own namespace
    assert trigger["metadata"]["username"] == "neckhead" and trigger["authenticationRef"] == {"name": "neckhead-redis"}


@pytest.mark.parametrize("name", list(QUEUES))
def test_workers_stop_within_their_grace_period(layout: Any, name: str) -> None:
    _, _, objects = layout
    deployment = _by_kind(objects, "Deployment")[name]
    container = _containers(deployment)[0]
    soft = float(_env(container)[SOFT_SHUTDOWN_ENV[name]]["value"])
    assert deployment["spec"]["template"]["spec"]["terminationGracePeriodSeconds"] > soft + 5
    assert container["args"][:3] == ["worker", "--queue", name.split("-")[0]]


def test_the_queues_prefetch_one_so_queued_work_stays_visible_to_keda() -> None:
    from neckhead.datagen.app import create_app as datagen_app
    from neckhead.trainer_service.app import create_app as train_app
    from neckhead.trainer_service.settings import TrainServiceSettings

    assert datagen_app(DatagenSettings()).conf.worker_prefetch_multiplier == 1
    train = train_app(TrainServiceSettings())
    assert train.conf.worker_prefetch_multiplier == 1 and train.conf.task_acks_late


def test_web_upstreams_are_the_services_of_its_namespace(layout: Any) -> None:
    _, namespace, objects = layout
    env = _env(_containers(_by_kind(objects, "Deployment")["web"])[0])
    ports = {n: s["spec"]["ports"][0]["port"] for n, s in _by_kind(objects, "Service").items()}
    for var, service in (
        ("NECKHEAD_SIM_UPSTREAM", "simulation"),
        ("NECKHEAD_CONSOLE_UPSTREAM", "console"),
        ("NECKHEAD_INFERENCE_UPSTREAM", "inference"),
    ):
        assert env[var]["value"] == f"{service}.{namespace}.svc.cluster.local:{ports[service]}"


def test_dev_allows_the_chaos_knob_and_the_base_does_not() -> None:
    for name, env_value in (("base", "prod"), ("dev", "dev")):
        deployments = _by_kind(render(LAYOUTS[name][1]), "Deployment")
        for worker in QUEUES:
            assert _env(_containers(deployments[worker])[0])["NECKHEAD_ENV"]["value"] == env_value
