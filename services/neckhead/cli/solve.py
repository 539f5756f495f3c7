"""`neckhead solve`: IK + static optimization of one pose, optionally held with the stretch reflex."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from neckhead.cli.common import _check_model_args, _model


def cmd_solve(args: argparse.Namespace) -> int:
    from neckhead.biomech.reflex import ReflexGains, StretchReflex, hold_pose
    from neckhead.biomech.statics import StaticOptimizer, StaticsSettings

    _check_model_args(args)  # the pose's range is checked by the IK before it solves
    model = _model(args)
    opt = StaticOptimizer(model, StaticsSettings(solver=args.solver))
    sp, sr = math.radians(args.shoulder_pitch_deg), math.radians(args.shoulder_roll_deg)
    res = opt.solve_pose(math.radians(args.yaw_deg), math.radians(args.pitch_deg), sp, sr)
    out: dict[str, Any] = {
        "model": model.name,
        "anatomy_hash": model.anatomy_hash,
        "yaw_deg": args.yaw_deg,
        "pitch_deg": args.pitch_deg,
        "shoulder_pitch_deg": args.shoulder_pitch_deg,
        "shoulder_roll_deg": args.shoulder_roll_deg,
        "head_world_yaw_deg": math.degrees(res.head_yaw_world_rad),
        "head_world_pitch_deg": math.degrees(res.head_pitch_world_rad),
        "feasible": res.feasible,
        "residual_nm": res.residual_nm,
        "activations": dict(zip(model.muscle_names, res.activations.round(6).tolist(), strict=True)),
        "muscle_lengths_m": res.muscle_lengths.round(6).tolist(),
        "qpos": res.qpos.tolist(),
    }
    if args.hold_s > 0:
        gains = ReflexGains(args.kp, args.kd)
        held = hold_pose(
            model,
            res.qpos,
            res.activations,
            shoulder_pitch_rad=sp,
            shoulder_roll_rad=sr,
            duration_s=args.hold_s,
            reflex=StretchReflex(model, gains),
        )
        out["hold"] = {
            "duration_s": args.hold_s,
            "reflex": gains.to_dict(),
            "final_drift_deg": held.final_drift_deg,
            "peak_drift_deg": held.peak_drift_deg,
        }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        _print_solution(out, res.feasible, res.residual_nm, args.hold_s)
    return 0 if res.feasible else 1


def _print_solution(out: dict[str, Any], feasible: bool, residual_nm: float, hold_s: float) -> None:
    active = sorted(out["activations"].items(), key=lambda kv: -kv[1])[:8]
    print(
        f"{'feasible' if feasible else 'INFEASIBLE'}, residual {residual_nm:.2e} N·m; "
        f"head in world: yaw {out['head_world_yaw_deg']:.2f}°, pitch {out['head_world_pitch_deg']:.2f}°"
    )
    print("most active: " + ", ".join(f"{n} {a:.3f}" for n, a in active))
    if "hold" in out:
        print(f"hold {hold_s:g} s with reflex: drift {out['hold']['final_drift_deg']:.4f}°")
