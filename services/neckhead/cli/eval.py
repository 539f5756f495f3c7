"""`neckhead eval`: one controller on one scenario in the closed loop; and the loop flags `bench sim` shares."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from neckhead.cli.common import CliError, _check_model_args, _finite, _model, check_out_file, write_json

if TYPE_CHECKING:
    from neckhead.simulation.loop import LoopSettings


def _add_loop_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt-s", type=_finite, default=0.001, help="physics step (s)")
    p.add_argument("--control-hz", type=_finite, default=100.0, help="voluntary control rate")
    p.add_argument("--kp", type=_finite, default=50.0, help="reflex length gain")
    p.add_argument("--kd", type=_finite, default=2.0, help="reflex velocity gain")
    p.add_argument("--look-ahead-deg", type=_finite, default=10.0, help="bound on the egocentric error input")


def _loop_settings(args: argparse.Namespace, **changes: Any) -> LoopSettings:
    """The loop flags as LoopSettings, or a CliError naming the bad one."""
    from dataclasses import replace

    from neckhead.simulation.loop import LoopSettings

    try:
        settings = LoopSettings(
            physics_dt_s=args.dt_s,
            control_hz=args.control_hz,
            kp=args.kp,
            kd=args.kd,
            look_ahead_deg=args.look_ahead_deg,
        )
        return replace(settings, **changes) if changes else settings
    except ValueError as exc:
        raise CliError(f"loop settings: {exc}") from exc


def cmd_eval(args: argparse.Namespace) -> int:
    from neckhead.bench.sim import fitted_scenario
    from neckhead.biomech.registry import model_range
    from neckhead.control.controllers import build_controller
    from neckhead.control.evaluate import evaluate, loop_settings_for, plot_rollout
    from neckhead.simulation.scenario import load_scenario

    plot = args.plot or args.out.with_suffix(".png")
    check_out_file(args.out, "--out")
    check_out_file(plot, "--plot")
    if plot.absolute() == args.out.absolute():
        raise CliError("--plot and --out name the same file")
    if args.record is not None:
        check_out_file(args.record, "--record")
        if args.record.suffix.lower() not in (".parquet", ".csv"):
            raise CliError(f"--record: name a .parquet or .csv file, got {args.record}")
    _loop_settings(args)
    _check_model_args(args)
    scenario = load_scenario(args.scenario)
    model = _model(args)
    fit = model_range(model)  # a registered third-party model: its scenario factor and its head range
    scenario = fitted_scenario(scenario, model, fit.scenario_factor)
    controller = build_controller(args.controller, model)
    try:
        loop = _loop_settings(args, head_range_deg=fit.head_deg)
        settings = loop_settings_for(controller, loop, scenario, args.setpoint)
    except ValueError as exc:
        raise CliError(f"loop settings for {scenario.name}: {exc}") from exc
    metrics, rollout = evaluate(model, controller, scenario, settings)
    write_json(args.out, metrics, allow_nan=False)
    plot_rollout(rollout, metrics, plot)
    if args.record is not None:
        from neckhead.simulation.recording import rollout_table, write_recording

        write_recording(rollout_table(rollout, model.muscle_names), args.record)
    he, ge = metrics["head_error_deg"], metrics["gaze_error_deg"]
    print(
        f"{metrics['scenario']} with {metrics['controller']['name']}: head error RMS {_num(he['rms'])} / p95 "
        f"{_num(he['p95'])} / max {_num(he['max'])} deg, gaze RMS {_num(ge['rms'])} deg, "
        + (
            f"COLLAPSED at {metrics['collapse_time_s']:.2f} s ({metrics['collapse_reason']})"
            if metrics["collapsed"]
            else "no collapse"
        )
        + f", real-time factor {metrics['realtime_factor']:.1f}; wrote {args.out} and {plot}"
    )
    return 0


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"
