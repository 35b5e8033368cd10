"""The shared slicer prints the benchmarks run on: where tests/shared_data.py finds them."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from shared_data import shared_gcode_dir  # noqa: E402


def gcode_dir() -> Path:
    d = shared_gcode_dir()
    if d is None:
        sys.exit("no shared/gcode beside the repository or at /work/shared/gcode")
    return d


def largest_print() -> Path:
    return max((p for p in gcode_dir().iterdir() if p.suffix == ".gcode"), key=lambda p: p.stat().st_size)
