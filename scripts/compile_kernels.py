#!/usr/bin/env python
"""Compile the numba kernels of a copy of cdpr_slice2traj and cache them beside its sources,
by running what users run on the bundled samples (every command, both output formats, the
3-cable and the 4-cable configs, every way of smoothing the fill), so that a later run
finds them compiled.

    python scripts/compile_kernels.py [PACKAGE_PARENT]

setup.py runs it on the wheel's build tree (PACKAGE_PARENT = build/lib): `pip install .`
then ships the cache in the wheel and the first run after installing starts at once. numba
keys a cache by the content of each source file, the numba version and the CPU, so a copy
installed elsewhere, on another numba or another CPU compiles again (and says so).
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
CONFIGS = ROOT / "configs"
GCODE = SAMPLES / "cura_part.gcode"
PATH_CSV = SAMPLES / "paper_path.csv"
EXTRA = "speed,tension,feature,gcode_line"
SMOOTHING = ("none", "moving_average", "spline")   # besides the configs' own (blend)


def _smoothed(config: str, method: str, out: Path) -> str:
    """A copy of the config with the fill smoothed by another method."""
    data = yaml.safe_load(Path(config).read_text())
    data["gcode"]["smoothing"]["method"] = method
    path = out / f"{Path(config).stem}-{method}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def runs(out: Path) -> list[list[str]]:
    """Command lines (without the program name) that reach every kernel a user's run reaches:
    the README's first, then every bundled config with the sample G-code (every CSV column
    it can write, MCAP, both checked, the pre-flight), an xyz path, and every other way of
    smoothing the fill."""
    from cdpr_slice2traj.config import load_config

    laval = str(CONFIGS / "laval-3dof.yaml")
    lines = [["plan", str(GCODE), "-c", laval, "-o", str(out / "part.csv")]]
    for path in sorted(CONFIGS.glob("*.yaml")):
        config, csv, mcap = str(path), str(out / f"{path.stem}.csv"), str(out / f"{path.stem}.mcap")
        motor = load_config(path).robot.spool_radius_m is not None
        lines += [
            ["plan", str(GCODE), "-c", config, "-o", csv, "--columns", EXTRA + (",motor" if motor else "")],
            ["plan", str(GCODE), "-c", config, "-o", mcap],
            ["check", csv, "-c", config],
            ["check", mcap, "-c", config],
            ["check-config", config, str(GCODE)],
        ]
    lines.append(["plan", str(PATH_CSV), "-c", laval, "-o", str(out / "path.csv")])
    for method in SMOOTHING:
        lines.append(["plan", str(GCODE), "-c", _smoothed(laval, method, out), "-o", str(out / f"{method}.csv")])
    return [line + (["-j", "1", "-q"] if line[0] == "plan" else []) for line in lines]


def main(argv: list[str]) -> int:
    if argv:
        sys.path.insert(0, str(Path(argv[0]).resolve()))
    os.environ.pop("NUMBA_CACHE_DIR", None)   # cache beside the sources, not elsewhere
    os.environ.pop("NUMBA_DISABLE_JIT", None)
    import click
    from cdpr_slice2traj import cli

    failed = 0
    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as null:
        for line in runs(Path(tmp)):
            try:
                with contextlib.redirect_stdout(null):      # check's reports
                    cli.main(line, standalone_mode=False, prog_name="cdpr-plan")
            except click.ClickException as exc:
                failed += 1
                print(f"compile_kernels: {exc.format_message()}: cdpr-plan {' '.join(line)}",
                      file=sys.stderr)
            except SystemExit as exc:
                if exc.code:
                    failed += 1
                    print(f"compile_kernels: exit {exc.code}: cdpr-plan {' '.join(line)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
