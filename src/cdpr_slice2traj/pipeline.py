"""The whole job, stage by stage, in one place.

    input ──front end──▶ Toolpaths ──PATHSPLIT──▶ Subpaths ──MTTS (parallel chunks)──▶ Plans
          ──assemble + time-law sampling at k / rate──▶ SampleBlocks ──write──▶ CSV | MCAP

Everything here is a plain library call; the CLI is a thin layer over ``plan_job`` and
``iter_samples``.
"""
from __future__ import annotations

import collections
import dataclasses
import hashlib
import itertools
import math
import os
import time
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from . import __version__
from .output.assemble import Totals, cable_tension, lines_of, samples as _samples
from .config import Config, check_rate_hz
from .errors import CdprError, InputError
from .frontend.encoding import read_input
from .frontend.pathcsv import read_path_rows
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
        """Output samples still reading above the tangential-jerk limit (Plan.unresolved_jerk)."""
        if self.streaming:
            return self.plans.unresolved
        return int(sum(p.unresolved_jerk for p in self.plans))

    @property
    def jcon_windows_left(self) -> int:
        """JCON windows left where the samples read within the limit (Plan.jcon_windows_left)."""
        if self.streaming:
            return self.plans.windows_left
        return int(sum(p.jcon_windows_left for p in self.plans))


class _LazyPlans:
    """The chunks of a job, planned when iterated (once), in order, in a process pool for
    jobs > 1; each plan is dropped by the consumer after sampling, so memory stays flat
    whatever the print's length. Records what the summary needs as chunks go by."""

    def __init__(self, work, jobs, report, n_subpaths):
        self.work, self.jobs, self.report, self.n_subpaths = work, jobs, report, n_subpaths
        self.durations: list[float] = []
        self.unresolved = 0
        self.windows_left = 0
        self.active: dict[str, float] = {}
        self.wait_s = 0.0
        self.cpu_s = 0.0        # planning CPU time, summed over the chunks (any process)

    def _record(self, plan):
        self.durations.extend(float(d) for d in plan.duration_s)
        self.unresolved += int(plan.unresolved_jerk)
        self.windows_left += int(plan.jcon_windows_left)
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


# chunks a pool plans ahead of the one its consumer takes, per worker: the workers stay
# busy, and where writing is slower than planning the planned chunks waiting for it stay
# few (a pool's imap plans them all, and a long print's would pile up in memory)
CHUNKS_AHEAD_PER_WORKER = 2


def _run_chunks(work, jobs, fn):
    """fn over the chunks, in order: in a pool of ``jobs`` worker processes when there is
    more than one of each (at most CHUNKS_AHEAD_PER_WORKER per worker submitted beyond
    the one taken last), else in this process."""
    if jobs > 1 and len(work) > 1:
        import multiprocessing as mp
        _warm_up(work[0], fn)
        n = min(jobs, len(work))
        with mp.get_context("fork").Pool(n, initializer=_worker_init) as pool:
            todo = iter(work)
            pending = collections.deque(pool.apply_async(fn, (args,)) for args in
                                        itertools.islice(todo, n * CHUNKS_AHEAD_PER_WORKER))
            while pending:
                plan = pending.popleft().get()
                nxt = next(todo, None)
                if nxt is not None:
                    pending.append(pool.apply_async(fn, (nxt,)))
                yield plan
    else:
        yield from map(fn, work)


def _warm_up(args, fn):
    """fn on the first subpath of a chunk, in this process: the workers fork with the
    planner's kernels compiled (first run) or loaded from the cache, not each doing it
    again. Its plan is not used; an error in it is the chunk's, which its worker reports."""
    sub, *rest = args
    try:
        fn((sub.take(0, 1), *rest))
    except CdprError:
        pass


def toolpaths_from_points(points_m: np.ndarray, rows: np.ndarray | None = None) -> Toolpaths:
    """One boundary path through the points (duplicates are dropped by PATHSPLIT); ``rows``
    (N,): where each point is in its file (1, 2, ... when not given)."""
    tp = Toolpaths.single(points_m)
    return tp if rows is None else dataclasses.replace(tp, line=np.asarray(rows, np.int64))


# Bounds on what one run holds in memory at once, checked from the front end's output
# before anything of that size is made (the figures: about 100 bytes a point or sample)
MAX_PATH_POINTS = 1 << 24         # path points after PATHSPLIT's resampling, all held
MAX_DWELL_SAMPLES = 1 << 24       # samples of one dwell (a typo's year of waiting, refused)
_CHUNK_POINTS = 200_000           # path points per planned chunk
_STREAM_CHUNK_POINTS = 20_000     # the same, streamed


