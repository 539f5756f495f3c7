"""`neckhead bench s3`: the small grid through the farm to S3, trained from there, registered and served from there
(neckhead.bench.s3); JSON out."""

from __future__ import annotations

import argparse


def cmd_bench_s3(args: argparse.Namespace) -> int:
    from neckhead.bench.moto_server import MOTO
    from neckhead.bench.s3 import S3BenchConfig, run_s3_bench
    from neckhead.cli.bench import _print_checks
    from neckhead.cli.common import CliError, check_out_file, write_json
    from neckhead.data.grid import parse_grid

    check_out_file(args.out, "--out")
    try:
        parse_grid(args.grid)
    except (ValueError, KeyError) as exc:
        raise CliError(f"--grid: {exc}") from exc
    if not MOTO.is_file():
        raise CliError(f"no moto_server at {MOTO} (the bench's S3 server): install the dev extra")
    cfg = S3BenchConfig(grid=args.grid, broker=args.broker, workers=args.workers, repeats=args.repeats)
    result = run_s3_bench(cfg, args.out.with_suffix(".work"))
    write_json(args.out, result)
    _print_checks(result["acceptance"])
    print(f"wrote {args.out}")
    return 0
