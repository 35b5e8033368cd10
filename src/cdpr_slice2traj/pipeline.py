"""The whole job, stage by stage, in one place.

    input ──front end──▶ Toolpaths ──PATHSPLIT──▶ Subpaths ──MTTS (parallel chunks)──▶ Plans
          ──assemble + time-law sampling at k / rate──▶ SampleBlocks ──write──▶ CSV | MCAP

Everything here is a plain library call; the CLI is a thin layer over ``plan_job`` and
``iter_samples``.
"""
from __future__ import annotations

import array
import collections
import ctypes
import dataclasses
import functools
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
from .frontend.encoding import InputLines, read_input
from .frontend.pathcsv import read_path_rows
from .mtts.pathsplit import Subpaths, pathsplit
from .mtts.planner import Plan, plan_subpaths
from .types import FEATURE_NAMES, SampleBlock, Toolpaths


class _Tally:
    """What the summary needs of the plans, added up as each chunk's plan goes by (a
    streamed job's plans are dropped once written)."""

    def __init__(self):
        # per subpath, added up with fsum when read: the same totals whatever the chunking
        self.durations_s = array.array("d")
        self.lengths_m = [array.array("d") for _ in FEATURE_NAMES]
        self.unresolved = 0
        self.windows_left = 0
        self.active: dict[str, float] = {}
        self.cpu_s = 0.0        # CPU time of PATHSPLIT and of planning each chunk (any process)
        self.subpaths = 0
        self.paths_done = 0     # paths whose subpaths are all planned

    def add(self, plan: Plan) -> None:
        sub = plan.sub
        self.durations_s.frombytes(np.asarray(plan.duration_s, np.float64).tobytes())
        lengths = sub.lengths_m()
        for k, out in enumerate(self.lengths_m):
            out.frombytes(lengths[sub.kind == k].tobytes())
        self.unresolved += int(plan.unresolved_jerk)
        self.windows_left += int(plan.jcon_windows_left)
        self.cpu_s += plan.cpu_s
        active = active_limits(plan) if plan.bounds is not None else plan.active
        for k, v in active.items():
            self.active[k] = self.active.get(k, 0.0) + v
        self.subpaths += int(sub.n)
        if sub.n:
            self.paths_done = int(sub.path_index[-1]) + 1


@dataclass
class Job:
    """A planned job: what the writers and the summary need."""

    name: str
    cfg: Config
    toolpaths: Toolpaths        # or, streamed, frontend.pieces.StreamedToolpaths
    plans: list
    rate_hz: float
    tally: _Tally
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
        dw = self.toolpaths.dwells.duration_s
        return (math.fsum(self.tally.durations_s)
                + float(np.ceil(dw * self.rate_hz - 1e-9).sum() / self.rate_hz))

    @property
    def unresolved_jerk(self) -> int:
        """Output samples still reading above the tangential-jerk limit (Plan.unresolved_jerk)."""
        return self.tally.unresolved

    @property
    def jcon_windows_left(self) -> int:
        """JCON windows left where the samples read within the limit (Plan.jcon_windows_left)."""
        return self.tally.windows_left

    @property
    def subpaths(self) -> Subpaths:
        """Every subpath of the job, in order; only of a job planned whole (a streamed
        job's subpaths are dropped chunk by chunk as they are written)."""
        if self.streaming:
            raise ValueError("a streamed job keeps no subpaths")
        return Subpaths.joined([p.sub for p in self.plans])


