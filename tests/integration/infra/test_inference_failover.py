"""The simulation service and the console reach the inference API only through a balancer that survives a replica
dying: in docker-compose.yml `inference-lb` (`neckhead up`'s internal nginx, its config from the same generator),
on Kubernetes the `inference` Service in front of the Deployment's pods, whose readiness probe takes a dead or
unready pod out of the endpoints. Checked statically (no Docker engine, no cluster here), each rule with a file that
breaks it."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml

from neckhead.stack.nginx import COMPOSE_LB_TEMPLATE, FAIL_TIMEOUT_S, render_compose_lb_template

ROOT = Path(__file__).resolve().parents[3]
CALLERS = ("simulation", "console")
"""The services whose controllers / model listing call the inference API."""
REPLICATED = "inference"
RETRY = "proxy_next_upstream error timeout http_502 http_503 non_idempotent;"


def inference_urls(env: dict[str, Any]) -> list[str]:
    """The inference API URLs in a service's environment: the sim's named controllers, the console's API URL."""
    urls: list[str] = []
    if "NECKHEAD_SIM_CONTROLLERS" in env:
        urls += [v for v in json.loads(env["NECKHEAD_SIM_CONTROLLERS"]).values() if v.startswith("http")]
    if "NECKHEAD_INFERENCE_URL" in env:
        urls.append(env["NECKHEAD_INFERENCE_URL"])
    return urls


# ---- docker compose -----------------------------------------------------------------------------------------------
def _lb_template(compose: dict[str, Any], name: str) -> str | None:
    for volume in compose["services"][name].get("volumes", []):
        source, target = volume.split(":")[:2]
        if target.startswith("/etc/nginx/templates/") and source.startswith("./"):
            return (ROOT / source).read_text()
    return None


def compose_problems(compose: dict[str, Any], template: str | None = None) -> list[str]:
    """Every way the compose file lets a caller reach the inference API without failover (empty: none)."""
    services, problems = compose["services"], []
    replicas = services[REPLICATED].get("deploy", {}).get("replicas", 1)
    if replicas < 2:
        problems.append(f"{REPLICATED}: {replicas} replica(s): nothing to fail over to")
    for caller in CALLERS:
        env = services[caller].get("environment", {})
        urls = inference_urls(env)
        if not urls:
            problems.append(f"{caller}: no inference URL in its environment")
        for url in urls:
            host = urlsplit(url).hostname or ""
            if host == REPLICATED or host not in services:
                problems.append(f"{caller}: calls {url} directly, not through a balancer")
                continue
            text = template if template is not None else _lb_template(compose, host)
            if text is None:
                problems.append(f"{caller}: {host} is not an nginx balancer (no mounted template)")
                continue
            if not re.search(rf"server {REPLICATED}:\d+ resolve max_fails=\d+ fail_timeout=\d+s;", text):
                problems.append(f"{caller}: {host}'s upstream is not {REPLICATED}'s replicas with passive health")
            if RETRY not in text:
                problems.append(f"{caller}: {host} does not retry a failed request on the next replica")
            if services[caller].get("depends_on", {}).get(host) != {"condition": "service_healthy"}:
                problems.append(f"{caller}: does not wait for {host} to be healthy")
    return problems


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    return data


def test_compose_callers_reach_inference_only_through_the_balancer(compose: dict[str, Any]) -> None:
    assert compose_problems(compose) == []
    lb = compose["services"]["inference-lb"]
    assert "ports" not in lb and lb["depends_on"] == {"inference": {"condition": "service_healthy"}}
    assert "/v2/health/ready" in " ".join(lb["healthcheck"]["test"])  # healthy once a replica answers through it


def test_the_compose_balancer_config_is_the_generators(compose: dict[str, Any]) -> None:
    text = (ROOT / COMPOSE_LB_TEMPLATE).read_text()
    assert text == render_compose_lb_template(), "regenerate: neckhead.stack.nginx.write_compose_lb_template()"
    assert f"max_fails=1 fail_timeout={FAIL_TIMEOUT_S}s" in text and "zone neckhead_inference" in text
    assert _lb_template(compose, "inference-lb") == text


def test_a_compose_file_calling_inference_directly_is_refused(compose: dict[str, Any]) -> None:
    direct = copy.deepcopy(compose)
    direct["services"]["simulation"]["environment"]["NECKHEAD_SIM_CONTROLLERS"] = json.dumps(
        {"sda": "http://inference:8000/sda-fast"}
    )
    direct["services"]["console"]["environment"]["NECKHEAD_INFERENCE_URL"] = "http://inference:8000"
    problems = compose_problems(direct)
    assert any("simulation: calls http://inference:8000/sda-fast directly" in p for p in problems), problems
    assert any("console: calls http://inference:8000 directly" in p for p in problems), problems
    one = copy.deepcopy(compose)
    one["services"]["inference"]["deploy"]["replicas"] = 1
    assert compose_problems(one) == ["inference: 1 replica(s): nothing to fail over to"]


