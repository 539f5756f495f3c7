"""The argument parser, one `add_*_parser(sub)` per command group, in the order `neckhead --help` lists them."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NoReturn, TypeAlias

from neckhead import __version__
from neckhead.cli import bench, bench_s3, datagen, demo, model, serve, sim, solve, train, up
from neckhead.cli import console as console_cmd
from neckhead.cli import eval as eval_cmd
from neckhead.cli.common import _add_model_args, _count, _count0, _finite, _non_negative, _port, _positive
from neckhead.errors import NeckheadError

DESCRIPTION = "The `neckhead` command: thin wrappers over the core; every failure is a clear message and exit code 2."


Sub: TypeAlias = "argparse._SubParsersAction[Parser]"


class UsageError(NeckheadError):
    """A command line argparse refuses (unknown flag, missing argument, bad value)."""


class Parser(argparse.ArgumentParser):
    """argparse, except that a bad command line is a UsageError (one line, exit 2) instead of usage + SystemExit."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("neckhead").strip()
        where = f"{command}: " if command else ""
        raise UsageError(f"{where}{message} (see `{self.prog} --help`)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="neckhead", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"neckhead {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_model_parser(sub)
    add_solve_parser(sub)
    bench_sub = add_bench_parser(sub)
    add_bench_statics_parser(bench_sub)
    add_datagen_parser(sub)
    add_worker_parser(sub)
    add_bench_datagen_parser(bench_sub)
    add_train_parser(sub)
    add_eval_parser(sub)
    add_bench_sim_parser(bench_sub)
    add_bench_train_parser(bench_sub)
    add_serve_parser(sub)
    add_bench_api_parser(bench_sub)
    add_sim_parser(sub)
    add_bench_stream_parser(bench_sub)
    add_bench_console_parser(bench_sub)
    add_console_parser(sub)
    add_up_parser(sub)
    add_bench_stack_parser(bench_sub)
    add_bench_s3_parser(bench_sub)
    add_bench_tone_parser(bench_sub)
    add_bench_eyes_parser(bench_sub)
    add_bench_base_parser(bench_sub)
    add_bench_loop_parser(bench_sub)
    add_demo_parser(sub)
    return parser


def add_model_parser(sub: Sub) -> None:
    group = sub.add_parser("model", help="inspect or export the neck-head model").add_subparsers(
        dest="model_cmd", required=True
    )
    info = group.add_parser("info", help="bodies, DOFs, muscles per layer, anatomy hash")
    info.add_argument("--json", action="store_true")
    _add_model_args(info)
    info.set_defaults(func=model.cmd_model_info)
    export = group.add_parser("export", help="write a standalone MJCF (opens in python -m mujoco.viewer)")
    export.add_argument("out", type=Path)
    _add_model_args(export)
    export.set_defaults(func=model.cmd_model_export)


def add_solve_parser(sub: Sub) -> None:
    p = sub.add_parser("solve", help="IK + static optimization of one pose (angles relative to the shoulders)")
    p.add_argument("--yaw-deg", type=_finite, required=True)
    p.add_argument("--pitch-deg", type=_finite, required=True)
    p.add_argument("--shoulder-pitch-deg", type=_finite, default=0.0)
    p.add_argument("--shoulder-roll-deg", type=_finite, default=0.0)
    p.add_argument("--solver", choices=["daqp", "osqp", "quadprog"], default="daqp")
    p.add_argument("--hold-s", type=_non_negative, default=0.0, help="then simulate this long with the reflex")
    p.add_argument("--kp", type=_non_negative, default=20.0)
    p.add_argument("--kd", type=_non_negative, default=1.0)
    p.add_argument("--json", action="store_true")
    _add_model_args(p)
    p.set_defaults(func=solve.cmd_solve)


def add_bench_parser(sub: Sub) -> Sub:
    return sub.add_parser("bench", help="benchmarks (JSON out)").add_subparsers(dest="bench_cmd", required=True)


def add_bench_statics_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("statics", help="IK + statics speed, QP solvers, pose hold")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--samples", type=_count, default=20_000)
    p.add_argument("--hold-poses", type=_count0, default=200)
    p.add_argument("--head-range-deg", type=_positive, default=50.0)
    p.add_argument("--seed", type=_count0, default=0)
    p.add_argument(
        "--tilt",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="tilt the shoulders over the paper grid (default: on for neck72, off for --mjcf)",
    )
    p.add_argument("--vs-opensim", action="store_true", help="also run OpenSim's Static Optimization")
    p.add_argument(
        "--opensim-frames",
        type=_count,
        default=200,
        help="frames of the OpenSim comparison (its marginal cost per frame comes from a second, short run)",
    )
    _add_model_args(p)
    p.set_defaults(func=bench.cmd_bench_statics)


def add_datagen_parser(sub: Sub) -> None:
    p = sub.add_parser("datagen", help="generate a training set on the Celery farm (see also: status, resume)")
    p.add_argument("--grid", help="tiny, small, paper, a grid .json or inline head=A:B:S,shoulders=A:B:S,shard=K")
    p.add_argument("--out", help="dataset directory or fsspec URL (e.g. s3://bucket/prefix)")
    p.add_argument("--broker", help="redis://host:port/db (default: $NECKHEAD_BROKER_URL, else 'embedded')")
    p.add_argument(
        "--workers", type=_count0, help="local worker processes to start (default: CPU count; 0 = only remote workers)"
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_model_args(p)
    p.set_defaults(func=datagen.cmd_datagen)
    datagen_sub = p.add_subparsers(dest="datagen_cmd")
    resume = datagen_sub.add_parser("resume", help="re-enqueue exactly the shards that storage lacks")
    resume.add_argument("dir")
    resume.add_argument("--broker")
    resume.add_argument("--workers", type=_count0)
    resume.add_argument("--json", action="store_true")
    resume.add_argument("--quiet", action="store_true")
    resume.set_defaults(func=datagen.cmd_datagen_resume)
    status = datagen_sub.add_parser("status", help="what storage holds and what the farm is doing")
    status.add_argument("dir")
    status.add_argument("--broker")
    status.add_argument("--json", action="store_true")
    status.add_argument("--verify", action="store_true", help="also check every shard's sha256")
    status.set_defaults(func=datagen.cmd_datagen_status)


def add_worker_parser(sub: Sub) -> None:
    p = sub.add_parser("worker", help="a farm worker: joins the broker's datagen or train queue (one per machine)")
    p.add_argument(
        "--queue",
        choices=["datagen", "train"],
        default="datagen",
        help="datagen: pose shards (MuJoCo, no torch); train: training runs (torch, one at a time)",
    )
    p.add_argument("--broker", help="redis://host:port/db (default: $NECKHEAD_BROKER_URL, else 'embedded')")
    p.add_argument("--concurrency", type=_count, help="pool processes (default: CPU count; train: 1)")
    p.add_argument("--loglevel", default="INFO")
    p.add_argument(
        "--check",
        action="store_true",
        help="health check: exit 0 if this host's pool processes heartbeat (for container healthchecks)",
    )
    p.set_defaults(func=datagen.cmd_worker)


def add_bench_datagen_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("datagen", help="the paper grid through Celery + Redis vs the raw statics rate")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--broker", help="redis URL (default: $NECKHEAD_BROKER_URL or redis://127.0.0.1:6379/0)")
    p.add_argument("--workers", type=_count, default=2)
    p.add_argument("--grid", choices=["tiny", "small", "paper"], default="paper")
    p.add_argument("--keep", type=Path, help="keep the generated dataset in this directory")
    p.set_defaults(func=bench.cmd_bench_datagen)


def add_train_parser(sub: Sub) -> None:
    p = sub.add_parser(
        "train",
        help="train a controller network on a dataset and export ONNX + model card "
        "(in process, or --submit to the train queue; see also: follow, cancel)",
        epilog=train.SUBMIT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data", type=str, help="dataset directory written by `neckhead datagen` (required)")
    p.add_argument(
        "--out",
        type=Path,
        help="run directory (checkpoint, progress, model; required); its name is the run id with --submit",
    )
    p.add_argument("--arch", choices=["sda", "shallow", "mlp", "state"], default="sda")
    p.add_argument("--preset", choices=["paper", "fast"], default="fast")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--time-cap-min", type=_positive, help="stop training after this long, then evaluate/export")
    p.add_argument("--pairs-per-epoch", type=_count)
    p.add_argument("--pretrain-epochs-per-layer", type=_count0)
    p.add_argument("--finetune-max-epochs", type=_count)
    p.add_argument("--batch-size", type=_count)
    p.add_argument("--seed", type=_count0, default=0)
    p.add_argument("--threads", type=_count0, default=0, help="torch CPU threads (0: one per core)")
    p.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    p.add_argument("--no-verify", action="store_true", help="skip the dataset's sha256 check")
    p.add_argument(
        "--register", type=_registry_location, help="also add the model to this registry (a directory or an s3:// URL)"
    )
    p.add_argument("--name", help="registry name (default: ARCH-PRESET)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument(
        "--aggregate",
        type=_count0,
        default=0,
        metavar="N",
        help="then N rounds of closed-loop aggregation (DAgger): roll out, label, fine-tune",
    )
    p.add_argument("--aggregate-scenarios", type=_count, default=8, help="random scenarios per aggregation round")
    p.add_argument("--aggregate-duration-s", type=_positive, default=12.0, help="length of each of them")
    p.add_argument(
        "--aggregate-wagon",
        action="store_true",
        help="the random scenarios move the wagon too (bumps, starts and braking, sway; the doll carried)",
    )
    p.add_argument(
        "--aggregate-edge-tilts",
        action="store_true",
        help="half of the random fixed tilts on the dataset range's edge (one axis at its largest tilt)",
    )
    p.add_argument(
        "--aggregate-tones",
        type=_tones,
        default=(),
        metavar="T,T,...",
        help="a tone network's scenarios hold these tones in turn (each in [0, 1]; default: a random tone path)",
    )
    p.add_argument(
        "--aggregate-pushes", type=_count0, default=0, metavar="N", help="random pushes on the skull per rollout"
    )
    p.add_argument(
        "--aggregate-push-forward",
        type=_finite,
        default=0.0,
        metavar="SHARE",
        help="the share of those pushes that are forward ones, on the back of the head like bench tone's standard "
        "push (0 to 1; default 0: every direction alike)",
    )
    p.add_argument(
        "--aggregate-push-weight",
        type=_finite,
        default=1.0,
        metavar="W",
        help="the fine-tune draws the states of each push's first 0.1 s W times as often (1 to 100; default 1)",
    )
    p.add_argument(
        "--aggregate-epochs",
        type=_count,
        default=6,
        metavar="N",
        help="fine-tune epochs over each round's states (default 6; more copy less of the fed activations back)",
    )
    p.add_argument(
        "--aggregate-static-fraction",
        type=_finite,
        default=0.5,
        metavar="F",
        help="the share of static pairs in each aggregation fine-tune batch (0 <= F < 1; default 0.5)",
    )
    p.add_argument(
        "--submit",
        action="store_true",
        help="send the run to the train queue (`neckhead worker --queue "
        "train`) instead of training here, then follow its events; --out must be shared storage",
    )
    p.add_argument("--detach", action="store_true", help="with --submit: print the run id and return at once")
    p.add_argument(
        "--broker", help="with --submit: redis://host:port/db (default: $NECKHEAD_BROKER_URL, else 'embedded')"
    )
    _add_model_args(p)
    p.set_defaults(func=train.cmd_train)
    train_sub = p.add_subparsers(dest="train_cmd", metavar="{follow,cancel}")
    follow = train_sub.add_parser("follow", help="follow a submitted run's events until it ends (Ctrl-C detaches)")
    follow.add_argument("run_id", metavar="RUN_ID")
    follow.add_argument("--broker")
    follow.add_argument("--quiet", action="store_true", help="no progress bar: print the final record only")
    follow.set_defaults(func=train.cmd_train_follow)
    cancel = train_sub.add_parser(
        "cancel", help="stop a submitted run at its next checkpoint (resumable: `neckhead train --submit --resume ...`)"
    )
    cancel.add_argument("run_id", metavar="RUN_ID")
    cancel.add_argument("--broker")
    cancel.set_defaults(func=train.cmd_train_cancel)


def add_eval_parser(sub: Sub) -> None:
    p = sub.add_parser("eval", help="run a controller on a scenario in the closed loop: metrics JSON + plot")
    p.add_argument(
        "--controller",
        required=True,
        help="oracle, reflex, a model directory or model.onnx, or http://HOST:PORT/MODEL[@vN]",
    )
    p.add_argument("--scenario", required=True, help="a scenario .json or a library name")
    p.add_argument("--out", type=Path, required=True, help="metrics JSON")
    p.add_argument("--plot", type=Path, help="plot PNG (default: beside --out)")
    p.add_argument(
        "--setpoint",
        choices=["sensed", "level"],
        help="reflex setpoint frame (default: level for the shallow baseline, else sensed)",
    )
    p.add_argument(
        "--record",
        type=Path,
        metavar="FILE.parquet|FILE.csv",
        help="also write the per-tick table (the simulation service's recording format)",
    )
    eval_cmd._add_loop_args(p)
    _add_model_args(p)
    p.set_defaults(func=eval_cmd.cmd_eval)


def add_bench_sim_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("sim", help="every scenario x every controller in the closed loop (table + plots)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--sda", type=Path, help="SdA run directory (its aggregated/ model is used too)")
    p.add_argument("--state", type=Path, help="proprioceptive-input run directory")
    p.add_argument("--shallow", type=Path, help="shallow-baseline run directory")
    p.add_argument("--scenario", action="append", help="only these scenarios (repeatable; default: the library)")
    p.add_argument("--workers", type=_count, default=2)
    p.add_argument(
        "--dt2ms",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also run the aggregated SdA at 2 ms physics steps",
    )
    eval_cmd._add_loop_args(p)
    _add_model_args(p)
    p.set_defaults(func=bench.cmd_bench_sim)


def add_bench_train_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("train", help="paper Fig. 4 (depth x pretraining) and a model's static accuracy")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--model", type=Path, help="a run or model directory (model.onnx + model.json) to check")
    p.add_argument("--pairs", type=_count, default=500, help="test pairs for the static accuracy")
    p.add_argument("--fig4", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument(
        "--paper-timing",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="time the paper preset per layer and project its full schedule",
    )
    p.add_argument("--pairs-per-epoch", type=_count, default=100_000)
    p.add_argument("--epochs", type=_count, default=6, help="fine-tuning epochs per Fig. 4 network")
    p.set_defaults(func=bench.cmd_bench_train)


def add_serve_parser(sub: Sub) -> None:
    p = sub.add_parser("serve", help="the inference API: OIP v2 + /v1/activations over FastAPI + ONNX Runtime")
    p.add_argument(
        "--model",
        action="append",
        metavar="PATH_OR_NAME",
        help="registry NAME (its promoted version, else the newest), NAME@vN, NAME:latest, or a path to "
        "a model directory or model.onnx; repeat to serve several side by side (default: $NECKHEAD_MODELS)",
    )
    p.add_argument(
        "--registry",
        help="model registry: a directory or an fsspec URL such as s3://bucket/models (default: "
        "$NECKHEAD_REGISTRY_DIR, else out/registry)",
    )
    p.add_argument("--host", help="listen address (default: $NECKHEAD_HOST, else 127.0.0.1)")
    p.add_argument("--port", type=_port, help="listen port (default: $NECKHEAD_PORT, else 8000)")
    p.set_defaults(func=serve.cmd_serve)


def add_bench_api_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("api", help="the inference API under load (real uvicorn on loopback) vs raw ONNX Runtime")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--model", required=True, help="registry reference or model path (as for `serve --model`)")
    p.add_argument("--registry", type=Path, help="model registry directory (default: out/registry)")
    p.add_argument("--duration-s", type=_positive, default=5.0, help="length of each measured phase")
    p.add_argument("--requests", type=_count, default=50_000, help="cap on the requests of each phase")
    p.add_argument("--rate", type=_positive, default=500.0, help="open-loop rate of the batch-1 latency phase")
    p.add_argument(
        "--pin", action=argparse.BooleanOptionalAction, default=True, help="server on core 0, load generator on core 1"
    )
    p.add_argument(
        "--repeat",
        type=_count,
        default=1,
        help="run the measured phases N times: each target is judged on the median, the spread beside it",
    )
    p.set_defaults(func=bench.cmd_bench_api)


def add_bench_console_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "console",
        help="the console: event latency to a browser's SSE, an hour of events, the "
        "cost of progress events on training",
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--events", type=_count, default=36_000, help="soak events (36,000: ten hours of 1 Hz events)")
    p.add_argument("--rate", type=_positive, default=100.0, help="soak events per second")
    p.add_argument("--latency-events", type=_count, default=300)
    p.add_argument(
        "--train-repeats", type=_count, default=6, help="with/without pairs of training runs, interleaved AB, BA, ..."
    )
    p.add_argument("--data", type=Path, help="a dataset for the training-speed phase (default: a tiny one)")
    p.add_argument("--listing-repeats", type=_count, default=15, help="GET /v1/jobs timings, the median taken")
    p.set_defaults(func=bench.cmd_bench_console)


def add_bench_tone_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "tone", help="a standard push on the skull at muscle tone 0 / 0.5 / 1: peak deflection, recovery, effort"
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--impulse-ns", type=_positive, default=2.0, help="the push's impulse (N·s) on the skull")
    p.add_argument("--push-ms", type=_positive, default=20.0, help="how long the push's force acts (ms)")
    p.add_argument(
        "--controller",
        action="append",
        help="a network (run/model directory, model.onnx or API URL) pushed beside the oracle (repeatable)",
    )
    eval_cmd._add_loop_args(p)
    _add_model_args(p)
    p.set_defaults(func=bench.cmd_bench_tone)


def add_bench_stream_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser("stream", help="the simulation service: 1, 2, 4 sessions via a real inference API")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--duration-s", type=_positive, default=8.0, help="length of each measured phase")
    p.add_argument(
        "--model",
        type=Path,
        help="a trained SdA run directory (default: a tiny one, trained first; "
        "speed depends on the architecture, not the training)",
    )
    p.set_defaults(func=bench.cmd_bench_stream)


def _tones(text: str) -> tuple[float, ...]:
    """--aggregate-tones 0,0.5,1: a comma list of tones, each a number in [0, 1]."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"want a comma list of tones in [0, 1], got {text!r}") from None
    if any(not 0.0 <= v <= 1.0 for v in values):  # also refuses nan
        raise argparse.ArgumentTypeError(f"each tone must be in [0, 1], got {text!r}")
    return values


def _registry_location(text: str) -> Path | str:
    """A registry directory (a Path) or an fsspec URL such as s3://bucket/models (kept as text)."""
    return text if "://" in text else Path(text)


def _json_object(text: str) -> dict[str, str]:
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc.msg} at column {exc.colno}") from exc
    if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in value.items()):
        raise argparse.ArgumentTypeError('need a JSON object of names to controller specs, e.g. {"sda": "oracle"}')
    return value


def add_sim_parser(sub: Sub) -> None:
    p = sub.add_parser("sim", help="the simulation service: the closed loop live, streamed to the browser viewer")
    p.add_argument("--host", help="listen address (default: the service's)")
    p.add_argument("--port", type=_port, help="listen port (default: the service's)")
    p.add_argument(
        "--controller",
        help="oracle, reflex, a model directory or model.onnx, or http://HOST:PORT/MODEL[@vN] (default: the service's)",
    )
    p.add_argument("--model", metavar="NAME", help="registered neck-head model, e.g. neck72 (default: the service's)")
    p.add_argument(
        "--controllers",
        type=_json_object,
        metavar="JSON",
        help='named controllers for the viewer\'s switch, e.g. \'{"sda": "http://127.0.0.1:8000/sda-fast", '
        '"shallow": "http://127.0.0.1:8000/shallow-fast"}\' (default: $NECKHEAD_SIM_CONTROLLERS)',
    )
    p.set_defaults(func=sim.cmd_sim)


def add_console_parser(sub: Sub) -> None:
    p = sub.add_parser(
        "console",
        help="the dashboard backend: datagen jobs, training runs, models, workers, live "
        "events (SSE); the dashboard at /console once web/dist is built",
    )
    p.add_argument("--host", help="listen address (default: $NECKHEAD_HOST, else 127.0.0.1)")
    p.add_argument("--port", type=_port, help="listen port (default: $NECKHEAD_CONSOLE_PORT, else 8090)")
    p.add_argument("--broker", help="redis://host:port/db or 'embedded' (default: $NECKHEAD_BROKER_URL, else embedded)")
    p.add_argument("--data-root", type=Path, help="datasets directory (default: $NECKHEAD_DATA_ROOT, else out/data)")
    p.add_argument("--runs-root", type=Path, help="run directories (default: $NECKHEAD_RUNS_ROOT, else out/runs)")
    p.add_argument(
        "--registry",
        type=_registry_location,
        help="model registry: a directory or an s3:// URL (default: $NECKHEAD_REGISTRY_DIR, else out/registry)",
    )
    p.add_argument(
        "--inference-url", help="the inference API (default: $NECKHEAD_INFERENCE_URL, else http://127.0.0.1:8000)"
    )
    p.set_defaults(func=console_cmd.cmd_console)


def add_up_parser(sub: Sub) -> None:
    p = sub.add_parser(
        "up",
        help="the whole stack as local processes behind one origin (nginx): workers, inference "
        "API, simulation service, console; Ctrl-C stops it all",
    )
    p.add_argument("--port", type=_port, default=8080, help="the one origin's port (default 8080)")
    p.add_argument(
        "--host", default="127.0.0.1", help="the one origin's listen address (the services stay on loopback)"
    )
    p.add_argument(
        "--broker",
        help="redis://host:port/db or 'embedded' (default: $NECKHEAD_BROKER_URL, else "
        "embedded); a Redis given must answer now",
    )
    p.add_argument(
        "--registry",
        type=_registry_location,
        help="model registry: a directory or an s3:// URL (default: $NECKHEAD_REGISTRY_DIR, else out/registry);"
        " an empty one gets a small trained model first",
    )
    p.add_argument("--data-root", type=Path, help="datasets (default: $NECKHEAD_DATA_ROOT, else out/data)")
    p.add_argument("--runs-root", type=Path, help="training runs (default: $NECKHEAD_RUNS_ROOT, else out/runs)")
    p.add_argument(
        "--state-dir",
        type=Path,
        default=Path("out") / "stack",
        help="where state.json (pids, URLs, restarts) is kept (default out/stack)",
    )
    p.add_argument("--datagen-concurrency", type=_count, default=1, help="pool processes of the datagen worker")
    p.add_argument(
        "--restart",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="restart a service that crashes, with backoff (default on)",
    )
    p.set_defaults(func=up.cmd_up)


def add_bench_stack_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "stack",
        help="the whole stack under load and faults: farm job, training run, 4 live "
        "sessions, 500 req/s; a worker SIGKILLed, Redis restarted, one inference replica killed",
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rate", type=_positive, default=500.0, help="open-loop /v1/activations rate (req/s)")
    p.add_argument("--sessions", type=_count, default=4, help="live simulation sessions")
    p.add_argument("--phase-s", type=_positive, default=10.0, help="steady load before the faults, and after them")
    p.add_argument(
        "--grid",
        default="head=-50:50:5,shoulders=-25:25:5,shard=9",
        help="the farm job's grid (default: 53,361 poses in 49 shards; see `datagen --grid`)",
    )
    p.set_defaults(func=up.cmd_bench_stack)


def add_bench_s3_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "s3",
        help="the small grid through the farm to a real S3 server (moto) byte-identical to the local one, a training "
        "run reading it, its model registered and served from S3",
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--grid", default="small", help="the grid (default small: 203,401 poses in 50 shards)")
    p.add_argument(
        "--broker",
        choices=("redis", "embedded"),
        default="redis",
        help="the farm's broker: a private redis-server the bench starts (default), or the embedded one",
    )
    p.add_argument("--workers", type=_count, default=1, help="the farm's pool processes (as the S3 tests)")
    p.add_argument("--repeats", type=_count, default=1, help="runs of the two datagen jobs (median and spread)")
    p.set_defaults(func=bench_s3.cmd_bench_s3)


def add_demo_parser(sub: Sub) -> None:
    p = sub.add_parser("demo", help=demo.DEMO_HELP)
    p.add_argument("--quick", action="store_true", help="coarser sweep and the tiny grid")
    p.add_argument("--data", type=Path, default=Path("out") / "demo-data", help="where the farm writes the dataset")
    p.add_argument("--run", type=Path, default=Path("out") / "demo-run", help="where the demo model is trained")
    p.add_argument(
        "--viewer-shot", type=Path, default=Path("out") / "demo-viewer.png", help="the live viewer's screenshot"
    )
    p.add_argument("--no-viewer", action="store_true", help="stop after the closed-loop table")
    p.set_defaults(func=demo.cmd_demo)


def add_bench_base_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "base", help="driving the shoulder base along the wagon paths: computed torque vs servos vs a mocap weld"
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seconds", type=_positive, default=6.0, help="of each wagon scenario's path")
    p.add_argument("--repeats", type=_count, default=3)
    p.set_defaults(func=bench.cmd_bench_base)


def add_bench_eyes_parser(bench_sub: Sub) -> None:
    p = bench_sub.add_parser(
        "eyes", help="saccades' main sequence, pursuit gain and lag, gaze error in the loop (oracle; nothing trained)"
    )
    p.add_argument("--out", type=Path, required=True)
    eval_cmd._add_loop_args(p)
    p.set_defaults(func=bench.cmd_bench_eyes)


def add_bench_loop_parser(bench_sub: Sub) -> None:
    from neckhead.cli import bench_loop

    p = bench_sub.add_parser(
        "loop", help="the closed loop's real-time factor and where a physics step's time goes (oracle, ONNX SdA)"
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument(
        "--scenario", action="append", help="a library scenario (repeatable; default level_doll_orbit, wagon_ride)"
    )
    p.add_argument("--onnx", action="append", help="a trained run directory or its model.onnx (repeatable)")
    p.add_argument("--tiny", type=Path, help="also the tiny SdA, trained under this directory when absent (seconds)")
    p.add_argument("--repeats", type=_count, default=5)
    p.add_argument("--seconds", type=_positive, help="of each scenario (default: all of it)")
    p.set_defaults(func=bench_loop.cmd_bench_loop)
