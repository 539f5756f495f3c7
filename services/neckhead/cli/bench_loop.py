"""`neckhead bench loop`: the closed loop's real-time factor and its per-step profile (`neckhead.bench.loop`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from neckhead.cli.common import CliError, check_out_file, write_json


def cmd_bench_loop(args: argparse.Namespace) -> int:
    """The oracle (and the ONNX models given, or the tiny SdA) on each scenario, `--repeats` times; flags first."""
    from neckhead.bench.loop import SCENARIOS, median_table, onnx_factory, oracle_factory, run_loop_bench
    from neckhead.biomech.model import builtin_model
    from neckhead.control.controllers import ControllerError, resolve_model_files
    from neckhead.simulation.scenario import ScenarioError, load_scenario

    check_out_file(args.out, "--out")
    scenarios = tuple(args.scenario or SCENARIOS)
    for name in scenarios:
        try:
            load_scenario(name)
        except (ScenarioError, OSError) as exc:
            raise CliError(f"bench loop: --scenario {name}: {exc}") from exc
    for ref in args.onnx or []:
        try:
            resolve_model_files(ref)
        except ControllerError as exc:
            raise CliError(f"bench loop: --onnx {ref}: {exc}") from exc
    if args.tiny is not None and args.tiny.exists() and not args.tiny.is_dir():
        raise CliError(f"bench loop: --tiny {args.tiny} is not a directory")
    model = builtin_model()
    controllers: list[tuple[str, Any]] = [("oracle", oracle_factory)]
    refs = [(Path(ref).name or str(ref), str(ref)) for ref in args.onnx or []]
    if args.tiny is not None:
        refs.append(("sda-tiny", str(_tiny_run(args.tiny))))
    controllers += [(label, onnx_factory(ref, model)) for label, ref in refs]
    print(f"bench loop: {len(controllers)} controller(s) x {', '.join(scenarios)}, {args.repeats} repeats ...")
    result = run_loop_bench(model, controllers, scenarios=scenarios, repeats=args.repeats, seconds=args.seconds)
    result["controllers"] = {label: ref for label, ref in refs} | {"oracle": "static optimum"}
    write_json(args.out, result, allow_nan=False)
    print(median_table(result))
    for name, check in result["acceptance"].items():
        if isinstance(check, dict):
            print(f"{name}: {str(check['status']).upper()}")
    print(f"verdict: {result['acceptance']['verdict']}; wrote {args.out} ({result['wall_s']:.0f} s)")
    return 0


def _tiny_run(base: Path) -> Path:
    """The tiny SdA's run directory under `base` (trained there in seconds when absent: `neckhead.bench.tiny_model`)."""
    from neckhead.bench.tiny_model import tiny_dataset, train_tiny

    run = base / "runs" / "sda-tiny"
    if (run / "model.onnx").is_file() and (run / "model.json").is_file():
        return run
    base.mkdir(parents=True, exist_ok=True)
    return train_tiny(tiny_dataset(base / "data"), run)
