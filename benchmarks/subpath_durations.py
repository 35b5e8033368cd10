"""Every subpath's planned duration on the shared prints, to compare two trees (issue 14:
no figure may be bought with output, and the planner's outcome on one subpath can move
by seconds where a change moves AREST at round-off: totals alone hide that).

    python benchmarks/subpath_durations.py --save new/             # this checkout
    PYTHONPATH=<other tree>/src python benchmarks/subpath_durations.py --save base/
    python benchmarks/subpath_durations.py --compare base/ new/

Each print is placed as the e2e test places it (tests/test_e2e_shared_gcode.placed_config)
and planned as ``cdpr-plan`` streams it (the chunks of pipeline._work), one chunk at a time
with planner.plan_subpaths at the CLI's quantum for --rate (pipeline.output_quantum_s).
--save writes one .npy of durations (s, per subpath in order) per print and prints the
totals; --compare prints, per print, the change in print time, how many subpaths changed,
the sums slower and faster, and the subpaths that moved most.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from shared_prints import gcode_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_e2e_shared_gcode import placed_config  # noqa: E402

from cdpr_slice2traj import pipeline  # noqa: E402
from cdpr_slice2traj.errors import InputError  # noqa: E402
from cdpr_slice2traj.mtts.planner import plan_subpaths  # noqa: E402


def _stem(path: Path) -> str:
    return path.stem.replace(" ", "_")


def plan_print(src: Path, rate_hz: float, work: Path):
    """(durations (S,), planning CPU s, samples over the jerk limit, JCON windows left,
    fallbacks), or None where the file has no motion."""
    work.mkdir(parents=True, exist_ok=True)
    _, cfg, _ = placed_config(src.read_bytes(), src.name, work)
    try:
        tp, _ = pipeline.toolpaths_from_gcode(src.read_bytes(), cfg, src.name)
    except InputError:
        return None
    quantum = pipeline.output_quantum_s(cfg, rate_hz)
    out, cpu, over, left, fell = [], 0.0, 0, 0, 0
    chunks = pipeline._work(tp, cfg, tp.points_after_resampling(cfg.planner.segment_length_m),
                            pipeline._STREAM_CHUNK_POINTS, quantum, False, pipeline._Tally())
    for work_item in chunks:
        t0 = time.process_time()
        plan = plan_subpaths(work_item[0], cfg, quantum_s=quantum)
        cpu += time.process_time() - t0
        out.append(plan.duration_s)
        over += plan.unresolved_jerk
        left += plan.jcon_windows_left
        fell += plan.fallbacks
    return np.concatenate(out), cpu, over, left, fell


def save(outdir: Path, rate_hz: float) -> None:
    outdir.mkdir(parents=True, exist_ok=True)
    print(f"{'print':<24} {'subpaths':>9} {'print s':>11} {'CPU s':>7} {'j over':>6} "
          f"{'windows':>7} {'fallbacks':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for src in sorted(gcode_dir().glob("*.gcode")):
            res = plan_print(src, rate_hz, Path(tmp) / _stem(src))
            if res is None:
                print(f"{src.name:<24} no motion: skipped")
                continue
            d, cpu, over, left, fell = res
            np.save(outdir / f"{_stem(src)}.npy", d)
            print(f"{src.name:<24} {len(d):>9,} {d.sum():>11.3f} {cpu:>7.2f} {over:>6} "
                  f"{left:>7} {fell:>9}")


def compare(base: Path, new: Path, top: int) -> int:
    for f in sorted(base.glob("*.npy")):
        other = new / f.name
        if not other.exists():
            print(f"{f.stem}: only in {base}")
            continue
        a, b = np.load(f), np.load(other)
        if len(a) != len(b):
            print(f"{f.stem}: {len(a)} subpaths against {len(b)}: not the same split")
            continue
        d = b - a
        moved = np.flatnonzero(d)
        print(f"{f.stem}: {a.sum():.3f} -> {b.sum():.3f} s ({(b.sum() / a.sum() - 1) * 100:+.4f} %), "
              f"{len(moved)} of {len(a)} subpaths changed: slower by {d[d > 0].sum():.3f} s in all, "
              f"faster by {float(-d[d < 0].sum()) or 0.0:.3f} s")
        order = moved[np.argsort(d[moved])]
        for name, idx in (("slower", order[::-1][:top]), ("faster", order[:top])):
            shown = [f"#{i} {a[i]:.3f}->{b[i]:.3f}" for i in idx if (d[i] > 0) == (name == "slower")]
            if shown:
                print(f"  most {name}: " + ", ".join(shown))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", type=Path, help="plan every shared print; durations to this folder")
    ap.add_argument("--compare", type=Path, nargs=2, metavar=("BASE", "NEW"))
    ap.add_argument("--rate", type=float, default=1000.0, help="output rate (Hz): durations in whole samples of it")
    ap.add_argument("--top", type=int, default=5, help="subpaths shown per direction")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare, args.top)
    if args.save:
        save(args.save, args.rate)
        return 0
    ap.error("give --save DIR or --compare BASE NEW")
    return 2


if __name__ == "__main__":
    sys.exit(main())