class _LazyPlans:
    """The chunks of a job, split and planned by ``fn`` when iterated (once), in order, in
    a process pool for jobs > 1. Streamed, each plan is dropped by the consumer after
    sampling, so memory stays flat whatever the print's length; a job planned whole keeps
    the list. The tally records the plans as they go by."""

    def __init__(self, work, jobs, fn, report, n_paths, tally):
        self.work, self.jobs, self.fn = work, jobs, fn
        self.report, self.n_paths, self.tally = report, n_paths, tally
        self.wait_s = 0.0

    def __iter__(self):
        self.wait_s = 0.0       # time spent waiting for plans (planning not hidden by writing)
        plans = _run_chunks(self.work, self.jobs, self.fn)
        while True:
            t0 = time.perf_counter()
            plan = next(plans, None)
            self.wait_s += time.perf_counter() - t0
            if plan is None:
                self.report(self.n_paths, self.n_paths, self.tally.subpaths)
                return
            self.tally.add(plan)
            self.report(self.tally.paths_done, self.n_paths, self.tally.subpaths)
            yield plan


# chunks a pool plans ahead of the one its consumer takes, per worker: the workers stay
# busy, and where writing is slower than planning the planned chunks waiting for it stay
# few (a pool's imap plans them all, and a long print's would pile up in memory)
CHUNKS_AHEAD_PER_WORKER = 2


def _run_chunks(work, jobs, fn):
    """fn over the chunks (an iterable, taken as needed), in order: in a pool of ``jobs``
    worker processes when there is more than one of each (at most
    CHUNKS_AHEAD_PER_WORKER per worker submitted beyond the one taken last), else in
    this process; the heap trimmed before each (_trim_heap)."""
    work = iter(work)
    first = list(itertools.islice(work, max(jobs, 1)))     # no more workers than chunks
    n = len(first)
    if jobs > 1 and n > 1:
        import multiprocessing as mp
        _warm_up(first[0], fn)
        todo = _taken(first, work)
        with mp.get_context("fork").Pool(n, initializer=_worker_init) as pool:
            pending = collections.deque(pool.apply_async(fn, (args,)) for args in
                                        itertools.islice(todo, n * CHUNKS_AHEAD_PER_WORKER))
            while pending:
                _trim_heap()
                plan = pending.popleft().get()
                nxt = next(todo, None)
                if nxt is not None:
                    pending.append(pool.apply_async(fn, (nxt,)))
                yield plan
    else:
        for args in _taken(first, work):
            _trim_heap()
            yield fn(args)


# the heap's free bytes above which the parent gives them back before it takes a plan:
# below it the pages stay for the next blocks' arrays. Each page given back costs a page
# fault when it is used again, about 2.5 us here: trimming at every plan cost the 14 h
# print 2.1 M faults (5.3 s of system time), and its peak was only 3 MiB lower
TRIM_AT_FREE_BYTES = 64 << 20


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                 "uordblks", "fordblks", "keepcost")]


@functools.cache
def _malloc_calls():
    """glibc's (malloc_trim, mallinfo2), or None for either where the C library has
    none (another C library; mallinfo2 is glibc 2.33 and later)."""
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return None, None
    trim = getattr(libc, "malloc_trim", None)
    info = getattr(libc, "mallinfo2", None)
    if info is not None:
        info.restype = _Mallinfo2
    return trim, info


def _heap_free_bytes() -> int | None:
    """Bytes the heap holds free (glibc's mallinfo2, every arena), or None (unknown)."""
    info = _malloc_calls()[1]
    return None if info is None else int(info().fordblks)


def _trim_heap():
    """Give the heap's free pages back to the system before the next plan is taken, once
    they add up to TRIM_AT_FREE_BYTES (or always, where the heap's free bytes are not
    known): a plan is read whole and then unpickled (two copies, in fresh pages; a long
    subpath's is tens of MiB), and would otherwise come on top of what the chunks before
    it left free; and the plans' arrays (made here too, in one process), freed as they are
    written, leave the heap's free pages scattered, which over a long print add up."""
    trim = _malloc_calls()[0]
    if trim is None:
        return
    free = _heap_free_bytes()
    if free is None or free >= TRIM_AT_FREE_BYTES:
        trim(0)


