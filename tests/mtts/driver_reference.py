"""Reference digests of the planner's time laws (tests/mtts/data/driver_digests.json), and
the cases they are made of; test_driver.py compares the planner against them bit for bit.

A digest is the sha256 of the bytes of ``prof_t, prof_s, prof_v, prof_off, duration_s`` of
every plan (every chunk of a job, in order). The cases:

* ``paths``: short paths of the stage tests (the paper path, a circle near the workspace
  edge, a tension-limited vertical line, a straight line, an L corner, a helix) planned
  by ``plan_subpaths`` on the paper's limits with a 1 ms quantum, and a case whose
  planner check finds an excess and repairs it (``repair``);
* ``long_path``: the first LONG_PATH_M of benchmarks/bench_plan.py's long smooth 3D path
  (lines and arcs, z varying) through ``pipeline.plan_toolpaths`` on
  configs/laval-3dof.yaml: its planner check finds an excess on its own (a repair);
* ``paper_csv``: samples/paper_path.csv through ``pipeline.plan_file`` on
  configs/laval-3dof.yaml at 1 kHz;
* ``gcode``: every shared print that plans, on the e2e test's placed config
  (tests/test_e2e_shared_gcode.placed_config) at 1 kHz, ``-j 1`` chunking: the e2e test's
  prefix of lines (``prefix``) and the whole file (``whole``; the vase, 4 MB, takes about
  3 min alone, and its planner check repairs 20 subpaths).

    python tests/mtts/driver_reference.py            # write the JSON (minutes)
    python tests/mtts/driver_reference.py --only paths paper_csv
    python tests/mtts/driver_reference.py --only gcode --files move.gcode --whole move.gcode
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TESTS = HERE.parent
ROOT = TESTS.parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from conftest import circle_arc, make_config, subpaths_of  # noqa: E402
from shared_data import shared_gcode_dir  # noqa: E402
from test_e2e_shared_gcode import placed_config, prefix  # noqa: E402

from cdpr_slice2traj import pipeline  # noqa: E402
from cdpr_slice2traj.mtts.planner import plan_subpaths  # noqa: E402

DIGESTS = HERE / "data" / "driver_digests.json"
QUANTUM_S = 0.001
RATE_HZ = 1000.0
LAVAL = {"speed_mps": 2.0, "accel_mps2": 4.0, "tangential_jerk_mps3": 50.0,
         "tension_min_npkg": 2.0, "tension_max_npkg": 8.0}
TOP, BOTTOM = (0.0, -1.2, 4.5), (0.0, -1.2, 5.5)
GCODE = ("cura_slicer.gcode", "screw.gcode", "puzzle_all.gcode", "benchy arcs.gcode",
         "vase_slic3r-1.3.gcode", "move.gcode")
WHOLE = GCODE
# a check tolerance below zero: the planner's check finds excesses, the repair loop
# lowers the envelope (Plan.repaired > 0) and the safety net replaces a subpath
REPAIR_CHECK = -0.005
LONG_PATH_M = 12.0


def helix(r=0.15, pitch=0.05, turns=1.5, centre=(0.0, -0.9, 4.8), chord=0.001):
    n = int(np.ceil(2 * np.pi * r * turns / chord))
    th = np.linspace(0.0, 2 * np.pi * turns, n + 1)
    c = np.asarray(centre, float)
    return np.c_[c[0] + r * np.cos(th), c[1] + r * np.sin(th), c[2] + pitch * th / (2 * np.pi)]


def short_paths() -> dict:
    """name -> (points (N, 3), keep every vertex exactly)."""
    paper = np.loadtxt(ROOT / "samples" / "paper_path.csv", delimiter=",", skiprows=1)
    return {
        "paper_path": (paper, False),
        "circle_near_edge": (circle_arc(np.array([0.0, -0.9, 5.0]), 0.2, 300.0), True),
        "vertical": ([TOP, BOTTOM], False),
        "line": ([(-0.3, 0.0, 5.0), (0.3, 0.0, 5.0)], False),
        "L_corner": ([(0.0, 0.0, 4.5), (0.1, 0.0, 4.5), (0.1, 0.1, 4.6)], False),
        "helix": (helix(), True),
    }


def law_digest(plans) -> str:
    """Of every subpath's time law in turn, whatever chunks the plans cut them into."""
    h = hashlib.sha256()
    for p in plans:
        off = np.asarray(p.prof_off, np.int64)
        for j, d in enumerate(np.asarray(p.duration_s, float)):
            a, b = off[j], off[j + 1]
            h.update(np.array([b - a], np.int64).tobytes() + np.float64(d).tobytes())
            for law in (p.prof_t, p.prof_s, p.prof_v):
                h.update(np.ascontiguousarray(law[a:b]).tobytes())
    return h.hexdigest()


