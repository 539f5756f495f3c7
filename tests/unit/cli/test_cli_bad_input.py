"""Bad input to every command: exit 2, one `neckhead: error:` line, no traceback, nothing written, in under 1 s.

Each case runs `main([...])` in-process in a scratch directory (also the working directory, so relative defaults
such as out/registry would show up) holding a fake dataset, a non-dataset, a file, a directory and an earlier run.
Validation happens before any work, so no case needs a broker, a trained model or more than a second.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from neckhead.cli import main
from neckhead.data.manifest import FORMAT, MANIFEST
from neckhead.trainer.config import preset_config


def case(id_: str, command: str, needle: str) -> Any:
    """One bad invocation, as a shell would split it; {data} is a dataset (its manifest only: validation reads
    no shard), {tmp} the scratch directory, {file}, {run}, ... the places of the `scratch` fixture."""
    return pytest.param(shlex.split(command), needle, id=id_)


CASES = [
    # datagen
    case("datagen-without-grid", "datagen --out {tmp}/ds", needle="needs --grid and --out"),
    case("datagen-unknown-grid", "datagen --grid huge --out {tmp}/ds", needle="huge"),
    case(
        "datagen-negative-workers",
        "datagen --grid tiny --out {tmp}/ds --workers -1",
        needle="--workers: must be at least 0",
    ),
    case("datagen-non-redis-broker", "datagen --grid tiny --out {tmp}/ds --broker amqp://h/0", needle="redis://"),
    case("datagen-out-is-a-file", "datagen --grid tiny --out {file}", needle="not a directory"),
    case("datagen-out-holds-another-job", "datagen --grid tiny --out {data}", needle="another job's data"),
    case("datagen-out-not-empty", "datagen --grid tiny --out {run}", needle="not empty"),
    case(
        "datagen-mjcf-without-bodies",
        "datagen --grid tiny --out {tmp}/ds --mjcf {file}",
        needle="needs --head-body and --base-body",
    ),
    # datagen status / resume
    case("status-missing-dir", "datagen status {tmp}/nope", needle="not a neckhead dataset"),
    case("status-not-a-dataset", "datagen status {notdata}", needle="not a neckhead dataset"),
    case("status-non-redis-broker", "datagen status {data} --broker http://h", needle="redis://"),
    case("resume-not-a-dataset", "datagen resume {notdata}", needle="not a neckhead dataset"),
    case("resume-of-a-file", "datagen resume {file}", needle="not a neckhead dataset"),
    case("resume-negative-workers", "datagen resume {data} --workers -2", needle="must be at least 0"),
    case("resume-missing-dir-argument", "datagen resume", needle="required: dir"),
    # worker
    case("worker-zero-concurrency", "worker --concurrency 0", needle="--concurrency: must be at least 1"),
    case("worker-unknown-loglevel", "worker --loglevel LOUD", needle="unknown level 'LOUD'"),
    case("worker-non-redis-broker", "worker --broker amqp://h/0", needle="redis://"),
    case("worker-check-non-redis-broker", "worker --check --broker http://h", needle="redis://"),
    # train
    case(
        "train-register-bad-name",
        "train --data {data} --out {tmp}/r1 --register {tmp}/reg --name 'Bad!'",
        needle="invalid model name 'Bad!'",
    ),
    case(
        "train-default-name-checked-too",
        "train --data {data} --out {tmp}/r1 --register {file}",
        needle="--register",
    ),
    case("train-name-without-register", "train --data {data} --out {tmp}/r1 --name sda1", needle="needs --register"),
    case("train-out-holds-a-run", "train --data {data} --out {run}", needle="already holds a run"),
    case(
        "train-resume-of-nothing",
        "train --data {data} --out {tmp}/r1 --resume",
        needle="does not exist or is empty",
    ),
    case("train-resume-without-checkpoint", "train --data {data} --out {run} --resume", needle="no checkpoint.pt"),
    case(
        "train-resume-with-another-batch-size",
        "train --data {data} --out {oldrun} --resume --batch-size 128",
        needle="differs in: batch_size",
    ),
    case(
        "train-resume-with-another-arch",
        "train --data {data} --out {oldrun} --resume --arch mlp",
        needle="differs in: arch",
    ),
    case(
        "train-resume-on-another-dataset",
        "train --data {data2} --out {oldrun} --resume",
        needle="differs in: dataset",
    ),
    case("train-data-not-a-dataset", "train --data {notdata} --out {tmp}/r1", needle="--data: no manifest.json"),
    case("train-data-missing", "train --data {tmp}/nope --out {tmp}/r1", needle="not a neckhead dataset"),
    case(
        "train-zero-batch",
        "train --data {data} --out {tmp}/r1 --batch-size 0",
        needle="--batch-size: must be at least 1",
    ),
    case("train-negative-time-cap", "train --data {data} --out {tmp}/r1 --time-cap-min -5", needle="must be positive"),
    case("train-out-is-a-file", "train --data {data} --out {file}", needle="not a directory"),
    case(
        "train-aggregate-missing-mjcf",
        "train --data {data} --out {tmp}/r1 --aggregate 1 --mjcf {tmp}/nope.xml --head-body a --base-body b",
        needle="MJCF file not found",
    ),
    case("train-unknown-arch", "train --data {data} --out {tmp}/r1 --arch cnn", needle="invalid choice"),
    # eval
    case(
        "eval-unknown-scenario",
        "eval --controller oracle --scenario no_such --out {tmp}/m.json",
        needle="unknown scenario 'no_such'",
    ),
    case(
        "eval-missing-model",
        "eval --controller {tmp}/nope --scenario tilt_back_25 --out {tmp}/m.json",
        needle="no ONNX model",
    ),
    case(
        "eval-out-is-a-directory",
        "eval --controller oracle --scenario tilt_back_25 --out {outdir}",
        needle="is a directory",
    ),
    case(
        "eval-out-in-a-missing-directory",
        "eval --controller oracle --scenario tilt_back_25 --out {tmp}/no/m.json",
        needle="output directory does not exist",
    ),
    case(
        "eval-physics-step-too-long",
        "eval --controller oracle --scenario tilt_back_25 --out {tmp}/m.json --dt-s 0.5",
        needle="physics_dt_s",
    ),
    case(
        "eval-plot-is-out",
        "eval --controller oracle --scenario tilt_back_25 --out {tmp}/m.json --plot {tmp}/m.json",
        needle="same file",
    ),
    # bench statics
    case(
        "bench-statics-missing-out-dir",
        "bench statics --out {tmp}/no/s.json",
        needle="output directory does not exist",
    ),
    case(
        "bench-statics-zero-samples",
        "bench statics --out {tmp}/s.json --samples 0",
        needle="--samples: must be at least 1",
    ),
    case(
        "bench-statics-head-range-too-wide",
        "bench statics --out {tmp}/s.json --head-range-deg 120",
        needle="--head-range-deg must be in (0, 90]",
    ),
    case(
        "bench-statics-missing-mjcf",
        "bench statics --out {tmp}/s.json --mjcf {tmp}/nope.xml --head-body a --base-body b",
        needle="MJCF file not found",
    ),
    # bench datagen
    case("bench-datagen-zero-workers", "bench datagen --out {tmp}/d.json --workers 0", needle="must be at least 1"),
    case("bench-datagen-non-redis-broker", "bench datagen --out {tmp}/d.json --broker embedded", needle="redis://"),
    case(
        "bench-datagen-keep-would-delete",
        "bench datagen --out {tmp}/d.json --keep {run}",
        needle="the bench would delete it",
    ),
    case("bench-datagen-unknown-grid", "bench datagen --out {tmp}/d.json --grid huge", needle="invalid choice"),
    case("bench-datagen-out-is-a-directory", "bench datagen --out {outdir}", needle="is a directory"),
    # bench eyes
    case("bench-eyes-out-is-a-directory", "bench eyes --out {outdir}", needle="is a directory"),
    case("bench-eyes-bad-physics-step", "bench eyes --out {tmp}/e.json --dt-s 0.01", needle="physics_dt_s"),
    # bench train
    case(
        "bench-train-not-a-dataset",
        "bench train --data {notdata} --out {tmp}/t.json",
        needle="not a neckhead dataset",
    ),
    case(
        "bench-train-missing-model",
        "bench train --data {data} --out {tmp}/t.json --model {tmp}/nope",
        needle="--model: no ONNX model",
    ),
    case(
        "bench-train-nothing-to-measure",
        "bench train --data {data} --out {tmp}/t.json --no-fig4 --no-paper-timing",
        needle="nothing to measure",
    ),
    case(
        "bench-train-zero-pairs",
        "bench train --data {data} --out {tmp}/t.json --pairs 0",
        needle="--pairs: must be at least 1",
    ),
    # bench sim
    case(
        "bench-sim-unknown-scenario",
        "bench sim --out {tmp}/b.json --scenario no_such",
        needle="unknown scenario 'no_such'",
    ),
    case("bench-sim-missing-run", "bench sim --out {tmp}/b.json --sda {tmp}/nope", needle="--sda: no ONNX model"),
    case("bench-sim-zero-workers", "bench sim --out {tmp}/b.json --workers 0", needle="must be at least 1"),
    case("bench-sim-bad-control-rate", "bench sim --out {tmp}/b.json --control-hz 5000", needle="control_hz"),
    case("bench-sim-out-is-a-directory", "bench sim --out {outdir}", needle="is a directory"),
    # bench api
    case("bench-api-unknown-model", "bench api --out {tmp}/a.json --model nosuch", needle="nosuch"),
    case(
        "bench-api-missing-registry",
        "bench api --out {tmp}/a.json --model sda --registry {tmp}/nope",
        needle="no model named 'sda'",
    ),
    case(
        "bench-api-zero-duration",
        "bench api --out {tmp}/a.json --model sda --duration-s 0",
        needle="--duration-s: must be positive",
    ),
    case("bench-api-missing-model-path", "bench api --out {tmp}/a.json --model ./nope", needle="nope"),
    # serve
    case("serve-port-zero", "serve --model sda --port 0", needle="--port: must be at least 1"),
    case("serve-port-too-high", "serve --model sda --port 70000", needle="TCP port"),
    case("serve-missing-registry", "serve --model sda --registry {tmp}/nope", needle="no model named 'sda'"),
    case("serve-missing-model-path", "serve --model ./nope", needle="nope"),
    case("serve-empty-model", "serve --model ' '", needle="invalid settings"),
    case("serve-no-model", "serve", needle="no model to serve"),
    # sim
    case("sim-port-too-high", "sim --port 70000", needle="TCP port"),
    case("sim-port-not-a-number", "sim --port http", needle="not an integer"),
    case("sim-missing-model-controller", "sim --controller {tmp}/nope", needle="--controller: no ONNX model"),
    case("sim-unknown-neck-model", "sim --model neck99", needle="unknown model 'neck99'"),
    case("sim-api-controller-without-model", "sim --controller http://127.0.0.1:8000", needle="http://HOST:PORT/MODEL"),
    case("sim-empty-host", "sim --host ' '", needle="--host"),
    # solve
    case("solve-yaw-out-of-range", "solve --yaw-deg 95 --pitch-deg 0", needle="outside the model's range"),
    case(
        "solve-shoulder-roll-out-of-range",
        "solve --yaw-deg 0 --pitch-deg 0 --shoulder-roll-deg 60",
        needle="outside ±45",
    ),
    case(
        "solve-negative-hold",
        "solve --yaw-deg 0 --pitch-deg 0 --hold-s -1",
        needle="--hold-s: must be zero or positive",
    ),
    case("solve-unknown-solver", "solve --yaw-deg 0 --pitch-deg 0 --solver cplex", needle="invalid choice"),
    case("solve-nan-gain", "solve --yaw-deg 0 --pitch-deg 0 --kp nan", needle="must be finite"),
    case("solve-missing-pitch", "solve --yaw-deg 0", needle="required: --pitch-deg"),
    # model export
    case("model-export-out-is-a-directory", "model export {outdir}", needle="is a directory"),
    case(
        "model-export-out-in-a-missing-directory",
        "model export {tmp}/no/m.xml",
        needle="output directory does not exist",
    ),
    case(
        "model-export-missing-mjcf",
        "model export {tmp}/m.xml --mjcf {tmp}/nope.xml --head-body a --base-body b",
        needle="MJCF file not found",
    ),
    case("model-export-bodies-without-mjcf", "model export {tmp}/m.xml --head-body skull", needle="go with --mjcf"),
    # demo, and the top level
    case("demo-data-is-a-file", "demo --data {file}", needle="not a directory"),
    case("unknown-command", "fly", needle="invalid choice: 'fly'"),
    case("unknown-flag", "solve --yaw-deg 0 --pitch-deg 0 --turbo", needle="unrecognized arguments"),
]


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """The scratch directory, as the working directory, with no NECKHEAD_* settings from the environment."""
    for name in list(os.environ):
        if name.startswith("NECKHEAD_"):
            monkeypatch.delenv(name)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / MANIFEST).write_text(
        json.dumps({"format": FORMAT, "job_id": "fake-job", "grid": {"name": "fake"}})
    )
    (tmp_path / "data2").mkdir()
    (tmp_path / "data2" / MANIFEST).write_text(json.dumps({"format": FORMAT, "job_id": "other-job"}))
    (tmp_path / "notdata").mkdir()
    (tmp_path / "outdir").mkdir()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "progress.jsonl").write_text("{}\n")
    (tmp_path / "file.txt").write_text("not a directory\n")
    (tmp_path / "oldrun").mkdir()  # an interrupted `train --data data --out oldrun` with the default flags
    (tmp_path / "oldrun" / "checkpoint.pt").write_bytes(b"a checkpoint")
    (tmp_path / "oldrun" / "config.json").write_text(
        json.dumps({"config": preset_config("sda", "fast").to_dict(), "dataset": "data", "dataset_id": "fake-job"})
    )
    places = {
        "data": "data",
        "notdata": "notdata",
        "outdir": "outdir",
        "run": "run",
        "file": "file.txt",
        "oldrun": "oldrun",
        "data2": "data2",
    }
    return {"tmp": str(tmp_path), **{k: str(tmp_path / v) for k, v in places.items()}}


def listing(root: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1) for p in root.rglob("*"))


def assert_clean_failure(rc: int, err: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), f"expected one line, got {err!r}"
    assert lines[0].startswith("neckhead: error: "), err


@pytest.mark.parametrize(("argv", "needle"), CASES)
def test_bad_input_fails_fast_in_one_line_and_writes_nothing(
    argv: list[str], needle: str, scratch: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    root = Path(scratch["tmp"])
    before = listing(root)
    t0 = time.perf_counter()
    rc = main([a.format(**scratch) for a in argv])
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert_clean_failure(rc, err)
    assert needle in err, err
    assert "Traceback" not in out
    assert listing(root) == before
    # generous: long work (a dataset, a training run, a bench) takes minutes; a busy machine must not flake this
    assert elapsed < 15.0, f"validation took {elapsed:.2f} s: it should fail before any work"


@pytest.mark.parametrize(
    ("env", "argv", "needle"),
    [
        pytest.param(
            {"NECKHEAD_BROKER_URL": "amqp://h/0"},
            ["datagen", "--grid", "tiny", "--out", "{tmp}/ds"],
            "broker_url must be redis://",
            id="datagen-env-broker-not-redis",
        ),
        pytest.param(
            {"NECKHEAD_BROKER_URL": "amqp://h/0"},
            ["datagen", "status", "{data}"],
            "broker_url must be redis://",
            id="datagen-status-env-broker-not-redis",
        ),
        pytest.param({"NECKHEAD_MAX_ATTEMPTS": "0"}, ["worker"], "max_attempts", id="worker-env-zero-attempts"),
        pytest.param(
            {"NECKHEAD_BROKER_URL": "amqp://h/0"},
            ["bench", "datagen", "--out", "{tmp}/d.json"],
            "broker_url must be redis://",
            id="bench-datagen-env-broker-not-redis",
        ),
        pytest.param(
            {"NECKHEAD_ENV": "prod"}, ["serve", "--model", "sda"], "NECKHEAD_API_KEY", id="serve-prod-without-key"
        ),
        pytest.param({"NECKHEAD_MAX_BATCH": "0"}, ["serve", "--model", "sda"], "max_batch", id="serve-env-zero-batch"),
    ],
)
def test_bad_settings_from_the_environment_fail_in_one_line(
    env: dict[str, str],
    argv: list[str],
    needle: str,
    scratch: dict[str, str],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    root = Path(scratch["tmp"])
    before = listing(root)
    rc = main([a.format(**scratch) for a in argv])
    err = capsys.readouterr().err
    assert_clean_failure(rc, err)
    assert needle in err, err
    assert listing(root) == before


def test_register_with_a_bad_name_fails_before_training_on_a_real_dataset(
    tiny_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The defect of issue 11: this trained for 17 minutes, then died with a traceback at registration."""
    import neckhead.trainer.run

    def no_training(*args: object, **kwargs: object) -> None:
        raise AssertionError("training started before the registry name was checked")

    monkeypatch.setattr(neckhead.trainer.run, "train_run", no_training)
    rc = main(
        [
            "train",
            "--data",
            str(tiny_data),
            "--out",
            str(tmp_path / "run"),
            "--register",
            str(tmp_path / "reg"),
            "--name",
            "Bad!",
            "--quiet",
        ]
    )
    assert_clean_failure(rc, capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_sim_without_the_simulation_service_says_it_is_not_installed(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "neckhead.simulation.service.server", None)  # import fails as if absent
    rc = main(["sim", "--port", "8765"])
    err = capsys.readouterr().err
    assert_clean_failure(rc, err)
    assert "simulation service is not installed" in err


def test_sim_starts_the_service_with_the_given_flags_only(monkeypatch: pytest.MonkeyPatch) -> None:
    import types

    calls: list[dict[str, Any]] = []
    fake = types.ModuleType("neckhead.simulation.service.server")

    def run(**kw: Any) -> int:
        calls.append(kw)
        return 0

    fake.run = run  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "neckhead.simulation.service.server", fake)
    assert main(["sim", "--host", "0.0.0.0", "--port", "8765", "--controller", "oracle", "--model", "neck72"]) == 0
    assert main(["sim"]) == 0
    assert calls == [{"host": "0.0.0.0", "port": 8765, "controller": "oracle", "model": "neck72"}, {}]


NECKHEAD = Path(sys.executable).with_name("neckhead")


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(
            ["train", "--data", "{data}", "--out", "{tmp}/r1", "--register", "{tmp}/reg", "--name", "Bad!"],
            id="train-register-bad-name",
        ),
        pytest.param(["solve", "--yaw-deg", "nan", "--pitch-deg", "0"], id="solve-nan-angle"),
        pytest.param(["sim", "--port", "70000"], id="sim-port-too-high"),
        pytest.param(["serve", "--registry", "{tmp}/nope", "--model", "sda"], id="serve-missing-registry"),
        pytest.param(["datagen", "status", "{notdata}"], id="datagen-status-not-a-dataset"),
    ],
)
def test_bad_input_through_the_console_script(argv: list[str], scratch: dict[str, str]) -> None:
    if not NECKHEAD.is_file():
        pytest.fail(f"no console script at {NECKHEAD}: run `make setup`", pytrace=False)
    root = Path(scratch["tmp"])
    before = listing(root)
    proc = subprocess.run(
        [str(NECKHEAD), *(a.format(**scratch) for a in argv)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=root,
        check=False,
    )
    assert_clean_failure(proc.returncode, proc.stderr)
    assert proc.stdout == ""
    assert listing(root) == before