def _taken(items: list, rest):
    """The items, then rest; each item is removed from ``items`` as it is taken, so that
    nothing here keeps a chunk (a view of its whole PATHSPLIT group) once it is planned."""
    items.reverse()
    while items:
        yield items.pop()
    yield from rest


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


# Bounds on the size of one run, checked from the front end's output before anything of
# that size is made (the figures: about 100 bytes a point or sample)
MAX_PATH_POINTS = 1 << 24         # path points after PATHSPLIT's resampling, in all
MAX_DWELL_SAMPLES = 1 << 24       # samples of one dwell (a typo's year of waiting, refused)
_GROUP_POINTS = 50_000            # path points PATHSPLIT makes at a time, about
_CHUNK_POINTS = 200_000           # path points per planned chunk
_STREAM_CHUNK_POINTS = 20_000     # the same, streamed
_STREAM_POOL_CHUNK_POINTS = 10_000   # the same, streamed through workers (their plans wait here)


def check_size(tp: Toolpaths, cfg: Config, rate_hz: float, name: str, points_per_path: np.ndarray,
               rows: bool = False) -> None:
    """Refuse a job whose resampled path (``points_per_path``: Toolpaths.points_after_resampling)
    or whose dwells would not fit the bounds above; ``rows``: the input is a path file (its
    locations are rows, not G-code lines)."""
    seg = cfg.planner.segment_length_m
    for p0, p1, n_vertices in tp.piece_sizes():
        est = float(points_per_path[p0:p1].sum())
        length = (est - n_vertices) * seg
        if not est <= MAX_PATH_POINTS:
            raise InputError(f"the path is {length:.4g} m long: about {est:.3g} points at "
                             f"planner.segment_length_m = {seg:g} m, more than the limit of "
                             f"{MAX_PATH_POINTS} held at once; plan the print in parts or "
                             "raise planner.segment_length_m", file=name)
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


def _ranges(sizes: np.ndarray, target: float):
    """Consecutive ranges [i0, i1) of the items, each of at least one item and else of
    items whose ``sizes`` add up to at most ``target``."""
    ends = np.cumsum(sizes)
    i0 = 0
    while i0 < len(sizes):
        start = ends[i0 - 1] if i0 else 0
        i1 = max(i0 + 1, int(np.searchsorted(ends, start + target, side="right")))
        yield i0, min(i1, len(sizes))
        i0 = i1


def _work(tp: Toolpaths, cfg: Config, points_per_path: np.ndarray, target_points: int,
          quantum_s: float, keep: bool, tally: _Tally):
    """The chunks to plan, (subpaths, cfg, quantum, keep) each, made as they are taken:
    PATHSPLIT splits a group of paths of a piece of ``tp`` at a time (``points_per_path``:
    their estimated sizes), so only that group's subpaths are held however long the print
    (paths are split independently of each other). Its CPU time goes to the tally's."""
    beta, seg = math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m
    for path0, piece in tp.pieces():
        for p0, p1 in _ranges(points_per_path[path0:path0 + piece.n_paths], _GROUP_POINTS):
            t0 = time.process_time()
            sub = pathsplit(piece.take(p0, p1), beta, seg)
            sub = dataclasses.replace(sub, path_index=sub.path_index + path0 + p0)
            tally.cpu_s += time.process_time() - t0
            for a, b in _ranges(np.diff(sub.offsets), target_points):
                yield sub.take(a, b), cfg, quantum_s, keep


def output_quantum_s(cfg: Config, rate_hz: float) -> float:
    """What every subpath's duration is rounded up to: the output period, or the smallest
    whole number of them that is at least the planner's step (each subpath then starts on
    a sample)."""
    quantum = 1.0 / rate_hz
    if cfg.planner.time_step_s > quantum:
        quantum = math.ceil(cfg.planner.time_step_s * rate_hz - 1e-9) / rate_hz
    return quantum


