"""Where a print's planning time goes: per stage and per subpath outcome (issue 14).

    python benchmarks/profile_subpaths.py FILE -c placed.yaml [--lines N] [--json out.json]

Runs the front end and PATHSPLIT as ``cdpr-plan`` does, then plans the streamed chunks
(20,000 points each) stage by stage: the whole-chunk stages of planner.plan_subpaths
(geometry, bounds, VCON, ACON) timed as they are, and every subpath through a Python
copy of driver._plan_one whose steps call the same compiled kernels (shape's AREST,
JCON, secondary technique; the planner's check and its repairs; the safety net's jerk
reading, slowing near the excess, stretch, reshapes and S-curves), each timed. Per subpath it records its cost,
print time, length and outcome, and prints the time per stage, per outcome class (and
whether JCON left windows on the first law), the share of the costliest 1 % / 10 % of
subpaths, the first laws whose samples read above the jerk limit (how far, and whether the
time law alone reads so: a kink JCON's windows left, not the path's curvature in the
reading's stencil), and the subpaths whose first law comes to rest between its ends (a
sweep that stalled). Each kernel call from Python costs a few
microseconds of argument unboxing more than in the compiled loop; the durations match
the driver's (with --reference the sum is printed beside plan_subpaths' own). Time spent
in numba's compiles (an empty or stale cache) is left out of every figure and printed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numba.core.event as numba_event
import numpy as np

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.mtts import driver, safety_net as sn, shape as sh
from cdpr_slice2traj.mtts.acon import acon
from cdpr_slice2traj.mtts.bounds import build_bounds
from cdpr_slice2traj.mtts.geometry import fit_geometry
from cdpr_slice2traj.mtts.jcon import JCON_TOL, _jcon, secondary
from cdpr_slice2traj.mtts.kernel_args import Steps, Task, geom_of, physics_of, rows_of
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.mtts.sampled_jerk import SAMPLED_JERK_TOL
from cdpr_slice2traj.mtts.secondary import _unbeatable_secondary, _use_secondary
from cdpr_slice2traj.mtts.verify import CHECK_TOL, planning_bounds
from cdpr_slice2traj.mtts.vcon import vcon
from cdpr_slice2traj.pipeline import toolpaths_from_gcode



class CompileClock(numba_event.Listener):
    """CPU seconds spent in numba's compiles (the outermost of nested ones; a cache load
    is no compile): taken off every figure, so that the call that compiles a kernel (the
    first of its stage, in whichever subpath meets it first) counts only its run."""

    def __init__(self):
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0

    def on_start(self, event):
        if self._depth == 0:
            self._t0 = time.process_time()
        self._depth += 1

    def on_end(self, event):
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.process_time() - self._t0


COMPILES = CompileClock()
numba_event.register("numba:compile", COMPILES)


def clock():
    """CPU seconds of this process, less those spent compiling."""
    return time.process_time() - COMPILES.seconds


class Timer:
    """CPU seconds and calls per stage name, for the whole run and the current subpath."""

    def __init__(self):
        self.total = defaultdict(float)
        self.calls = defaultdict(int)
        self.sub = defaultdict(float)

    def run(self, name, fn, *args):
        t0 = clock()
        out = fn(*args)
        dt = clock() - t0
        self.total[name] += dt
        self.calls[name] += 1
        self.sub[name] += dt
        return out


def shape(tm, ctx, rows, s_all, task, jmax, steps, info):
    """shape.shape, step by step (record off): (s, v, t, left, what the law is)."""
    a, b = task.a, task.b
    ss, sv, st, ok = tm.run(f"{ctx}.unbeatable", _unbeatable_secondary, rows, s_all, a, b,
                            task.env, jmax, steps.dt)
    if ok:
        info[f"{ctx}_unbeatable"] = info.get(f"{ctx}_unbeatable", 0) + 1
        return ss, sv, st, 0, sh.SCURVE
    fs, fv = tm.run(f"{ctx}.arest", sh.arest, rows, s_all, a, b, task.ceiling, steps.dt, jmax)
    js, jv, left = tm.run(f"{ctx}.jcon", _jcon, fs, fv, steps.dt, jmax, steps.jcon_tol,
                          (rows.A, rows.B, rows.C, rows.Q, rows.R, s_all, a, b))
    info[f"{ctx}_jcon_left"] = info.get(f"{ctx}_jcon_left", 0) + int(left)
    L = s_all[b - 1] - s_all[a]
    rs, rv, rt, left2, scurve = tm.run(f"{ctx}.use_secondary", _use_secondary, rows, task, L,
                                       jmax, steps.dt, js, jv, left)
    if scurve:
        info[f"{ctx}_secondary"] = info.get(f"{ctx}_secondary", 0) + 1
    kind = sh.SWEEPS if not scurve else (sh.SCURVE_FOR_WINDOWS if left > 0 else sh.SCURVE)
    return rs, rv, rt, int(left2), kind


def best_reshape(tm, rows, geom, phys, steps, task, dur, best, info):
    """safety_net._best_reshape, step by step."""
    settled = False
    for q, f in enumerate(sn.RESHAPE_JERK):
        if q > 0 and dur > sn.RESHAPE_ALL_UP_TO_S:
            break
        better = False
        if tm.run("net.quickest", sn._quickest, rows, geom, steps, task,
                  phys.jerk * f) >= best[3]:
            info["reshapes_skipped"] = info.get("reshapes_skipped", 0) + 1
        else:
            info["reshapes"] = info.get("reshapes", 0) + 1
            rs, rv, rt, _, kind = shape(tm, "net", rows, geom.s, task, phys.jerk * f, steps,
                                        info)
            T = rt[-1]
            if np.isfinite(T) and T > 0.0 and sn.to_quantum(rv, rt, steps.quantum)[2] < best[3]:
                rv2, rt2, d2, ok, _ = tm.run("net.check", sn._reading, geom, phys, steps, task,
                                             (rs, rv, rt))
                if ok:
                    best = (rs, rv2, rt2, d2)
                    info["reshape_ok_f"] = f
                    better = True
                    settled = settled or kind == sh.SWEEPS
        if settled and not better:
            break
    return best


def safety(tm, rows, geom, phys, steps, task, law, dur, reading, kind, left, info):
    """safety_net.safety_net, step by step: (duration, still over, fell back)."""
    limit = phys.jerk * (1.0 + SAMPLED_JERK_TOL)
    a, b = task.a, task.b
    over, worst, span = reading
    if over < 0:
        over, worst, span = tm.run("net.first_reading", sn.jerk_reading, geom, a, b, law,
                                   steps.quantum, limit)
    if over == 0 and kind != sh.SCURVE_FOR_WINDOWS:
        return dur, 0, False
    info["net_entered"] = 1
    if over > 0:
        # not the planner's work: its CPU is taken off the subpath's
        t0 = clock()
        info["first_worst"] = worst / phys.jerk
        info["first_law_alone_over"] = law_alone_reading(law, steps.quantum, limit)[0]
        info["diagnosis_cpu"] = clock() - t0
    if over == 0:
        info["net_windows"] = 1     # re-plans that might beat the S-curve for the windows
        best_d = best_reshape(tm, rows, geom, phys, steps, task, dur, (None, None, None, dur),
                              info)[3]
        return best_d, 0, best_d < dur
    cap = (1.0 + sn.STRETCH_TAKEN_UP_TO) * dur
    if left == 0 and kind != sh.SCURVE_FOR_WINDOWS:
        wd = tm.run("net.warp", sn._warp, geom, phys, steps, task, law, worst, span, cap)[3]
        if wd < math.inf:
            info["warp_ok"] = 1
            return wd, 0, True
    _, _, sd = tm.run("net.stretch", sn._stretched, geom, phys, steps, task, law, worst)
    best = sd
    if left > 0 and kind != sh.SCURVE_FOR_WINDOWS:
        wd = tm.run("net.warp", sn._warp, geom, phys, steps, task, law, worst, span, sd)[3]
        if wd < sd:
            info["warp_best"] = 1
            best = wd
    if sd <= cap and kind != sh.SCURVE_FOR_WINDOWS:
        info["warp_ok" if best < sd else "stretch_ok"] = 1
        return best, 0, True
    _, _, _, best_d = best_reshape(tm, rows, geom, phys, steps, task, dur,
                                   (None, None, None, best), info)
    L = geom.s[b - 1] - geom.s[a]
    for f in sn.FALLBACK_JERK:
        ss, sv, st = tm.run("net.scurve", secondary, rows.A, rows.B, rows.C, rows.Q, rows.R,
                            a, b, L, task.env, phys.jerk * f)
        if len(ss) < 2:
            break
        sv2, st2, d2 = sn.to_quantum(sv, st, steps.quantum)
        if d2 >= best_d:
            break
        info["scurves_read"] = info.get("scurves_read", 0) + 1
        if tm.run("net.scurve_reading", sn.jerk_reading, geom, a, b, (ss, sv2, st2),
                  steps.quantum, limit)[0] == 0:
            best_d = d2
            info["scurve_ok"] = 1
            break
    if best_d < math.inf:
        return best_d, 0, True
    return dur, over, False


def law_alone_reading(law, quantum, limit):
    """(samples over ``limit``, worst reading) of the net's own jerk reading
    (safety_net.jerk_reading) of the time law (s, v, t) on a straight line of its length:
    where the net's reading on the path is above the limit and this is not, the path's
    curvature in the stencil makes the excess; where this is too, the time law itself has
    it (a kink JCON's windows left)."""
    line = geom_of(fit_geometry(np.array([[0.0, 0.0, 0.0], [law[0][-1], 0.0, 0.0]]),
                                np.array([0, 2])))
    return sn.jerk_reading(line, 0, 2, law, quantum, limit)


def plan_one(tm, rows, geom, phys, steps, task, info):
    """driver._plan_one, step by step: (duration, JCON windows left where the samples read
    within the jerk limit, samples above it, fell back)."""
    js, jv, jt, left, kind = shape(tm, "shape", rows, geom.s, task, phys.jerk, steps, info)
    # a first law that comes to rest between its ends (a sweep that stalled)
    info["rests_inside"] = bool(np.any(jv[1:-1] <= 1e-9))
    over = -1
    worst = 0.0
    span = (math.inf, -math.inf)
    own_env = False
    for _ in range(steps.repair_rounds):
        T = jt[-1]
        if not np.isfinite(T) or T <= 0.0:
            break
        _, _, _, bad_s, over, worst, span = tm.run("check", sn.checked, geom, phys, steps,
                                                   task.a, task.b, js, jv, jt)
        if len(bad_s) == 0:
            break
        over = -1
        if not own_env:
            task = Task(task.a, task.b, task.env.copy(), task.ceiling)
            own_env = True
        task = tm.run("repair.acon", driver._repaired, rows, geom.s, task, js, jv, bad_s)
        js, jv, jt, left, kind = shape(tm, "repair", rows, geom.s, task, phys.jerk, steps,
                                       info)
        info["repairs"] = info.get("repairs", 0) + 1
    T = jt[-1]
    if not np.isfinite(T) or T <= 0.0:
        return -1.0, left, False
    sv, st, dur = sn.to_quantum(jv, jt, steps.quantum)
    dur, over, fell = safety(tm, rows, geom, phys, steps, task, (js, sv, st), dur,
                             (over, worst, span), kind, left, info)
    info["jcon_left_final"] = 0 if fell else left
    return dur, (0 if fell or over > 0 else left), over, fell


def plan_chunk(tm, sub, cfg, quantum, records, jcon_tol=JCON_TOL):
    dt = cfg.planner.time_step_s
    geom = tm.run("chunk.geometry", fit_geometry, sub.points_m, sub.offsets)
    bounds = tm.run("chunk.bounds", lambda: planning_bounds(build_bounds(geom, sub.speed_cap_mps,
                                                                         cfg)))
    x_env, _ = tm.run("chunk.vcon", vcon, bounds, sub.offsets)
    x_acon, _ = tm.run("chunk.acon", acon, bounds, x_env, geom.s_m, sub.offsets, None)
    steps = Steps(float(dt), float(quantum), float(jcon_tol), 3)
    rows, g, phys = rows_of(bounds), geom_of(geom), physics_of(cfg, CHECK_TOL)
    off = np.asarray(sub.offsets, np.int64)
    for j in range(sub.n):
        a, b = int(off[j]), int(off[j + 1])
        tm.sub.clear()
        t0 = clock()
        task = Task(a, b, x_env, sh.lifted(x_acon[a:b], x_env[a:b]))
        info = {}
        dur, left, over, fell = plan_one(tm, rows, g, phys, steps, task, info)
        cpu = clock() - t0 - info.get("diagnosis_cpu", 0.0)
        records.append({"cpu": cpu, "dur": float(dur), "len": float(g.s[b - 1] - g.s[a]),
                        "pts": b - a, "left": int(left), "over": int(over), "fell": bool(fell), **info,
                        "stages": dict(tm.sub)})


def outcome(r):
    """A subpath's class: how its planning ended."""
    if r.get("shape_unbeatable"):
        base = "unbeatable S-curve"
    elif r.get("shape_secondary"):
        base = "sweeps -> secondary S-curve"
    else:
        base = "sweeps + JCON"
    if r.get("net_entered"):
        if r.get("shape_jcon_left"):
            base += ", windows left"
        if r.get("warp_ok"):
            base += " | net: slowed near the excess"
        elif r.get("stretch_ok"):
            base += " | net: stretched"
        elif r.get("scurve_ok"):
            base += " | net: S-curve fallback"
        elif "reshape_ok_f" in r:
            base += " | net: reshape fallback"
        elif r.get("net_windows"):
            base += " | net: no re-plan beat it"
        elif r["fell"] and r.get("warp_best"):
            base += " | net: slowed near the excess, after the re-plans"
        elif r["fell"]:
            base += " | net: stretched, after the re-plans"
        else:
            base += " | net: unresolved"
    elif r.get("jcon_left_final"):
        base += " | JCON windows left, samples within"
    if r.get("repairs"):
        base += " | repaired"
    return base


def first_laws_over(recs):
    """The first laws whose output samples read above the jerk limit: how far, and whether
    the time law alone reads so (law_alone_reading), split by JCON's windows left."""
    over = [r for r in recs if "first_worst" in r]
    print(f"\nfirst laws reading above the jerk limit: {len(over)}, their CPU "
          f"{sum(r['cpu'] for r in over):.2f} s")
    for name, rs in (("JCON left windows", [r for r in over if r.get("shape_jcon_left")]),
                     ("JCON left none", [r for r in over if not r.get("shape_jcon_left")])):
        if not rs:
            continue
        w = np.array([r["first_worst"] for r in rs])
        alone = sum(1 for r in rs if r["first_law_alone_over"] > 0)
        q = np.percentile(w, [10, 50, 90])
        print(f"  {name:<18} {len(rs):>6} laws, CPU {sum(r['cpu'] for r in rs):>6.2f} s; "
              f"worst / limit 10/50/90 %: {q[0]:.3f} {q[1]:.3f} {q[2]:.3f}; "
              f"the time law alone reads over on {alone}")


def report(tm, recs, chunk_cpu, total_cpu, ref_dur):
    cpu = np.array([r["cpu"] for r in recs])
    dur = np.array([r["dur"] for r in recs])
    print(f"\nsubpaths {len(recs)}, print time {dur.sum():.1f} s (plan_subpaths: {ref_dur:.1f} s, if --reference), "
          f"CPU {total_cpu:.2f} s = {total_cpu * 1e3 / dur.sum():.3f} ms/s "
          f"(whole-chunk stages {chunk_cpu:.2f} s, per subpath {cpu.sum():.2f} s; "
          f"{COMPILES.seconds:.2f} s of numba compiles not counted)")
    print(f"\n{'stage':<24} {'CPU s':>8} {'share':>6} {'calls':>8}")
    for name in sorted(tm.total, key=tm.total.get, reverse=True):
        print(f"{name:<24} {tm.total[name]:>8.2f} {tm.total[name] / total_cpu:>6.1%} "
              f"{tm.calls[name]:>8}")
    groups = defaultdict(list)
    for r in recs:
        groups[outcome(r)].append(r)
    print(f"\n{'outcome':<58} {'n':>6} {'CPU s':>7} {'share':>6} {'print s':>8} {'ms/s':>7}")
    for name, rs in sorted(groups.items(), key=lambda kv: -sum(r["cpu"] for r in kv[1])):
        c = sum(r["cpu"] for r in rs)
        d = sum(r["dur"] for r in rs)
        print(f"{name:<58} {len(rs):>6} {c:>7.2f} {c / total_cpu:>6.1%} {d:>8.1f} "
              f"{c * 1e3 / max(d, 1e-9):>7.2f}")
    order = np.argsort(-cpu)
    for frac in (0.001, 0.01, 0.1):
        n = max(1, int(round(frac * len(recs))))
        top = order[:n]
        print(f"costliest {frac:.1%} ({n} subpaths): {cpu[top].sum():.2f} s CPU = "
              f"{cpu[top].sum() / cpu.sum():.1%}, print {dur[top].sum():.1f} s = "
              f"{dur[top].sum() / dur.sum():.1%}")
    print("\ncost vs print time (per subpath duration bin):")
    edges = [0, 0.05, 0.2, 1, 5, 20, 1e9]
    for lo, hi in zip(edges, edges[1:]):
        m = (dur >= lo) & (dur < hi)
        if m.any():
            print(f"  {lo:>5g}..{hi:<5g} s: {m.sum():>6} subpaths, CPU {cpu[m].sum():>7.2f} s, "
                  f"print {dur[m].sum():>8.1f} s, {cpu[m].sum() * 1e3 / dur[m].sum():>6.2f} ms/s, "
                  f"CPU per subpath {cpu[m].mean() * 1e3:.2f} ms")
    first_laws_over(recs)
    rest = [r for r in recs if r.get("rests_inside")]
    print(f"\nfirst laws at rest between their ends: {len(rest)} subpaths, CPU "
          f"{sum(r['cpu'] for r in rest):.2f} s, print {sum(r['dur'] for r in rest):.1f} s, "
          f"{sum(1 for r in rest if r.get('net_entered'))} of them in the safety net")
    print("\ncostliest 10 subpaths:")
    for i in order[:10]:
        r = recs[i]
        st = sorted(r["stages"].items(), key=lambda kv: -kv[1])[:4]
        print(f"  #{i}: {r['cpu']:.3f} s, {r['dur']:.2f} s print, {r['len'] * 1e3:.1f} mm, "
              f"{r['pts']} pts, {outcome(r)}; " + ", ".join(f"{k} {v:.3f}" for k, v in st))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gcode")
    ap.add_argument("-c", "--config", required=True)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--lines", type=int, default=0, help="only the first N lines (0: all)")
    ap.add_argument("--reference", action="store_true",
                    help="also run plan_subpaths on each chunk (untimed) to compare durations")
    ap.add_argument("--jcon-tol", type=float, default=JCON_TOL,
                    help="JCON's relative jerk slack (what-if; the planner's is JCON_TOL)")
    ap.add_argument("--json", default=None, help="write the per-subpath records here")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    data = Path(args.gcode).read_bytes()
    if args.lines:
        data = b"\n".join(data.split(b"\n")[:args.lines])
    tp, _ = toolpaths_from_gcode(data, cfg, args.gcode)
    quantum = pipeline.output_quantum_s(cfg, args.rate)
    tm = Timer()
    recs, ref_dur = [], 0.0
    # the CLI's chunks, in its order: PATHSPLIT on a group of paths when a chunk needs it
    chunks = pipeline._work(tp, cfg, tp.points_after_resampling(cfg.planner.segment_length_m),
                            pipeline._STREAM_CHUNK_POINTS, quantum, False, pipeline._Tally())
    while (work := tm.run("pathsplit", next, chunks, None)) is not None:
        part = work[0]
        plan_chunk(tm, part, cfg, quantum, recs, args.jcon_tol)
        if args.reference:
            ref_dur += float(plan_subpaths(part, cfg, quantum_s=quantum).duration_s.sum())
    chunk_cpu = sum(v for k, v in tm.total.items() if k.startswith("chunk.") or k == "pathsplit")
    # the reference plan_subpaths calls are not part of the profile
    total = chunk_cpu + sum(r["cpu"] for r in recs)
    report(tm, recs, chunk_cpu, total, ref_dur)
    if args.json:
        Path(args.json).write_text(json.dumps(recs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
