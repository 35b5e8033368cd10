"""The whole job, stage by stage, in one place.

    input ──front end──▶ Toolpaths ──PATHSPLIT──▶ Subpaths ──MTTS (parallel chunks)──▶ Plans
          ──assemble + time-law sampling at k / rate──▶ SampleBlocks ──write──▶ CSV | MCAP

Everything here is a plain library call; the CLI is a thin layer over ``plan_job`` and
``iter_samples``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from . import __version__
from .output.assemble import Totals, cable_tension, motor_radius_m, samples as _samples
from .config import Config
from .errors import InputError
from .mtts.pathsplit import Subpaths, pathsplit
from .mtts.planner import Plan, plan_subpaths
from .types import FEATURE_NAMES, SampleBlock, Toolpaths


@dataclass
class Job:
    """A planned job: what the writers and the summary need."""

    name: str
    cfg: Config
    toolpaths: Toolpaths
    subpaths: Subpaths
    plans: list
    rate_hz: float
    input_sha256: str = ""
    plan_time_s: float = 0.0
    front_time_s: float = 0.0
    totals: Totals = field(default_factory=Totals)
    warnings: tuple = ()
    info: dict = field(default_factory=dict)

    @property
    def streaming(self) -> bool:
        """Plans made chunk by chunk as the samples are written (figures complete after)."""
        return isinstance(self.plans, _LazyPlans)

    @property
    def duration_s(self) -> float:
        # fsum: the same total whatever the chunking (-j N)
        durations = (self.plans.durations if self.streaming
                     else [float(d) for p in self.plans for d in p.duration_s])
        dw = self.toolpaths.dwells.duration_s
        return math.fsum(durations) + float(np.ceil(dw * self.rate_hz - 1e-9).sum() / self.rate_hz)

    @property
    def unresolved_jerk(self) -> int:
        if self.streaming:
            return self.plans.unresolved
        return int(sum(p.unresolved_jerk for p in self.plans))


class _LazyPlans:
    """The chunks of a job, planned when iterated (once), in order, in a process pool for
    jobs > 1; each plan is dropped by the consumer after sampling, so memory stays flat
    whatever the print's length. Records what the summary needs as chunks go by."""

    def __init__(self, work, jobs, report, n_subpaths):
        self.work, self.jobs, self.report, self.n_subpaths = work, jobs, report, n_subpaths
        self.durations: list[float] = []
        self.unresolved = 0
        self.active: dict[str, float] = {}
        self.wait_s = 0.0
        self.cpu_s = 0.0        # planning CPU time, summed over the chunks (any process)

    def _record(self, plan):
        self.durations.extend(float(d) for d in plan.duration_s)
        self.unresolved += int(plan.unresolved_jerk)
        self.cpu_s += plan.cpu_s
        for k, v in plan.active.items():
            self.active[k] = self.active.get(k, 0.0) + v
        self.report(self._done + 1, len(self.work), self.n_subpaths)

    def __iter__(self):
        self._done = 0
        self.wait_s = 0.0       # time spent waiting for plans (planning not hidden by writing)
        plans = _run_chunks(self.work, self.jobs, _plan_chunk_light)
        while True:
            t0 = time.perf_counter()
            plan = next(plans, None)
            self.wait_s += time.perf_counter() - t0
            if plan is None:
                return
            self._record(plan)
            self._done += 1
            yield plan


def _run_chunks(work, jobs, fn):
    """fn over the chunks, in order: in a pool of ``jobs`` worker processes when there is
    more than one of each, else in this process."""
    if jobs > 1 and len(work) > 1:
        import multiprocessing as mp
        with mp.get_context("fork").Pool(min(jobs, len(work)), initializer=_worker_init) as pool:
            yield from pool.imap(fn, work)
    else:
        yield from map(fn, work)


