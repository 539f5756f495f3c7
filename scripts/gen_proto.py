"""Generate the Python protobuf code of the simulation stream's wire contract (proto/neckhead/v1/sim.proto).

    python scripts/gen_proto.py           # regenerate services/neckhead/simulation/wire/sim_pb2.py(i)
    python scripts/gen_proto.py --check   # generate into a temporary directory; exit 1 when the committed code differs

Uses grpcio-tools' bundled protoc (pinned in the dev extra), so every machine generates the same bytes.
"""

from __future__ import annotations

import argparse
import difflib
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROTO_ROOT = ROOT / "proto"
PROTO = Path("neckhead/v1/sim.proto")
DEST = ROOT / "services" / "neckhead" / "simulation" / "wire"
OUTPUTS = ("sim_pb2.py", "sim_pb2.pyi")


def generate(out_dir: Path) -> dict[str, str]:
    """Run protoc into `out_dir`; the generated files' text by name."""
    cmd = [
        sys.executable,
        "-m",
        "grpc_tools.protoc",
        f"-I{PROTO_ROOT}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        str(PROTO_ROOT / PROTO),
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"protoc failed ({result.returncode}):\n{result.stderr}")
    gen = out_dir / PROTO.parent
    return {name: (gen / name).read_text() for name in OUTPUTS}


def stale(generated: dict[str, str], dest: Path = DEST) -> list[str]:
    """Unified diffs of each committed file that differs from the freshly generated one (empty: up to date)."""
    diffs = []
    for name, text in generated.items():
        path = dest / name
        current = path.read_text() if path.is_file() else ""
        if current != text:
            diffs.append(
                "".join(
                    difflib.unified_diff(
                        current.splitlines(True), text.splitlines(True), f"committed/{name}", f"generated/{name}", n=1
                    )
                )
            )
    return diffs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare with the committed code instead of writing")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        generated = generate(Path(tmp))
    if args.check:
        diffs = stale(generated)
        if diffs:
            print("the committed protobuf code is stale; run `make proto`:\n" + "\n".join(diffs)[:20000])
            return 1
        print("protobuf code is up to date")
        return 0
    DEST.mkdir(parents=True, exist_ok=True)
    for name, text in generated.items():
        (DEST / name).write_text(text)
        print(f"wrote {DEST / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
