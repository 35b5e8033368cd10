"""Whole shared prints at several controller rates, each planned and then checked.

    python benchmarks/bench_rates.py [--prints cura_slicer screw] [--rates 100 200 250 500 1000]

Each print is placed on the paper's robot as the e2e test places it
(``tests/test_e2e_shared_gcode.py::placed_config``), planned by the command line at each
rate (``cdpr-plan FILE -c placed.yaml -o out.csv --rate R --report run.json -q -j N``) and
its CSV read by ``cdpr-plan check --json``. Per print and rate it prints the planned
duration, the planning CPU, the check's verdict and its worst tangential jerk against what
it allows. The jerk stencil's stride is one sample below 750 Hz, and its span in time
(4 samples) differs from one rate to the next: each rate is a reading of its own.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from shared_prints import gcode_dir

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_e2e_shared_gcode import placed_config  # noqa: E402


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cdpr_slice2traj.cli", *args],
                          capture_output=True, text=True)


def run(src: Path, rate: float, cfg_path: Path, work: Path, jobs: int) -> dict:
    out, rep, chk = work / "out.csv", work / "run.json", work / "check.json"
    res = _cli(str(src), "-c", str(cfg_path), "-o", str(out), "--rate", repr(rate),
               "--report", str(rep), "-q", "-j", str(jobs), "--overwrite")
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1]}
    s = json.loads(rep.read_text())
    _cli("check", str(out), "-c", str(cfg_path), "--json", str(chk), "--overwrite")
    out.unlink()
    c = json.loads(chk.read_text())
    jt = next(q for q in c["quantities"] if q["key"] == "tangential_jerk")
    return {"duration_s": s["duration_s"], "plan_cpu_s": s["plan_cpu_s"], "ok": c["ok"],
            "failing": [q["key"] for q in c["quantities"] if not q["ok"]],
            "jerk_t": jt["worst"], "allowed": jt["allowed"], "over": jt["n_over"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prints", nargs="+", default=["cura_slicer", "screw"])
    ap.add_argument("--rates", type=float, nargs="+", default=[100, 200, 250, 500, 1000])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    print(f"{'print':<16} {'rate Hz':>8} {'duration s':>11} {'plan CPU s':>10}  check  "
          f"{'jerk_t':>7} {'allowed':>7} {'over':>5}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.prints:
            src = gcode_dir() / f"{name}.gcode"
            work = Path(tmp) / name
            work.mkdir()
            cfg_path, _, _ = placed_config(src.read_bytes(), src.name, work)
            for rate in args.rates:
                r = run(src, rate, cfg_path, work, args.jobs)
                if "error" in r:
                    print(f"{name:<16} {rate:>8g}  error: {r['error']}")
                    continue
                verdict = "OK" if r["ok"] else "FAIL " + ",".join(r["failing"])
                print(f"{name:<16} {rate:>8g} {r['duration_s']:>11.3f} {r['plan_cpu_s']:>10.2f}  "
                      f"{verdict:<5}  {r['jerk_t']:>7.2f} {r['allowed']:>7.2f} {r['over']:>5}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
