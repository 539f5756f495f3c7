"""`neckhead up`: the whole stack as local processes behind one origin (see neckhead.stack and docs/stack.md)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from types import FrameType
from typing import Any

from neckhead.atomic import write_text_atomic


def _config(args: argparse.Namespace) -> Any:
    from neckhead.modelcard.registry import is_url
    from neckhead.stack.up import UpConfig

    env = dict(os.environ)
    registry = env.get("NECKHEAD_REGISTRY_DIR") or "out/registry"  # a URL kept whole (a Path folds s3:// to s3:/)
    return UpConfig(
        port=args.port,
        host=args.host,
        broker=args.broker,
        registry=args.registry or (registry if is_url(registry) else Path(registry)),
        data_root=args.data_root or Path(env.get("NECKHEAD_DATA_ROOT") or "out/data"),
        runs_root=args.runs_root or Path(env.get("NECKHEAD_RUNS_ROOT") or "out/runs"),
        state_dir=args.state_dir,
        datagen_concurrency=args.datagen_concurrency,
        restart=args.restart,
        env=env,
    )


class _Signals:
    """SIGINT/SIGTERM: the first stops everything in reverse order, the next kills everything at once."""

    def __init__(self) -> None:
        self.count = 0
        self.supervisors: list[Any] = []
        signal.signal(signal.SIGINT, self.handle)
        signal.signal(signal.SIGTERM, self.handle)

    def handle(self, signum: int, _frame: FrameType | None) -> None:
        self.count += 1
        for sup in self.supervisors:
            if self.count == 1:
                sup.say(f"{signal.Signals(signum).name}: stopping everything in reverse order (again to kill now)")
                sup.request_stop()
            else:
                sup.say("killing everything now")
                sup.kill_all_now()


def _bootstrap(p: Any, signals: _Signals) -> int | None:
    """The bootstrap steps of an empty registry; an exit code when `up` must end, None to go on."""
    from neckhead.stack.supervisor import Supervisor

    boot = Supervisor([], sys.stdout)
    signals.supervisors = [boot]
    boot.say(
        f"the registry {p.cfg.registry} is empty: training a small model first ("
        + " then ".join(s.name for s in p.bootstrap)
        + ")"
    )
    for step in p.bootstrap:
        code = boot.run_once(step)
        if boot.stopping:
            return 130
        if code != 0:
            print(
                f"neckhead: error: up: the bootstrap step `{step.name}` failed with code {code} (its log is above); "
                "nothing else was started",
                file=sys.stderr,
            )
            return 1
    signals.supervisors = []
    return None


class _State:
    """out/stack/state.json: pids, URLs, restarts and the supervisor's events (what `bench stack` reads)."""

    def __init__(self, path: Path, p: Any, specs: list[Any], models: Any) -> None:
        self.path, self.p, self.specs, self.models = path, p, specs, models
        self.events: list[dict[str, Any]] = []
        self.sup: Any = None
        self.state = "starting"

    def on_event(self, event: Any) -> None:
        self.events.append(
            {
                "t": event.t,
                "service": event.service,
                "kind": event.kind,
                "pid": event.pid,
                "code": event.code,
                "detail": event.detail,
            }
        )
        self.save()

    def save(self, state: str | None = None) -> None:
        if state is not None:
            self.state = state
        if self.sup is None:
            return
        restarts = self.sup.restarts()
        services = {
            s.name: {"pid": self.sup.pid(s.name), "url": s.url, "restarts": restarts[s.name]} for s in self.specs
        }
        m = self.models
        write_text_atomic(
            self.path,
            json.dumps(
                {
                    "pid": os.getpid(),
                    "state": self.state,
                    "url": self.p.url,
                    "broker": self.p.broker.describe(),
                    "models": {"serve": m.serve, "controllers": m.controllers, "newest": m.newest},
                    "ports": self.p.ports,
                    "services": services,
                    "events": self.events,
                },
                indent=2,
            )
            + "\n",
        )


def cmd_up(args: argparse.Namespace) -> int:
    from neckhead.stack.supervisor import StartError, Supervisor
    from neckhead.stack.up import plan, service_specs

    cfg = _config(args)
    p = plan(cfg)  # every check: a StackError is one `neckhead: error:` line, nothing started
    cfg.state_dir.mkdir(parents=True, exist_ok=True)
    state_file = cfg.state_dir / "state.json"
    print(
        f"neckhead up: broker {p.broker.describe()}, registry {cfg.registry}, data {cfg.data_root}, runs "
        f"{cfg.runs_root}; one origin at {p.url}/ (state {state_file})",
        flush=True,
    )
    signals = _Signals()
    with tempfile.TemporaryDirectory(prefix="neckhead-up-") as work:
        if p.bootstrap and (code := _bootstrap(p, signals)) is not None:
            return code
        specs, models = service_specs(p, Path(work))
        state = _State(state_file, p, specs, models)
        sup = Supervisor(specs, sys.stdout, on_event=state.on_event)
        state.sup = sup
        signals.supervisors = [sup]
        sup.say(f"starting {len(specs)} services in order: {', '.join(s.name for s in specs)}")
        t0 = time.monotonic()
        try:
            sup.start()
        except StartError as exc:
            state.save("failed")
            print(f"neckhead: error: up: {exc}", file=sys.stderr)
            return 1 if signals.count == 0 else 130
        state.save("ready")
        sup.say(
            f"ready in {time.monotonic() - t0:.1f} s: viewer {p.url}/ , dashboard {p.url}/console , APIs "
            f"{p.url}/api/sim/ , {p.url}/api/console/ , {p.url}/api/inference/ (Ctrl-C stops)"
        )
        try:
            sup.watch()
        finally:
            state.save("stopping")
            codes = sup.stop()
            state.save("stopped")
        bad = {k: v for k, v in codes.items() if v not in (0, None, -signal.SIGTERM, -signal.SIGQUIT)}
        sup.say("stopped: nothing left running" + (f" (exit codes {bad})" if bad else ""))
    return 0


def cmd_bench_stack(args: argparse.Namespace) -> int:
    """`neckhead bench stack`: the stack under load and faults (neckhead.bench.stack); JSON + PNG."""
    from neckhead.bench.stack import StackBenchConfig, run_stack_bench
    from neckhead.cli.bench import _print_checks
    from neckhead.cli.common import check_out_file, write_json
    from neckhead.data.grid import parse_grid

    check_out_file(args.out, "--out")
    from neckhead.cli.common import CliError

    try:
        parse_grid(args.grid)
    except (ValueError, KeyError) as exc:
        raise CliError(f"--grid: {exc}") from exc
    cfg = StackBenchConfig(
        rate=args.rate, sessions=args.sessions, phase_s=args.phase_s, grid=args.grid, plot=args.out.with_suffix(".png")
    )
    result = run_stack_bench(cfg, work_dir=args.out.with_suffix(".work"))
    write_json(args.out, result)
    _print_checks(result["acceptance"])
    print(f"wrote {args.out} and {cfg.plot}")
    return 0