def check_size(tp: Toolpaths, cfg: Config, rate_hz: float, name: str, rows: bool = False) -> None:
    """Refuse a job whose resampled path or whose dwells would not fit the bounds above;
    ``rows``: the input is a path file (its locations are rows, not G-code lines)."""
    pts = np.asarray(tp.points_m, float)
    seg = cfg.planner.segment_length_m
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 0.0
    est = len(pts) + length / seg
    if not est <= MAX_PATH_POINTS:
        raise InputError(f"the path is {length:.4g} m long: about {est:.3g} points at "
                         f"planner.segment_length_m = {seg:g} m, more than the limit of "
                         f"{MAX_PATH_POINTS} held at once; plan the print in parts or raise "
                         "planner.segment_length_m", file=name)
    dw = tp.dwells
    if len(dw.duration_s):
        n = np.asarray(dw.duration_s, float) * rate_hz
        w = int(np.argmax(n))
        if not n[w] <= MAX_DWELL_SAMPLES:
            where = {"row" if rows else "line": int(dw.line[w])}
            raise InputError(f"a dwell of {float(dw.duration_s[w]):.6g} s is {n[w]:.3g} samples at "
                             f"{rate_hz:g} Hz, more than the limit of {MAX_DWELL_SAMPLES} for one "
                             f"dwell ({MAX_DWELL_SAMPLES / rate_hz:.0f} s at this rate); split it "
                             "into shorter dwells", file=name, **where)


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
    check_rate_hz(rate, "the output rate")
    check_size(tp, cfg, rate, name)
    t0 = time.perf_counter()
    sub = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
    quantum = 1.0 / rate
    if cfg.planner.time_step_s > quantum:
        quantum = math.ceil(cfg.planner.time_step_s * rate - 1e-9) / rate
    # chunks of at most 200,000 points, and about 16 per worker: a chunk's cost follows
    # its print time, not its points, so many small chunks keep the workers evenly busy
    # (the output does not depend on the chunking: subpaths are independent)
    target = (_CHUNK_POINTS if jobs <= 1 else
              min(_CHUNK_POINTS, max(2_000, len(sub.points_m) // (16 * jobs) + 1)))
    if stream:
        # a streamed chunk's plan is what is held in memory (its samples are made a
        # window at a time): keep it small
        target = min(target, _STREAM_CHUNK_POINTS)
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
    yield from _samples(iter(job.plans), job.toolpaths, job.rate_hz,
                        cfg.anchors(), cfg.robot.mass_kg, cfg.gravity_z_mps2,
                        block_size=block_size, totals=job.totals, lines=lines_of(cfg),
                        tension=cable_tension(cfg))


def metadata(job: Job) -> dict[str, str]:
    rob = job.cfg.robot
    meta = {"tool": "cdpr-plan", "version": __version__, "input": job.name,
            "input_sha256": job.input_sha256, "rate_hz": repr(job.rate_hz),
            "units": "m, s, N; extruder mm",
            "frame": "robot frame, z " + ("down" if rob.frame == "z_down" else "up"),
            "config_yaml": job.cfg.source}
    if rob.line_stiffness_n is not None:
        meta["cable_length"] = "unstretched: geometric / (1 + tension / (U EA)), flex compensated"
    return meta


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
        # flex compensation (robot.line_stiffness_n): the largest stretch taken off a length
        "flex_correction_max_mm": (t.peak_flex_mm if job.cfg.robot.line_stiffness_n is not None
                                   else None),
        "flex_correction_at": t.peak_flex_at,
        "smoothing_deviation_mm": job.toolpaths.smoothing_deviation_m * 1000.0,
        "active_limits_m": {k: round(v, 6) for k, v in sorted(active.items(), key=lambda kv: -kv[1])},
        # samples the safety net left above the jerk limit; windows JCON left where the
        # samples read within it all the same (not an excess)
        "jerk_excess_samples": job.unresolved_jerk,
        "jcon_windows_left": job.jcon_windows_left,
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
    """The G-code front end: the bed in the workspace (a config error if not), parse,
    segment into paths, smooth fill, check the workspace.

    Returns the toolpaths (robot frame, SI) and a few figures for the summary.
    """
    from .frontend.gcode import no_motion_text, parse_gcode
    from .frontend.segment import segment
    from .smooth.fill import smooth_fill
    from .frontend.workspace import check_toolpaths_workspace
    from .frontend.bed_check import check_bed_workspace

    check_bed_workspace(cfg)
    moves = parse_gcode(data, name, home_mm=cfg.gcode.home_mm,
                        arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
    tp = segment(moves, cfg, name)
    tp = smooth_fill(tp, cfg)
    # every point the front end made is a kept vertex: G-code vertices, arc points and
    # smoothed fill points are all on the intended path; PATHSPLIT only subdivides
    tp = dataclasses.replace(tp, exact=np.ones(len(tp.exact), bool))
    if tp.n_paths == 0:
        raise InputError(no_motion_text(moves), file=name)
    check_toolpaths_workspace(tp, cfg, name)
    return tp, {"gcode_lines": int(moves.n_lines), "events": int(len(moves.event_text))}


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
        from .frontend.workspace import check_toolpaths_workspace
        if data is None:
            data, _ = read_input(path, "path file")
        tp = toolpaths_from_points(*read_path_rows(path, data))
        # on the points as given, before PATHSPLIT resamples them
        check_toolpaths_workspace(tp, cfg, str(path), rows=True)
        sha = hashlib.sha256(data).hexdigest()
    else:
        if data is None:
            data, _ = read_input(path, "G-code")
        tp, info = toolpaths_from_gcode(data, cfg, str(path))
        sha = hashlib.sha256(data).hexdigest()
    front = time.perf_counter() - t0
    job = plan_toolpaths(tp, cfg, rate_hz=rate_hz, jobs=jobs, keep_stages=keep_stages, name=str(path),
                         progress=progress, stream=stream)
    job.front_time_s = front
    job.input_sha256 = sha
    job.info = info
    return job
