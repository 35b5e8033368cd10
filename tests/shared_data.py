"""Where the shared slicer prints are: ``shared/gcode`` beside the repository, else
/work/shared/gcode (the workplace's copy, for checkouts elsewhere, e.g. worktrees); None
when neither exists, and the tests that need them skip."""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def shared_gcode_dir() -> Path | None:
    for d in (ROOT.parent / "shared" / "gcode", Path("/work/shared/gcode")):
        if d.is_dir():
            return d
    return None