def read_path_csv(path: str | Path) -> np.ndarray:
    """An xyz path file: header ``x,y,z``, one point per row in metres -> (N, 3)."""
    name = str(path)
    try:
        with open(path, "r") as fh:
            header = fh.readline()
            cols = [c.strip().lower() for c in header.strip().split(",")]
            if cols[:3] != ["x", "y", "z"]:
                raise InputError(f"header must start with x,y,z, got {header.strip()!r}", file=name, line=1)
            rows = []
            for n, text in enumerate(fh, start=2):
                if not text.strip() or text.lstrip().startswith("#"):
                    continue
                parts = text.strip().split(",")
                try:
                    vals = [float(v) for v in parts[:3]]
                except ValueError:
                    raise InputError("not a number", file=name, line=n, text=text) from None
                if len(parts) < 3:
                    raise InputError("needs 3 values x,y,z", file=name, line=n, text=text)
                if not all(math.isfinite(v) for v in vals):
                    raise InputError("NaN or infinite coordinate", file=name, line=n, text=text)
                rows.append(vals)
    except OSError as exc:
        raise InputError(f"cannot read path file: {exc.strerror}", file=name) from None
    pts = np.array(rows, float).reshape(-1, 3)
    distinct = np.concatenate([[True], np.any(np.diff(pts, axis=0) != 0, axis=1)]) if len(pts) else np.zeros(0, bool)
    if distinct.sum() < 2:
        raise InputError("a path needs at least two distinct points", file=name)
    return pts


def toolpaths_from_points(points_m: np.ndarray) -> Toolpaths:
    """One boundary path through the points (duplicates are dropped by PATHSPLIT)."""
    tp = Toolpaths.single(points_m)
    return tp


def _worker_init():
    # Ctrl-C is the parent's to handle (it stops the pool and removes its output); a
    # worker that took it too would print its own traceback, and the pool ends its
    # workers with SIGTERM, which must end them quietly (not the CLI's handler)
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()


def _die_with_parent():
    """A worker ends when the process that forked it does (Linux: PR_SET_PDEATHSIG), so
    none is left behind holding the pool's locks and the parent's pipes open, whatever
    way the parent ended (an interrupted CLI exits at once)."""
    import ctypes
    import signal
    import sys
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))      # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    import multiprocessing as mp
    parent = mp.parent_process()
    if parent is not None and os.getppid() != parent.pid:
        os._exit(1)             # the parent ended before the request took effect


def _plan_chunk(args):
    sub, cfg, quantum, keep = args
    t0 = time.process_time()
    plan = plan_subpaths(sub, cfg, keep_stages=keep, quantum_s=quantum)
    return dataclasses.replace(plan, cpu_s=time.process_time() - t0)


def _plan_chunk_light(args):
    """A chunk's plan with its active limits and planning CPU time measured and its bounds
    dropped (the largest arrays, not needed for sampling)."""
    t0 = time.process_time()
    plan = _plan_chunk(args)
    active = active_limits(plan)
    return dataclasses.replace(plan, bounds=None, active=active, cpu_s=time.process_time() - t0)


def _chunks(sub: Subpaths, target_points: int = 200_000):
    """Ranges of subpaths with about ``target_points`` points each."""
    ends = sub.offsets[1:]
    j0 = 0
    while j0 < sub.n:
        limit = sub.offsets[j0] + target_points
        j1 = max(j0 + 1, int(np.searchsorted(ends, limit, side="right")))
        yield j0, min(j1, sub.n)
        j0 = j1


