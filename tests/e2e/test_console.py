"""The console's dashboard (/console) in a real chromium against a real `neckhead console`, real workers on both
queues (datagen, train), a real `neckhead serve` and a private Redis (the processes and helpers of
tests/integration/console/svc_helpers.py). Every action goes through the page: the forms, the promote and cancel
buttons, the admin key field. One screenshot per test in out/e2e/<test name>.png.

The module shares one stack (the tests run in file order; each one that needs a dataset or a second model version
makes it through the API when an earlier test did not)."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from e2e_support import OUT, WEB_DIST

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration" / "console"))  # the console's helpers
from svc_helpers import TINY_TRAIN, Proc, RedisServer, clean_env, free_port, wait_for

from neckhead.bench.server_process import ServerProcess

pytestmark = pytest.mark.e2e

KEY = "console-e2e-key-0123456789"
MODEL = "tiny-sda"
DATASET = "farm-tiny"
RUN_CONFIG = {k: v for k, v in TINY_TRAIN.items() if k not in ("hidden",)}
"""TINY_TRAIN less `hidden` (the form's own field): what the run form's "more config" JSON carries."""


def _console(
    env: dict[str, str], roots: dict[str, Path], serve_url: str, tmp: Path, name: str, **extra: str
) -> tuple[Proc, str]:
    port = free_port()
    console_env = {
        **env,
        "NECKHEAD_DATA_ROOT": str(roots["data"]),
        "NECKHEAD_RUNS_ROOT": str(roots["runs"]),
        "NECKHEAD_REGISTRY_DIR": str(roots["registry"]),
        "NECKHEAD_INFERENCE_URL": serve_url,
        "NECKHEAD_STATE_DIR": str(tmp / f"state-{name}"),
        "NECKHEAD_POLL_S": "0.2",
        "NECKHEAD_WEB_DIR": str(WEB_DIST),
        **extra,
    }
    proc = Proc(["console", "--port", str(port)], console_env, tmp / f"{name}.log")
    url = f"http://127.0.0.1:{port}"
    wait_for(lambda: httpx.get(f"{url}/v1/health", timeout=2).status_code == 200, 30, f"the console ({name})")
    return proc, url


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    if not (WEB_DIST / "console" / "index.html").is_file():
        pytest.fail(
            f"the dashboard is not built ({WEB_DIST}/console/index.html missing): run `npm run --prefix web "
            "build` (or `make setup`)",
            pytrace=False,
        )
    from svc_helpers import tiny_dataset

    from neckhead.modelcard.registry import Registry
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    tmp = tmp_path_factory.mktemp("console-e2e")
    roots = {"data": tmp / "data", "runs": tmp / "runs", "registry": tmp / "registry"}
    redis = RedisServer(free_port(), tmp)
    redis.start()
    env = clean_env(
        NECKHEAD_BROKER_URL=redis.url,
        NECKHEAD_EMBEDDED_DIR=str(tmp / "emb"),
        NECKHEAD_HEARTBEAT_S="0.5",
        OMP_NUM_THREADS="1",
    )
    procs = [
        Proc(
            ["worker", "--queue", "datagen", "--concurrency", "1", "--loglevel", "WARNING"],
            env,
            tmp / "datagen-worker.log",
        ),
        Proc(["worker", "--queue", "train", "--loglevel", "WARNING"], env, tmp / "train-worker.log"),
    ]
    serve: ServerProcess | None = None
    try:
        # v1 of the model the inference API serves, trained here (on a dataset of its own) while the workers start
        fields = {k: v for k, v in TINY_TRAIN.items() if k != "finetune_max_epochs"}
        v1 = train_run(
            str(tiny_dataset(tmp / "v1-data")),
            tmp / "v1",
            preset_config("sda", "fast", **fields, finetune_max_epochs=2),
            progress=False,
            verify_data=False,
        )
        Registry(roots["registry"]).register(v1.run_dir, MODEL)
        serve = ServerProcess(MODEL, roots["registry"], env={"NECKHEAD_API_KEY": KEY}, log_path=tmp / "serve.log")
        serve.wait_ready()
        console, url = _console(env, roots, serve.url, tmp, "console", NECKHEAD_API_KEY=KEY)
        procs.append(console)
        wait_for(lambda: httpx.get(f"{url}/v1/health").json()["broker"] == "up", 30, "the console's broker")
        wait_for(
            lambda: all(q["alive"] for q in httpx.get(f"{url}/v1/workers").json()["queues"].values()),
            90,
            "a worker on each queue",
        )
        yield {"url": url, "serve": serve, "redis": redis, "roots": roots, "env": env, "tmp": tmp, "procs": procs}
    finally:
        for p in procs:
            p.stop(5)
        if serve is not None:
            serve.stop()
        redis.stop()


class Page:
    """One dashboard tab: the page, its errors, helpers over window.__console."""

    def __init__(self, page: Any, url: str) -> None:
        self.page, self.url = page, url
        self.errors: list[str] = []
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def open(self, tab: str = "jobs") -> Page:
        self.page.goto(f"{self.url}/console#{tab}")
        self.page.wait_for_function("() => window.__console && window.__console.streamUp", timeout=20_000)
        return self

    def tab(self, name: str) -> None:
        self.page.click(f"#tab-{name}")
        self.page.wait_for_selector(f"#page-{name}:not([hidden])")

    def hook(self, expr: str) -> Any:
        return self.page.evaluate(f"() => window.__console.{expr}")

    def wait(self, predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
        return wait_for(predicate, timeout_s, what, poll_s=0.2)

    def screenshot(self, name: str, full_page: bool = False) -> Path:
        OUT.mkdir(parents=True, exist_ok=True)
        path = OUT / f"{name}.png"
        # from the top: a full-page capture of a scrolled page paints the sticky header mid-page
        self.page.evaluate("window.scrollTo(0, 0)")
        self.page.screenshot(path=str(path), full_page=full_page)
        return path


@pytest.fixture
def dashboard(
    browser_context: Any, stack: dict[str, Any], request: pytest.FixtureRequest
) -> Iterator[Callable[..., Page]]:
    pages: list[Page] = []

    def _open(url: str | None = None, tab: str = "jobs") -> Page:
        p = Page(browser_context.new_page(), url or stack["url"])
        pages.append(p)
        return p.open(tab)

    yield _open
    name = request.node.name
    if pages and not (OUT / f"{name}.png").exists():
        with contextlib.suppress(Exception):
            pages[0].screenshot(name)
    for p in pages:
        with contextlib.suppress(Exception):
            p.page.close()
    for p in pages:
        assert not p.errors, f"page errors: {p.errors}"


def _ensure_dataset(stack: dict[str, Any]) -> None:
    """The tiny dataset (the first test makes it from the page; alone, a later test makes it through the API)."""
    url = stack["url"]
    if not (stack["roots"]["data"] / DATASET / "manifest.json").is_file():
        r = httpx.post(f"{url}/v1/jobs", json={"name": DATASET, "grid": "tiny"}, timeout=10)
        assert r.status_code in (202, 409), r.text
    wait_for(
        lambda: httpx.get(f"{url}/v1/jobs/{DATASET}").json()["manifest_status"] == "complete", 180, "the tiny dataset"
    )


def _versions(stack: dict[str, Any]) -> list[int]:
    models = {m["name"]: m for m in httpx.get(f"{stack['url']}/v1/models", timeout=10).json()["models"]}
    return [v["version"] for v in models.get(MODEL, {}).get("versions", [])]


def _fill_run_form(p: Page, run_id: str, config: dict[str, Any], register: str = "") -> None:
    page = p.page
    page.wait_for_function(
        f"() => [...document.querySelectorAll('#run-form select[name=data] option')]"
        f".some(o => o.value === '{DATASET}')",
        timeout=20_000,
    )
    page.fill("#run-form [name=id]", run_id)
    page.select_option("#run-form [name=data]", DATASET)
    page.select_option("#run-form [name=arch]", "sda")
    page.fill("#run-form [name=hidden]", "32,32")
    page.fill("#run-form [name=extra_config]", json.dumps(config))
    page.fill("#run-form [name='register.name']", register)
    page.click("#run-form button[type=submit]")


def test_console_datagen_job_progress_reaches_100_percent(
    dashboard: Callable[..., Page], stack: dict[str, Any]
) -> None:
    p = dashboard()
    page = p.page
    # client-side check first: a bad name is refused next to the field, nothing is sent
    page.fill("#job-form [name=name]", "bad name!")
    page.click("#job-form button[type=submit]")
    assert "A-Z a-z 0-9" in page.inner_text('#job-form [data-field="name"] .field-error')
    # the server's problem+json next to the field it names (an unknown inline grid)
    page.fill("#job-form [name=name]", "farm-bad")
    page.select_option("#job-form [name=grid]", "inline")
    page.fill("#job-form [name=grid_inline]", "head=oops")
    page.click("#job-form button[type=submit]")
    page.wait_for_selector('#job-form [data-field="grid_inline"] .field-error:not([hidden])')
    assert not (stack["roots"]["data"] / "farm-bad").exists()

    page.select_option("#job-form [name=grid]", "tiny")
    page.fill("#job-form [name=name]", DATASET)
    page.click("#job-form button[type=submit]")
    card = f'article[data-job="{DATASET}"]'
    page.wait_for_selector(card)
    seen: set[int] = set()
    t0 = time.monotonic()
    while time.monotonic() - t0 < 180:
        now = int(page.get_attribute(f"{card} [role=progressbar]", "aria-valuenow") or 0)
        seen.add(now)
        if now == 100:
            break
        if 0 < now < 100 and not (OUT / "test_console_datagen_job_progress_reaches_100_percent-mid.png").exists():
            p.screenshot("test_console_datagen_job_progress_reaches_100_percent-mid")
        time.sleep(0.25)
    assert max(seen) == 100, f"the bar stopped at {max(seen)} %"
    page.wait_for_selector(f"{card} .state.complete")
    assert page.inner_text(f"{card} [role=progressbar] .label") == "100 %"
    cells = page.eval_on_selector_all(f"{card} .shard[data-state]", "els => els.map(e => e.dataset.state)")
    assert cells == ["done"] * 11
    ids = page.evaluate(f"() => window.__console.job({DATASET!r}).shard_ids")
    assert ids["done"] == list(range(11)) and ids["dead"] == [], "the map is drawn from the listed shard ids"
    assert "1,089 / 1,089" in page.inner_text(f"{card} .poses")
    assert page.inner_text(f"{card} .workers").split()[-1] not in ("", "–")
    p.screenshot("test_console_datagen_job_progress_reaches_100_percent")


def test_console_training_run_gains_loss_points_then_appears_in_registry(
    dashboard: Callable[..., Page], stack: dict[str, Any]
) -> None:
    _ensure_dataset(stack)
    before = _versions(stack)
    p = dashboard(tab="runs")
    page = p.page
    _fill_run_form(p, "run-a", {**RUN_CONFIG, "finetune_max_epochs": 30}, register=MODEL)
    row = 'tr[data-run="run-a"]'
    page.wait_for_selector(row)  # the row may come first from the pushed event; the tick when the POST answers
    assert p.wait(lambda: p.hook("selected") == ["run-a"], 10, "a run submitted here is ticked for the chart")
    first = p.wait(lambda: p.hook("points('run-a')"), 120, "run-a's first loss points")
    status = page.text_content(f"{row} .state")
    more = p.wait(lambda: (n := p.hook("points('run-a')")) > first and n, 60, "more loss points")
    assert more > first and status in ("running", "queued"), (first, more, status)
    p.screenshot("test_console_training_run_gains_loss_points_then_appears_in_registry-training")
    # append-only: one history fetch when ticked, then only pushed points, drawn in batches
    assert p.hook("historyFetches") == {"run-a": 1}
    page.fill("#smoothing", "0.6")
    page.dispatch_event("#smoothing", "input")
    page.wait_for_selector(f"{row} .state.done", timeout=120_000)
    detail = httpx.get(f"{stack['url']}/v1/runs/run-a").json()
    series_points = p.hook("points('run-a')")
    pretrain = sum(1 for e in detail["history"] if e["phase"] == "pretrain")
    finetune = sum(1 for e in detail["history"] if e["phase"] == "finetune")
    assert series_points == pretrain + 2 * finetune, "every epoch of the run on the chart, once"
    assert p.hook("historyFetches") == {"run-a": 1}
    legend = page.inner_text("#loss-chart .u-legend")
    assert "run-a · pretrain L1" in legend and "run-a · fine-tune val" in legend
    # the Fig. 4 chart from a bench train JSON (its fig4 section), beside the live curves
    fig4 = {
        "fig4": {
            "config": {},
            "curves": [
                {
                    "label": f"{d}x100 {'pretrained' if pre else 'no pretraining'}",
                    "depth": d,
                    "pretrained": pre,
                    "arch": "sda",
                    "val_rmse_per_epoch": [0.3 / (k + 1) ** (0.5 + 0.2 * pre + 0.1 * d) for k in range(8)],
                    "test_rmse": 0.05,
                }
                for d in (1, 3)
                for pre in (True, False)
            ],
        }
    }
    bench = stack["tmp"] / "bench-train.json"
    bench.write_text(json.dumps(fig4))
    page.set_input_files("#fig4-file", str(bench))
    p.wait(lambda: p.hook("fig4Curves") == 4, 10, "the Fig. 4 chart")
    assert "3x100 no pretraining" in page.inner_text("#fig4-chart .u-legend")
    p.screenshot("test_console_training_run_gains_loss_points_then_appears_in_registry-done", full_page=True)
    wait_for(lambda: len(_versions(stack)) == len(before) + 1, 30, "the registered version")
    version = _versions(stack)[-1]
    p.tab("models")
    page.wait_for_selector(f'tr[data-model="{MODEL}"][data-version="{version}"]', timeout=20_000)
    assert "shallow" not in page.inner_text(f'tr[data-model="{MODEL}"][data-version="{version}"]')
    p.screenshot("test_console_training_run_gains_loss_points_then_appears_in_registry")


def _ensure_second_version(stack: dict[str, Any]) -> int:
    if len(_versions(stack)) < 2:
        _ensure_dataset(stack)
        r = httpx.post(
            f"{stack['url']}/v1/runs",
            json={
                "id": "run-v2",
                "data": DATASET,
                "register": {"name": MODEL},
                "config": {"arch": "sda", **TINY_TRAIN},
            },
            timeout=10,
        )
        assert r.status_code == 202, r.text
        wait_for(lambda: len(_versions(stack)) >= 2, 180, "a second version of the model")
    return max(_versions(stack))


def test_console_promote_makes_the_inference_api_serve_the_new_version(
    dashboard: Callable[..., Page], stack: dict[str, Any]
) -> None:
    version = _ensure_second_version(stack)
    serve_url = stack["serve"].url
    assert httpx.get(f"{serve_url}/v1/models/{MODEL}").json()["version"] != version
    p = dashboard(tab="models")
    page = p.page
    row = f'tr[data-model="{MODEL}"][data-version="{version}"]'
    page.wait_for_selector(row)
    assert not page.query_selector(f"{row} .tag.served")
    page.click(f'{row} [data-promote="{MODEL}:{version}"]')
    page.wait_for_selector(f"{row} .tag.served", timeout=20_000)
    assert httpx.get(f"{serve_url}/v1/models/{MODEL}").json()["version"] == version
    assert str(version) in httpx.get(f"{serve_url}/v2/models/{MODEL}").json()["versions"]
    # the viewer link: the served version's row opens /?controller=<the console's inference URL>/<model>
    href = page.get_attribute(f"{row} a", "href") or ""
    assert href == f"/?controller=http%3A%2F%2F127.0.0.1%3A{stack['serve'].port}%2F{MODEL}", href
    p.screenshot("test_console_promote_makes_the_inference_api_serve_the_new_version")


def test_console_aggregation_run_from_the_form(dashboard: Callable[..., Page], stack: dict[str, Any]) -> None:
    _ensure_dataset(stack)
    p = dashboard(tab="runs")
    page = p.page
    page.fill("#run-form [name='aggregate.rounds']", "1")
    page.fill("#run-form [name='aggregate.scenarios_per_round']", "1")
    page.fill("#run-form [name='aggregate.scenario_duration_s']", "0.5")  # below the 1 s the server accepts
    _fill_run_form(p, "agg-a", {**RUN_CONFIG, "finetune_max_epochs": 3})
    page.wait_for_selector('#run-form [data-field="aggregate.scenario_duration_s"] .field-error:not([hidden])')
    assert not (stack["roots"]["runs"] / "agg-a").exists(), "a refused run creates nothing"
    page.fill("#run-form [name='aggregate.scenario_duration_s']", "1")
    page.fill("#run-form [name=id]", "agg-a")
    page.click("#run-form button[type=submit]")
    row = 'tr[data-run="agg-a"]'
    page.wait_for_function(
        f"() => (document.querySelector('{row} td:nth-child(4)')?.textContent ?? '').startsWith('aggregate')",
        timeout=240_000,
    )
    page.wait_for_selector(f"{row} .state.done", timeout=240_000)
    detail = httpx.get(f"{stack['url']}/v1/runs/agg-a", timeout=10).json()
    assert [e["round"] for e in detail["aggregation"]] == [1]
    assert (stack["roots"]["runs"] / "agg-a" / "aggregated" / "model.onnx").is_file()
    assert page.query_selector_all("#runs tr[data-run^='round-']") == [], "a round's fine-tuning is not a run"
    page.evaluate("window.scrollTo(0, 0)")
    p.screenshot("test_console_aggregation_run_from_the_form")


def test_console_cancel_a_run(dashboard: Callable[..., Page], stack: dict[str, Any]) -> None:
    _ensure_dataset(stack)
    p = dashboard(tab="runs")
    page = p.page
    _fill_run_form(p, "run-b", {**RUN_CONFIG, "finetune_max_epochs": 500})
    row = 'tr[data-run="run-b"]'
    p.wait(lambda: p.hook("points('run-b')") > 0, 120, "run-b training")
    page.click(f"{row} button.danger")
    page.wait_for_selector(f"{row} .state.cancelled", timeout=60_000)
    run_dir = stack["roots"]["runs"] / "run-b"
    assert (run_dir / "checkpoint.pt").is_file() and not (run_dir / "model.onnx").exists()
    assert not page.query_selector(f"{row} button.danger"), "no cancel button on a cancelled run"
    p.screenshot("test_console_cancel_a_run")


def test_console_admin_actions_refuse_without_the_key_in_prod(
    dashboard: Callable[..., Page], stack: dict[str, Any]
) -> None:
    _ensure_dataset(stack)
    env = {**stack["env"], "NECKHEAD_ENV": "prod"}
    prod, url = _console(env, stack["roots"], stack["serve"].url, stack["tmp"], "console-prod", NECKHEAD_API_KEY=KEY)
    try:
        p = dashboard(url=url)
        page = p.page
        page.evaluate("() => sessionStorage.clear()")
        page.reload()
        page.wait_for_function("() => window.__console && window.__console.streamUp", timeout=20_000)
        assert "env prod" in page.inner_text("#env-pill")
        sent: list[str | None] = []
        page.on("request", lambda r: sent.append(r.headers.get("authorization")) if r.method == "POST" else None)
        # without the key: refused, shown on the form and at the key field; nothing created
        page.fill("#job-form [name=name]", "prod-refused")
        page.click("#job-form button[type=submit]")
        page.wait_for_selector("#job-form .form-error:not([hidden])")
        assert "admin key" in page.inner_text("#job-form .form-error")
        assert page.is_visible("#key-error")
        assert not (stack["roots"]["data"] / "prod-refused").exists()
        p.tab("models")
        page.wait_for_selector("[data-promote]")
        page.click(f'[data-promote="{MODEL}:1"]')
        page.wait_for_selector(f'tr[data-model="{MODEL}"][data-version="1"] .field-error:not([hidden])')
        assert "admin key" in page.inner_text(f'tr[data-model="{MODEL}"][data-version="1"] .field-error')
        # a wrong key: refused as invalid
        page.fill("#admin-key", "not-the-key-0123456789")
        page.click("#key-save")
        p.tab("jobs")
        page.click("#job-form button[type=submit]")
        page.wait_for_function("() => document.querySelector('#job-form .form-error').textContent.includes('invalid')")
        # the key, kept in sessionStorage and sent as Bearer: past the check, the server's 409 names the field
        page.fill("#admin-key", KEY)
        page.click("#key-save")
        assert page.evaluate("() => Object.values(sessionStorage)") == [KEY]
        page.reload()
        page.wait_for_function("() => window.__console && window.__console.streamUp", timeout=20_000)
        assert page.input_value("#admin-key") == KEY
        page.fill("#job-form [name=name]", DATASET)
        page.click("#job-form button[type=submit]")
        page.wait_for_selector('#job-form [data-field="name"] .field-error:not([hidden])')
        assert "already holds data" in page.inner_text('#job-form [data-field="name"] .field-error')
        assert sent[:2] == [None, None] and sent[-1] == f"Bearer {KEY}", sent
        p.screenshot("test_console_admin_actions_refuse_without_the_key_in_prod")
    finally:
        prod.stop(5)


def test_console_redis_restart_shows_banner_and_recovers(dashboard: Callable[..., Page], stack: dict[str, Any]) -> None:
    p = dashboard()
    page = p.page
    assert page.is_hidden("#banner")
    stack["redis"].stop()
    page.wait_for_selector("#banner:not([hidden])", timeout=20_000)
    assert "broker" in page.inner_text("#banner").lower()
    assert "down" in page.inner_text("#broker-pill")
    p.screenshot("test_console_redis_restart_shows_banner_and_recovers-down")
    # an action meanwhile: refused with the server's 503, nothing sent
    page.fill("#job-form [name=name]", "while-down")
    page.click("#job-form button[type=submit]")
    page.wait_for_selector("#job-form .form-error:not([hidden])")
    assert "unreachable" in page.inner_text("#job-form .form-error")
    stack["redis"].start()
    page.wait_for_selector("#banner", state="hidden", timeout=40_000)
    assert "up" in page.inner_text("#broker-pill")
    events = p.hook("healthEvents")
    assert "down" in events and events[-1] == "up", events
    p.screenshot("test_console_redis_restart_shows_banner_and_recovers")
