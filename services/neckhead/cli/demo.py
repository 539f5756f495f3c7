"""`neckhead demo`: the whole pipeline on one machine (its body is neckhead.demo)."""

from __future__ import annotations

import argparse

from neckhead.cli.common import check_out_dir, check_out_file

DEMO_HELP = (
    "the whole pipeline on this machine: solve and hold a sweep of poses, generate a dataset on the embedded "
    "farm, train a small SdA, aggregate it, evaluate it in the closed loop beside the oracle and the reflex, "
    "then serve it and watch it live in the browser viewer (a screenshot in out/demo-viewer.png)"
)


def cmd_demo(args: argparse.Namespace) -> int:
    from neckhead.demo import run_demo

    check_out_dir(args.data, "--data")
    check_out_dir(args.run, "--run")
    if args.viewer_shot is not None:
        check_out_file(args.viewer_shot, "--viewer-shot")
    return run_demo(
        quick=args.quick, data_dir=args.data, run_dir=args.run, viewer_shot=None if args.no_viewer else args.viewer_shot
    )