def plan_toolpaths(tp: Toolpaths, cfg: Config, *, rate_hz: float | None = None, jobs: int = 1,
                   keep_stages: bool = False, name: str = "<path>", progress=None,
                   stream: bool = False) -> Job:
    """PATHSPLIT and MTTS for every subpath of ``tp``; ``jobs`` worker processes.

    ``progress(done, total, n_subpaths)``, if given, is called before planning, after
    each planned chunk and at the end (``done`` of ``total`` paths planned, in order;
    ``n_subpaths`` planned so far). With ``stream`` the chunks are split and planned only
    as :func:`iter_samples` consumes them (once), and the job's duration and summary are
    complete after that."""
    rate = float(rate_hz or cfg.output.rate_hz)
    check_rate_hz(rate, "the output rate")
    points_per_path = tp.points_after_resampling(cfg.planner.segment_length_m)
    check_size(tp, cfg, rate, name, points_per_path)
    t0 = time.perf_counter()
    quantum = output_quantum_s(cfg, rate)
    # chunks of at most 200,000 points, and about 16 per worker: a chunk's cost follows
    # its print time, not its points, so many small chunks keep the workers evenly busy
    # (the output does not depend on the chunking: subpaths are independent)
    target = (_CHUNK_POINTS if jobs <= 1 else
              min(_CHUNK_POINTS, max(2_000, int(points_per_path.sum()) // (16 * jobs) + 1)))
    if stream:
        # a streamed chunk's plan is what is held in memory (its samples are made a
        # window at a time): keep it small; with workers up to CHUNKS_AHEAD_PER_WORKER
        # plans each wait in this process for the writer, so smaller still (in one
        # process the smaller chunks would cost more planning overhead than they save)
        target = min(target, _STREAM_CHUNK_POINTS if jobs <= 1 else _STREAM_POOL_CHUNK_POINTS)
    n_paths, tally = int(tp.n_paths), _Tally()
    work = _work(tp, cfg, points_per_path, target, quantum, keep_stages, tally)
    report = progress or (lambda done, total, n: None)
    report(0, n_paths, 0)
    # without the stages a chunk's bounds (the largest arrays) are not needed after
    # planning: measured and dropped where the chunk was planned
    plans = _LazyPlans(work, jobs, _plan_chunk if keep_stages else _plan_chunk_light, report,
                       n_paths, tally)
    job = Job(name, cfg, tp, plans if stream else list(plans), rate, tally,
              warnings=tuple(tp.warnings))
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
    near = _rows_near(bd, u, x, rel)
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


def _rows_near(bd, u: np.ndarray, x: np.ndarray, rel: float) -> np.ndarray:
    """(M, m) bool: where the profile (u, x (M,)) is within ``rel`` of each linear row's
    limit; a block of points at a time, as whole-array temporaries would be (M, m) floats
    each (a one-subpath spiral vase has 10^5-10^6 points)."""
    from .mtts.bounds import BLOCK_POINTS
    near = np.empty(bd.C.shape, bool)
    with np.errstate(invalid="ignore"):         # an unlimited row (C = inf) is never near
        for lo in range(0, len(near), BLOCK_POINTS):
            hi = lo + BLOCK_POINTS
            c = bd.C[lo:hi]
            lhs = bd.A[lo:hi] * u[lo:hi, None] + bd.B[lo:hi] * x[lo:hi, None]
            near[lo:hi] = (lhs >= c - rel * np.abs(c) - 1e-9) & np.isfinite(c)
    return near


def _profile_on_grid(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """x = v^2 and u = s'' (M,) of each subpath's final time law at its grid points."""
    from .mtts.timelaw import law_on_grid
    return law_on_grid(plan.prof_t, plan.prof_s, plan.prof_v, np.asarray(plan.prof_off, np.int64),
                       plan.geom.s_m, np.asarray(plan.sub.offsets, np.int64))


def summary(job: Job) -> dict:
    """The figures the CLI prints and ``--report`` writes."""
    tally, t = job.tally, job.totals
    by_feature = {name: math.fsum(tally.lengths_m[k]) for k, name in enumerate(FEATURE_NAMES)}
    return {
        "input": job.name, "duration_s": job.duration_s,
        "path_length_m": math.fsum(itertools.chain(*tally.lengths_m)),
        "path_length_by_feature_m": by_feature, "paths": int(job.toolpaths.n_paths),
        "subpaths": tally.subpaths, "dwell_s": t.dwell_s, "events": int(len(job.toolpaths.events.text)),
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
        "active_limits_m": {k: round(v, 6) for k, v in sorted(tally.active.items(),
                                                              key=lambda kv: -kv[1])},
        # samples the safety net left above the jerk limit; windows JCON left where the
        # samples read within it all the same (not an excess)
        "jerk_excess_samples": job.unresolved_jerk,
        "jcon_windows_left": job.jcon_windows_left,
        "warnings": len(job.warnings), "warning_lines": list(job.warnings[:20]),
        # streamed, planning overlaps writing: plan_time_s is the wall time it was not
        # hidden; plan_cpu_s the CPU time of PATHSPLIT and of planning the chunks (any process)
        "plan_time_s": job.plan_time_s + (job.plans.wait_s if job.streaming else 0.0),
        "plan_cpu_s": tally.cpu_s,
        "front_end_time_s": job.front_time_s,
        "version": __version__,
    }


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def toolpaths_from_gcode(source: bytes | InputLines, cfg: Config, name: str,
                         stream: bool = False):
    """The G-code front end: the bed in the workspace (a config error if not), parse,
    segment into paths, smooth fill, check the workspace, a piece of the file at a time.

    Returns the toolpaths (robot frame, SI; with ``stream`` a StreamedToolpaths, which
    gives them a piece at a time) and a few figures for the summary (and the input's
    sha256).
    """
    from .frontend.gcode import no_motion_text, parse_gcode
    from .frontend.pieces import GcodePieces, StreamedToolpaths, all_exact, joined_toolpaths
    from .frontend.workspace import check_toolpaths_workspace
    from .frontend.bed_check import check_bed_workspace

    check_bed_workspace(cfg)
    source = source if isinstance(source, InputLines) else InputLines(source, "G-code")
    if stream:
        tp = front = StreamedToolpaths(source, cfg, name, cfg.planner.segment_length_m)
    else:
        front = GcodePieces(source, cfg, name)
        tp = all_exact(dataclasses.replace(joined_toolpaths(front), warnings=front.warnings()))
    if tp.n_paths == 0:
        moves = parse_gcode(source.read(), name, home_mm=cfg.gcode.home_mm,
                            arc_segment_mm=cfg.planner.segment_length_m * 1000.0)
        raise InputError(no_motion_text(moves), file=name)
    if not stream:
        check_toolpaths_workspace(tp, cfg, name)
    return tp, {"gcode_lines": int(front.n_lines), "events": int(len(tp.events.text)),
                "input_sha256": front.sha256}


def plan_file(path: str, cfg: Config, *, rate_hz: float | None = None, jobs: int = 1,
              keep_stages: bool = False, data: bytes | InputLines | None = None, progress=None,
              stream: bool = False) -> Job:
    """Plan a G-code file or an xyz path CSV (by suffix; ``data`` = bytes already read, or
    for G-code an InputLines, standard input's).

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
        # a G-code file is read a block of lines at a time (once per pass over it)
        tp, info = toolpaths_from_gcode(InputLines(path, "G-code") if data is None else data,
                                        cfg, str(path), stream)
        sha = info.pop("input_sha256")
    front = time.perf_counter() - t0
    job = plan_toolpaths(tp, cfg, rate_hz=rate_hz, jobs=jobs, keep_stages=keep_stages, name=str(path),
                         progress=progress, stream=stream)
    job.front_time_s = front
    job.input_sha256 = sha
    job.info = info
    return job
