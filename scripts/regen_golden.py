#!/usr/bin/env python
"""Regenerate the golden trajectories in tests/golden/ (compared byte for byte by
tests/test_golden.py).

    python scripts/regen_golden.py            # rewrite every golden file
    python scripts/regen_golden.py --check    # only compare; exit 1 if any differs

Run it after a deliberate change of the planner's output, look at the diff
(``git diff --stat tests/golden``, and e.g. ``cdpr-plan check`` on the new files), and commit
the new files with the change that caused them. Each golden file is what this command line
writes (run from the repository root)::

    cdpr-plan tests/data/<name>.gcode -c tests/data/golden-robot.yaml \\
        -o tests/golden/<name>.csv --rate 100 --columns feature,gcode_line -j 1 -q

The inputs are small excerpts of real slicer output (tests/data/README.md).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
GOLDEN = ROOT / "tests" / "golden"
CONFIG = DATA / "golden-robot.yaml"

# golden file name -> input; both relative to the repository root
CASES = {
    "cura_excerpt.csv": "tests/data/cura_excerpt.gcode",
    "puzzle_excerpt.csv": "tests/data/puzzle_excerpt.gcode",
}
OPTIONS = ["--rate", "100", "--columns", "feature,gcode_line", "-j", "1", "-q"]
MAX_BYTES = 1_000_000


def cli_args(name: str, output: str | Path) -> list[str]:
    """Arguments of ``cdpr-plan`` (after the program name) that make golden file ``name``."""
    return [str(ROOT / CASES[name]), "-c", str(CONFIG), "-o", str(output), "--overwrite",
            *OPTIONS]


def generate(name: str, output: Path) -> None:
    cmd = [sys.executable, "-m", "cdpr_slice2traj.cli", *cli_args(name, output)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"regen_golden: {' '.join(cmd)} failed ({res.returncode}):\n{res.stderr}")


def main() -> int:
    ap = argparse.ArgumentParser(description="Regenerate tests/golden/*.csv")
    ap.add_argument("--check", action="store_true", help="compare only, write nothing")
    args = ap.parse_args()
    GOLDEN.mkdir(exist_ok=True)
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in CASES:
            new = Path(tmp) / name
            generate(name, new)
            data = new.read_bytes()
            dest = GOLDEN / name
            old = dest.read_bytes() if dest.exists() else None
            same = old == data
            if len(data) > MAX_BYTES:
                print(f"warning: {name} is {len(data)} bytes (> {MAX_BYTES}); shorten the excerpt",
                      file=sys.stderr)
            if args.check:
                print(f"{name}: {'unchanged' if same else 'DIFFERS'}")
                status |= 0 if same else 1
            elif same:
                print(f"{name}: unchanged ({len(data)} bytes)")
            else:
                dest.write_bytes(data)
                rows = data.count(b"\n") - 1
                print(f"{name}: {'written' if old is None else 'UPDATED'} ({len(data)} bytes, {rows} samples)")
    return status


if __name__ == "__main__":
    sys.exit(main())
