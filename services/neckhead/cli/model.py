"""`neckhead model info | export`."""

from __future__ import annotations

import argparse
import json

from neckhead.cli.common import _check_model_args, _model, _write_atomic, check_out_file


def cmd_model_info(args: argparse.Namespace) -> int:
    from neckhead.biomech.registry import layer_counts, model_range, registered_for

    _check_model_args(args)
    model = _model(args)
    info = model.info()
    info["muscles"]["by_layer"] = layer_counts(model)  # the registry's layers for a model without an anatomy table
    entry = registered_for(model)
    info["registered_as"] = entry.name if entry is not None else None
    info["range"] = model_range(model).to_dict()  # the grid and scenario factor every stage fits it with
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        m = info["muscles"]
        print(
            f"{info['model']}: {m['total']} muscles {m['by_layer'] or ''}, {info['n_ball_joints']} ball joints, "
            f"{info['neck_dofs']} neck DOF ({info['independent_dofs']} independent), eyes {info['eyes']['dofs']} DOF"
        )
        print(f"anatomy hash {info['anatomy_hash']}")
        r = info["range"]
        print(
            f"range: head ±{r['head_deg']:g}°, shoulders ±{r['shoulders_deg']:g}°, grid {r['grid']}, scenarios "
            f"x{r['scenario_factor']:g}" + ("" if entry is not None else " (unregistered: neck72's range assumed)")
        )
        for fix in info["compat_fixes"]:
            print(f"compat: {fix}")
    return 0


def cmd_model_export(args: argparse.Namespace) -> int:
    check_out_file(args.out, "OUT")
    _check_model_args(args)
    model = _model(args)
    _write_atomic(args.out, model.xml)
    print(
        f"wrote {args.out} ({model.name}, anatomy {model.anatomy_hash[:12]}); view: python -m mujoco.viewer "
        f"--mjcf {args.out}"
    )
    return 0