def plan_toolpaths(tp: Toolpaths, cfg: Config, *, rate_hz: float | None = None, jobs: int = 1,
                   keep_stages: bool = False, name: str = "<path>", progress=None,
                   stream: bool = False) -> Job:
    """PATHSPLIT and MTTS for every subpath of ``tp``; ``jobs`` worker processes.

    ``progress(done, total, n_subpaths)``, if given, is called before planning and after
    each planned chunk (``done`` of ``total`` chunks, in order). With ``stream`` the
    chunks are planned only as :func:`iter_samples` consumes them (once), and the job's
    duration and summary are complete after that."""
    rate = float(rate_hz or cfg.output.rate_hz)
    t0 = time.perf_counter()
    sub = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
    quantum = 1.0 / rate
    if cfg.planner.time_step_s > quantum:
        quantum = math.ceil(cfg.planner.time_step_s * rate - 1e-9) / rate
    # chunks of at most 200,000 points, and about 16 per worker: a chunk's cost follows
    # its print time, not its points, so many small chunks keep the workers evenly busy
    # (the output does not depend on the chunking: subpaths are independent)
    target = 200_000 if jobs <= 1 else min(200_000, max(2_000, len(sub.points_m) // (16 * jobs) + 1))
    if stream:
        # a streamed chunk's profiles are what is held in memory: keep them small
        target = min(target, 20_000)
    work = [(sub.take(a, b), cfg, quantum, keep_stages) for a, b in _chunks(sub, target)]
    report = progress or (lambda done, total, n: None)
    report(0, len(work), int(sub.n))
    if stream:
        job = Job(name, cfg, tp, sub, _LazyPlans(work, jobs, report, int(sub.n)), rate,
                  warnings=tuple(tp.warnings))
        job.plan_time_s = time.perf_counter() - t0
        return job
    plans = []
    # without the stages a chunk's bounds (the largest arrays) are not needed after
    # planning: measured and dropped where the chunk was planned
    for plan in _run_chunks(work, jobs, _plan_chunk if keep_stages else _plan_chunk_light):
        plans.append(plan)
        report(len(plans), len(work), int(sub.n))
    job = Job(name, cfg, tp, sub, plans, rate, warnings=tuple(tp.warnings))
    job.plan_time_s = time.perf_counter() - t0
    return job


def iter_samples(job: Job, block_size: int = 65536) -> Iterator[SampleBlock]:
    """Controller-rate samples of the whole job, streamed in blocks."""
    cfg = job.cfg
    yield from _samples(iter(job.plans), job.toolpaths, job.rate_hz, cfg.anchors(), cfg.robot.mass_kg,
                        cfg.gravity_z_mps2, block_size=block_size, totals=job.totals,
                        motor=cfg.robot.motor, spool_radius_m=motor_radius_m(cfg),
                        tension=cable_tension(cfg))


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def metadata(job: Job) -> dict[str, str]:
    return {"tool": "cdpr-plan", "version": __version__, "input": job.name,
            "input_sha256": job.input_sha256, "rate_hz": repr(job.rate_hz),
            "units": "m, s, N; extruder mm", "frame": "robot frame, z down",
            "config_yaml": job.cfg.source}


def active_limits(plan: Plan, rel: float = 0.01) -> dict[str, float]:
    """Path length (m) over which each limit binds the final profile (within ``rel``)."""
    from .mtts.bounds import CAP_NAMES
    g, bd, sub = plan.geom, plan.bounds, plan.sub
    out: dict[str, float] = {}
    if sub.n == 0:
        return out
    x, u = _profile_on_grid(plan)
    seg = np.diff(g.s_m, append=g.s_m[-1:])
    seg[sub.offsets[1:] - 1] = 0.0              # the last point of each subpath
    capped = x >= (1 - rel) * bd.xcap
    for ci in np.unique(bd.cap_source[capped]):
        m = capped & (bd.cap_source == ci)
        out[CAP_NAMES[ci]] = out.get(CAP_NAMES[ci], 0.0) + float(seg[m].sum())
    lhs = bd.A * u[:, None] + bd.B * x[:, None]
    c = bd.C
    near = (lhs >= c - rel * np.abs(c) - 1e-9) & np.isfinite(c)
    for r, label in enumerate(bd.labels):
        if near[:, r].any():
            key = label.rsplit(" ", 1)[0] if label.startswith("cable") else label
            out[key] = out.get(key, 0.0) + float(seg[near[:, r]].sum())
    if np.isfinite(bd.R).any():
        q = bd.Q
        acc2 = q[:, 0] * u * u + q[:, 1] * u * x + q[:, 2] * x * x
        m = acc2 >= (1 - 2 * rel) * bd.R
        if m.any():
            out["acceleration"] = out.get("acceleration", 0.0) + float(seg[m].sum())
    return out


def _profile_on_grid(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """x = v^2 and u = s'' (M,) of each subpath's final time law at its grid points."""
    from .mtts.timelaw import law_on_grid
    return law_on_grid(plan.prof_t, plan.prof_s, plan.prof_v, np.asarray(plan.prof_off, np.int64),
                       plan.geom.s_m, np.asarray(plan.sub.offsets, np.int64))


def summary(job: Job) -> dict:
    """The figures the CLI prints and ``--report`` writes."""
    sub = job.subpaths
    lengths = sub.lengths_m()
    by_feature = {FEATURE_NAMES[k]: float(lengths[sub.kind == k].sum()) for k in range(3)}
    active: dict[str, float] = {}
    for k, v in (job.plans.active.items() if job.streaming else
                 ((k, v) for p in job.plans
                  for k, v in (active_limits(p) if p.bounds is not None else p.active).items())):
        active[k] = active.get(k, 0.0) + v
    t = job.totals
    return {
        "input": job.name, "duration_s": job.duration_s, "path_length_m": float(lengths.sum()),
        "path_length_by_feature_m": by_feature, "paths": int(job.toolpaths.n_paths),
        "subpaths": int(sub.n), "dwell_s": t.dwell_s, "events": int(len(job.toolpaths.events.text)),
        "samples": int(t.samples), "rate_hz": job.rate_hz,
        "peak_speed_mps": t.peak_speed_mps, "peak_speed_at": t.peak_speed_at,
        "peak_tension_n": t.peak_tension_n, "peak_tension_at": t.peak_tension_at,
        "min_tension_n": (t.min_tension_n if math.isfinite(t.min_tension_n) else None),
        "min_tension_at": t.min_tension_at,
        "smoothing_deviation_mm": job.toolpaths.smoothing_deviation_m * 1000.0,
        "active_limits_m": {k: round(v, 6) for k, v in sorted(active.items(), key=lambda kv: -kv[1])},
        "unresolved_jerk_windows": job.unresolved_jerk,
        "warnings": len(job.warnings), "warning_lines": list(job.warnings[:20]),
        # streamed, planning overlaps writing: plan_time_s is the wall time it was not
        # hidden; plan_cpu_s the CPU time of planning the chunks, in whatever process
        "plan_time_s": job.plan_time_s + (job.plans.wait_s if job.streaming else 0.0),
        "plan_cpu_s": (job.plans.cpu_s if job.streaming
                       else math.fsum(p.cpu_s for p in job.plans)),
        "front_end_time_s": job.front_time_s,
        "version": __version__,
    }


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def toolpaths_from_gcode(data: bytes, cfg: Config, name: str) -> tuple[Toolpaths, dict]:
    """The G-code front end: parse, segment into paths, smooth fill, check the workspace.

    Returns the toolpaths (robot frame, SI) and a few figures for the summary.
    """
    from .frontend.gcode import parse_gcode
    from .frontend.segment import segment
    from .smooth.fill import smooth_fill
    from .frontend.workspace import check_toolpaths_workspace

    moves = parse_gcode(data, name, home_mm=cfg.gcode.home_mm,
                        arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
    tp = segment(moves, cfg, name)
    tp = smooth_fill(tp, cfg)
    # every point the front end made is a kept vertex: G-code vertices, arc points and
    # smoothed fill points are all on the intended path; PATHSPLIT only subdivides
    tp = dataclasses.replace(tp, exact=np.ones(len(tp.exact), bool))
    if tp.n_paths == 0:
        raise InputError(_no_motion_text(moves), file=name)
    check_toolpaths_workspace(tp, cfg, name)
    return tp, {"gcode_lines": int(moves.n_lines), "events": int(len(moves.event_text))}


def _no_motion_text(moves) -> str:
    """Why a G-code file gives nothing to plan (a firmware macro, a config file ...)."""
    from .frontend.gcode import DWELL, E_ONLY

    kinds = np.asarray(moves.kind)
    what = [f"{moves.n_lines} lines", f"{len(moves.event_text)} commands kept as events"]
    if moves.event_text:
        what[-1] += f" (first: {moves.event_text[0].strip()[:40]!r} at line {int(moves.event_line[0])})"
    n_dw, n_e = int(np.count_nonzero(kinds == DWELL)), int(np.count_nonzero(kinds == E_ONLY))
    if n_dw or n_e:
        what.append(f"{n_dw} dwells and {n_e} extruder-only moves")
    return ("no motion to plan: no G0/G1/G2/G3/G28 in the file moves the end-effector ("
            + ", ".join(what) + ")")


def plan_file(path: str, cfg: Config, *, rate_hz: float | None = None, jobs: int = 1,
              keep_stages: bool = False, data: bytes | None = None, progress=None,
              stream: bool = False) -> Job:
    """Plan a G-code file or an xyz path CSV (by suffix; ``data`` = bytes already read).

    A G-code file in which nothing moves (a firmware macro, a config file) is an
    :class:`InputError` saying so. ``progress``: see :func:`plan_toolpaths`."""
    t0 = time.perf_counter()
    is_csv = str(path).lower().endswith(".csv")
    info = {}
    if is_csv:
        tp = toolpaths_from_points(read_path_csv(path))
        sha = file_sha256(path)
    else:
        if data is None:
            try:
                data = Path(path).read_bytes()
            except OSError as exc:
                raise InputError(f"cannot read G-code: {exc.strerror}", file=str(path)) from None
        tp, info = toolpaths_from_gcode(data, cfg, str(path))
        sha = hashlib.sha256(data).hexdigest()
    front = time.perf_counter() - t0
    job = plan_toolpaths(tp, cfg, rate_hz=rate_hz, jobs=jobs, keep_stages=keep_stages, name=str(path),
                         progress=progress, stream=stream)
    job.front_time_s = front
    job.input_sha256 = sha
    job.info = info
    return job
