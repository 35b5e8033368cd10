#!/usr/bin/env python3
"""More than three cables, every limit, end to end: plan with the CLI, then `cdpr-plan check`.

    python benchmarks/bench_ncable_check.py                    # paths and whole shared prints
    python benchmarks/bench_ncable_check.py --lines 3000       # the prints' first 3000 lines
    python benchmarks/bench_ncable_check.py --files none       # the two paths only

For each bundled config with more than three anchors: the paper's path scaled into the
workspace, a helix, and every shared print (placed on the config's bed), each planned by
`cdpr-plan` (CSV at the config's rate, tensions included) and read back by `cdpr-plan check`,
which shares no planning code. Prints one row per input: samples, print time, check's
verdict, and per quantity the worst reading as a fraction of its allowed value (1.0 = at
the tolerance; a margin reads as limit minus worst, so 'margin' shows the least margin in
N/kg instead).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from shared_prints import gcode_dir

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CONFIGS = ("hangprinter-4", "suspended-4")
# a point well inside each workspace (robot frame, m) and the box the paths are scaled into
PLACES = {"hangprinter-4": ((-0.05, -0.15, 0.3), 0.4), "suspended-4": ((0.0, 0.0, 1.6), 0.6)}
RATIOS = (("speed", "speed"), ("accel", "accel"), ("jerk", "tangential_jerk"),
          ("force", "written_tension_force"))
MARGINS = (("margin", "tension_margin"), ("written", "written_tension_margin"))


def paper_path(centre, size, up):
    p = np.loadtxt(REPO / "samples" / "paper_path.csv", delimiter=",", skiprows=1)
    p = (p - 0.5 * (p.min(axis=0) + p.max(axis=0))) * (size / np.ptp(p, axis=0).max())
    return np.asarray(centre) + p * np.array([1.0, 1.0, -1.0 if up else 1.0])   # paper: z down


def helix(centre, size, up, turns=2.0, ds=0.001):
    r, pitch = 0.25 * size, 0.1 * size
    t = np.linspace(0, 2 * np.pi * turns, int(2 * np.pi * r * turns / ds))
    return np.asarray(centre) + np.column_stack([r * np.cos(t) - r, r * np.sin(t),
                                                 (1.0 if up else -1.0) * pitch * t / (2 * np.pi)])


def cli(*args) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    return subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", *map(str, args)],
                          capture_output=True, text=True, env=env)


def run_one(src: Path, cfg: Path, work: Path) -> dict:
    out, rep = work / "o.csv", work / "r.json"
    t0 = time.perf_counter()
    res = cli(src, "-c", cfg, "-o", out, "--columns", "tension", "--overwrite", "-j", "2", "-q")
    wall = time.perf_counter() - t0
    if res.returncode:
        return {"error": f"plan exit {res.returncode}: {res.stderr.strip().splitlines()[-1]}"}
    res = cli("check", out, "-c", cfg, "--json", rep, "--overwrite")
    report = json.loads(rep.read_text())
    out.unlink()
    q = {d["key"]: d for d in report["quantities"]}
    row = {"samples": report["n_samples"], "print_s": report["duration_s"], "plan_wall_s": wall,
           "ok": report["ok"], "exit": res.returncode,
           "failed": [k for k, d in q.items() if not d["ok"]]}
    for label, key in RATIOS:
        d = q.get(key)
        row[label] = d["worst"] / d["allowed"] if d and d["allowed"] else None
    for label, key in MARGINS:
        d = q.get(key)
        row[label] = d["worst"] if d else None
    return row


def inputs(args, cfg_name: str, up: bool, work: Path):
    centre, size = PLACES[cfg_name]
    for name, make in (("paper path", paper_path), ("helix", helix)):
        path = work / f"{name.replace(' ', '_')}.csv"
        np.savetxt(path, make(centre, size, up), delimiter=",", header="x,y,z", comments="",
                   fmt="%.9f")
        yield name, path
    if args.files == "none":
        return
    for g in sorted(gcode_dir().glob("*.gcode")):
        if args.lines:
            cut = work / g.name
            with g.open("rb") as fh:
                cut.write_bytes(b"".join(ln for _, ln in zip(range(args.lines), fh)))
            g = cut
        yield g.name, g


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lines", type=int, default=0, help="only the prints' first lines (0: whole)")
    ap.add_argument("--files", default="all", choices=["all", "none"])
    args = ap.parse_args()
    head = (f"{'config':<14} {'input':<28} {'samples':>10} {'print s':>9} {'plan s':>7} "
            f"{'speed':>6} {'accel':>6} {'jerk':>6} {'force':>6} {'margin':>8} {'written':>8}  check")
    print("worst / allowed for speed, accel, jerk and the written tensions' force balance; "
          "least margin (N/kg) for the tension rows")
    print(head)
    print("-" * len(head))
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in CONFIGS:
            cfg = REPO / "configs" / f"{name}.yaml"
            up = "z_up" in cfg.read_text()
            for label, src in inputs(args, name, up, work):
                r = run_one(src, cfg, work)
                if "error" in r:
                    bad += 1
                    print(f"{name:<14} {label:<28} {r['error']}")
                    continue
                bad += not r["ok"]
                f = (lambda x, w=6, p=4: f"{x:>{w}.{p}f}" if x is not None else f"{'-':>{w}}")
                verdict = "OK" if r["ok"] else "FAIL " + ",".join(r["failed"])
                print(f"{name:<14} {label:<28} {r['samples']:>10} {r['print_s']:>9.1f} "
                      f"{r['plan_wall_s']:>7.1f} {f(r['speed'])} {f(r['accel'])} {f(r['jerk'])} {f(r['force'])} "
                      f"{f(r['margin'], 8, 3)} {f(r['written'], 8, 3)}  {verdict}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