def test_a_balancer_without_retries_or_passive_health_is_refused(compose: dict[str, Any]) -> None:
    text = (ROOT / COMPOSE_LB_TEMPLATE).read_text()
    no_retry = text.replace(RETRY, "proxy_next_upstream off;")
    assert any("does not retry" in p for p in compose_problems(compose, no_retry))
    no_health = re.sub(r" max_fails=\d+ fail_timeout=\d+s", "", text)
    assert any("passive health" in p for p in compose_problems(compose, no_health))


# ---- Kubernetes ---------------------------------------------------------------------------------------------------
def _base_objects() -> list[dict[str, Any]]:
    base = ROOT / "infra" / "k8s" / "base"
    kust = yaml.safe_load((base / "kustomization.yaml").read_text())
    return [d for r in kust["resources"] for d in yaml.safe_load_all((base / r).read_text()) if d]


def _named(objects: list[dict[str, Any]], kind: str) -> dict[str, dict[str, Any]]:
    return {o["metadata"]["name"]: o for o in objects if o["kind"] == kind}


def k8s_problems(objects: list[dict[str, Any]]) -> list[str]:
    """Every way the manifests let a caller reach an inference pod that is dead or not ready (empty: none)."""
    deployments, services, problems = _named(objects, "Deployment"), _named(objects, "Service"), []
    inference = deployments[REPLICATED]
    labels = inference["spec"]["template"]["metadata"]["labels"]
    if inference["spec"].get("replicas", 1) < 2:
        problems.append(f"{REPLICATED}: fewer than 2 replicas: nothing to fail over to")
    container = inference["spec"]["template"]["spec"]["containers"][0]
    ready = container.get("readinessProbe")
    if not ready or not str(ready.get("httpGet", {}).get("path", "")).endswith("/health/ready"):
        problems.append(f"{REPLICATED}: no readiness probe on /health/ready: an unready pod stays in the endpoints")
    elif ready.get("periodSeconds", 10) * ready.get("failureThreshold", 3) > 10:
        problems.append(f"{REPLICATED}: a hung pod stays in the endpoints for more than 10 s")
    for caller in CALLERS:
        container = deployments[caller]["spec"]["template"]["spec"]["containers"][0]
        env = {e["name"]: e["value"] for e in container["env"] if "value" in e}
        for url in inference_urls(env):
            host = (urlsplit(url).hostname or "").split(".")[0]
            svc = services.get(host)
            if svc is None:
                problems.append(f"{caller}: {url} is not a Service (a pod's own name: no failover)")
                continue
            spec = svc["spec"]
            if spec.get("clusterIP") == "None":
                problems.append(f"{caller}: {host} is headless (DNS names single pods, nothing balances them)")
            selector = spec.get("selector", {})
            if not selector or any(labels.get(k) != v for k, v in selector.items()):
                problems.append(f"{caller}: the Service {host} does not select the {REPLICATED} pods")
    return problems


def test_k8s_callers_reach_inference_through_its_service_of_ready_pods() -> None:
    assert k8s_problems(_base_objects()) == []


def test_k8s_manifests_that_bypass_the_service_or_its_readiness_are_refused() -> None:
    objects = _base_objects()
    headless = copy.deepcopy(objects)
    _named(headless, "Service")[REPLICATED]["spec"]["clusterIP"] = "None"
    assert any("headless" in p for p in k8s_problems(headless))
    pod = copy.deepcopy(objects)
    for e in _named(pod, "Deployment")["console"]["spec"]["template"]["spec"]["containers"][0]["env"]:
        if e["name"] == "NECKHEAD_INFERENCE_URL":
            e["value"] = "http://inference-0.neckhead.pod:8000"
    assert any("console: http://inference-0" in p and "not a Service" in p for p in k8s_problems(pod))
    unready = copy.deepcopy(objects)
    del _named(unready, "Deployment")[REPLICATED]["spec"]["template"]["spec"]["containers"][0]["readinessProbe"]
    assert any("no readiness probe" in p for p in k8s_problems(unready))
    elsewhere = copy.deepcopy(objects)
    _named(elsewhere, "Service")[REPLICATED]["spec"]["selector"] = {"app.kubernetes.io/name": "web"}
    assert any("does not select" in p for p in k8s_problems(elsewhere))
