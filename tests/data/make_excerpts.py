"""Rebuild the G-code excerpts in this folder from the full files in shared/gcode.

    python tests/data/make_excerpts.py [--src /work/shared/gcode]

The excerpts are windows of consecutive lines copied verbatim from the originals (see
README.md for where the originals come from and their licences). Between two windows the
script inserts one comment naming the original line range of the next window and, because
both files use absolute extrusion (M82), one ``G92 E<value>`` that sets the extruder to the
value it had at that point in the original, so the first move of each window extrudes (or
retracts) exactly as in the original. Every window starts with a retraction, a travel or a
layer change, so no extruding move starts from a position the original did not have.
Nothing else is changed. The output is a pure function of the originals: running the
script again gives the same bytes.
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (source file, output file, header comment, windows of 1-based inclusive line ranges)
EXCERPTS = [
    ("cura_slicer.gcode", "cura_excerpt.gcode",
     "makreeltje/3d-printer Examples/cura_slicer.gcode @ 0ec47967982b0af657513f9cd478d6b286dad309; "
     "MIT, Copyright (c) 2025 3D Printer Cost Calculator",
     # start block + first skirt moves; wall-inner; wall-inner end + wall-outer (with a
     # retraction); skin; layer change to Z0.4 with M106 S85; end block (END_PRINT macro)
     [(1, 110), (716, 790), (1280, 1350), (1920, 1990), (3085, 3135), (44748, 44755)]),
    ("puzzle_all.gcode", "puzzle_excerpt.gcode",
     "remcoder/gcode-preview examples/vue-demo/public/puzzle_all.gcode @ "
     "1a2d2ec7b0cf8fabc848aebe29e36a987cf78f65; MIT, Copyright (c) 2017 Remco Veldkamp",
     # start block (G28, prime, M117), skirt, wall-inner, wall-outer, skin with retractions;
     # layer change to Z.4 with M106 S178.5; end block (G91 relative moves, G28 X0 Y0, G90)
     [(1, 250), (1910, 1940), (34249, 34261)]),
]

_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def e_before(lines: list[str], upto: int) -> float:
    """Raw E coordinate in effect before 1-based line ``upto`` (M82/M83, G90/G91, G92 E)."""
    e, rel_e, rel_all = 0.0, False, False
    for text in lines[:upto - 1]:
        code = text.split(";", 1)[0].strip().upper()
        if not code:
            continue
        words = dict((k, float(v)) for k, v in _WORD.findall(code))
        head = code.split()[0]
        if head == "M82":
            rel_e = False
        elif head == "M83":
            rel_e = True
        elif head == "G90":
            rel_all, rel_e = False, False
        elif head == "G91":
            rel_all = True
        elif head == "G92" and "E" in words:
            e = words["E"]
        elif head in ("G0", "G1", "G2", "G3") and "E" in words:
            e = e + words["E"] if (rel_e or rel_all) else words["E"]
    return e


def _fmt(e: float) -> str:
    return f"{e:.5f}".rstrip("0").rstrip(".") if e != int(e) else str(int(e))


def build(src_dir: Path, out_dir: Path = HERE) -> list[Path]:
    written = []
    for src, dst, origin, windows in EXCERPTS:
        raw = (src_dir / src).read_bytes().decode("utf-8")
        lines = raw.split("\n")
        out = [f"; EXCERPT of {src} ({origin}).",
               "; Windows of original lines, joined by a comment and a G92 E; see tests/data/README.md."]
        for k, (a, b) in enumerate(windows):
            out.append(f"; --- {src} lines {a}-{b} ---")
            if k > 0:
                out.append(f"G92 E{_fmt(e_before(lines, a))}")
            out.extend(lines[a - 1:b])
        path = out_dir / dst
        path.write_bytes(("\n".join(out) + "\n").encode("utf-8"))
        written.append(path)
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=HERE.parents[2] / "shared" / "gcode")
    args = ap.parse_args()
    src = args.src if args.src.is_dir() else Path("/work/shared/gcode")
    for p in build(src):
        print(p)


if __name__ == "__main__":
    main()