def plan_path(name: str, *, keep_stages: bool = False, check: float = 0.005,
              repair_rounds: int = 3):
    pts, exact = short_paths()[name]
    cfg = make_config(LAVAL)
    return plan_subpaths(subpaths_of(pts, cfg, exact=exact), cfg, keep_stages=keep_stages,
                         quantum_s=QUANTUM_S, check=check, repair_rounds=repair_rounds)


def plan_repair(*, keep_stages: bool = False):
    """The paper path under a check that finds excesses: (plan)."""
    return plan_path("paper_path", keep_stages=keep_stages, check=REPAIR_CHECK)


def plan_long_path(*, keep_stages: bool = False):
    """The plans of the long path's first LONG_PATH_M."""
    from cdpr_slice2traj.config import load_config
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_plan
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    cfg = load_config(ROOT / "configs" / "laval-3dof.yaml")
    pts = bench_plan.prefix(bench_plan.long_path(LONG_PATH_M), LONG_PATH_M)
    return pipeline.plan_toolpaths(pipeline.toolpaths_from_points(pts), cfg,
                                   keep_stages=keep_stages).plans


def plan_paper_csv(*, keep_stages: bool = False):
    from cdpr_slice2traj.config import load_config
    cfg = load_config(ROOT / "configs" / "laval-3dof.yaml")
    return pipeline.plan_file(str(ROOT / "samples" / "paper_path.csv"), cfg, rate_hz=RATE_HZ,
                              jobs=1, keep_stages=keep_stages).plans


def plan_gcode(name: str, whole: bool, *, keep_stages: bool = False):
    """The plans of a shared print (its e2e prefix, or the whole file)."""
    path = shared_gcode_dir() / name
    data = path.read_bytes() if whole else prefix(path)[0]
    with tempfile.TemporaryDirectory() as tmp:
        _, cfg, _ = placed_config(data, name, Path(tmp))
    return pipeline.plan_file(name, cfg, rate_hz=RATE_HZ, jobs=1, data=data,
                              keep_stages=keep_stages).plans


def _entry(plans, wall_s):
    return {"sha256": law_digest(plans), "chunks": len(plans),
            "subpaths": int(sum(len(p.duration_s) for p in plans)),
            "repaired": int(sum(p.repaired for p in plans)),
            "fallbacks": int(sum(p.fallbacks for p in plans)),
            "plan_wall_s": round(wall_s, 1)}


def _timed(fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", default=["paths", "long_path", "paper_csv", "gcode"])
    ap.add_argument("--files", nargs="*", default=list(GCODE))
    ap.add_argument("--whole", nargs="*", default=list(WHOLE))
    args = ap.parse_args(argv)
    out = json.loads(DIGESTS.read_text()) if DIGESTS.exists() else {}
    if "paths" in args.only:
        out["paths"] = {}
        for name in short_paths():
            out["paths"][name] = _entry([plan_path(name)], 0.0)
        out["paths"]["repair"] = _entry([plan_repair()], 0.0)
    if "long_path" in args.only:
        out["long_path"] = _entry(*_timed(plan_long_path))
    if "paper_csv" in args.only:
        out["paper_csv"] = _entry(*_timed(plan_paper_csv))
    if "gcode" in args.only:
        g = out.setdefault("gcode", {})
        for name in args.files:
            for whole in (False, True):
                if whole and name not in args.whole:
                    continue
                e = _entry(*_timed(plan_gcode, name, whole))
                g.setdefault(name, {})["whole" if whole else "prefix"] = e
                print(name, "whole" if whole else "prefix", e, flush=True)
                DIGESTS.parent.mkdir(exist_ok=True)
                DIGESTS.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    DIGESTS.parent.mkdir(exist_ok=True)
    DIGESTS.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
