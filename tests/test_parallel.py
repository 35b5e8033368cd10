"""Planning in worker processes (-j N) gives the same trajectory as planning in one.

The subpaths are independent once split; the pipeline splits the paths a group at a
time, cuts the subpaths into chunks of about 200,000 points and plans the chunks in a
process pool. Here groups and chunks are made small so that the real G-code excerpt spans
several, and every output sample is compared exactly.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config
from cdpr_slice2traj.mtts.pathsplit import Subpaths, pathsplit

ROOT = Path(__file__).resolve().parents[1]
GCODE = ROOT / "tests" / "data" / "cura_excerpt.gcode"
CONFIG = ROOT / "tests" / "data" / "golden-robot.yaml"


def _samples(job):
    blocks = list(pipeline.iter_samples(job))
    return (np.concatenate([b.t_s for b in blocks]), np.concatenate([b.length_m for b in blocks]),
            np.concatenate([b.e_mm for b in blocks]))


@pytest.fixture()
def small_chunks(monkeypatch):
    monkeypatch.setattr(pipeline, "_CHUNK_POINTS", 150)
    monkeypatch.setattr(pipeline, "_GROUP_POINTS", 300)


def test_paths_split_a_group_at_a_time_give_the_subpaths_of_the_whole(small_chunks):
    """PATHSPLIT on groups of paths, as the planner takes them, makes exactly the
    subpaths of PATHSPLIT on the whole print (path indices included)."""
    cfg = load_config(CONFIG)
    tp, _ = pipeline.toolpaths_from_gcode(GCODE.read_bytes(), cfg, str(GCODE))
    whole = pathsplit(tp, math.radians(cfg.planner.beta_max_deg), cfg.planner.segment_length_m)
    est = tp.points_after_resampling(cfg.planner.segment_length_m)
    chunks = [c[0] for c in pipeline._work(tp, cfg, est, 150, 1e-3, False, pipeline._Tally())]
    groups = list(pipeline._ranges(est, 300))
    assert len(chunks) > len(groups) > 2, (len(chunks), len(groups))
    got = Subpaths.joined(chunks)
    for f in dataclasses.fields(Subpaths):
        assert np.array_equal(getattr(got, f.name), getattr(whole, f.name)), f.name


def test_output_is_identical_for_every_job_count(small_chunks):
    cfg = load_config(CONFIG)
    jobs = [pipeline.plan_file(str(GCODE), cfg, jobs=n) for n in (1, 2, 3)]
    assert len(jobs[0].plans) >= 4, "the excerpt must span several chunks for this test"
    ref = _samples(jobs[0])
    for job in jobs[1:]:
        assert len(job.plans) == len(jobs[0].plans)
        got = _samples(job)
        for a, b in zip(ref, got):
            assert np.array_equal(a, b)
        assert job.duration_s == jobs[0].duration_s


class _Chunk:
    """A stand-in for a chunk's subpaths: its index, and the first-subpath part the pool's
    warm-up plans (index -1)."""

    def __init__(self, k):
        self.k = k

    def take(self, j0, j1):
        return _Chunk(-1)


def _mark(args):
    """A worker's "plan" of a chunk: a file saying it started."""
    chunk, folder = args
    if chunk.k >= 0:
        (Path(folder) / f"{chunk.k:03d}").touch()
    return chunk.k


def test_the_pool_plans_only_a_few_chunks_ahead_of_the_writer(tmp_path):
    """Where the consumer (the writer) is slower than the workers, the chunks planned and
    not yet taken stay at most CHUNKS_AHEAD_PER_WORKER per worker: a long print's plans
    do not pile up in memory while the writer catches up."""
    import time
    jobs, n = 2, 16
    ahead = jobs * pipeline.CHUNKS_AHEAD_PER_WORKER
    work = [(_Chunk(k), str(tmp_path)) for k in range(n)]
    got, started = [], []
    for k in pipeline._run_chunks(work, jobs, _mark):
        time.sleep(0.05)            # the workers would run on here if nothing held them
        got.append(k)
        started.append(len(list(tmp_path.iterdir())))
    assert got == list(range(n))
    assert all(s <= k + 1 + ahead for k, s in enumerate(started)), started
    assert max(started) == n


def test_the_pool_has_no_more_workers_than_chunks(tmp_path):
    """-j 4 on a print of two chunks starts two worker processes, not four."""
    import multiprocessing as mp
    work = [(_Chunk(k), str(tmp_path)) for k in range(2)]
    workers = []
    for _ in pipeline._run_chunks(work, 4, _mark):
        workers.append(len(mp.active_children()))
    assert workers and max(workers) == 2, workers


def test_a_chunk_is_let_go_once_it_is_planned(tmp_path):
    """Neither the pool nor the serial loop keeps a chunk's arguments once its plan is
    taken (a chunk can be a whole spiral vase's points): the weak reference to each is dead
    by the time the plan of the chunk after it comes back (the pool's task handler may
    hold the last one it sent). No gc.collect: reference counting alone frees it, as it
    must, since a chunk held in a cycle would wait for a collection."""
    import weakref
    n = 8
    for jobs in (1, 2):
        refs = []

        def chunk(k):
            c = _Chunk(k)
            refs.append(weakref.ref(c))
            return c

        work = ((chunk(k), str(tmp_path)) for k in range(n))
        for k in pipeline._run_chunks(work, jobs, _mark):
            if k >= 1:
                assert refs[k - 1]() is None, (jobs, k)


def _slow_mark(args):
    import time
    time.sleep(0.05)
    return _mark(args)


def test_the_parent_gives_its_free_heap_back_before_each_plan(tmp_path, monkeypatch):
    """Before it takes each worker's plan, the parent may trim its heap (glibc's
    malloc_trim, found wherever glibc is the C library), so a large plan it then receives
    does not come on top of what the chunks before it left free."""
    import platform
    if platform.libc_ver()[0] == "glibc":
        assert pipeline._malloc_calls()[0] is not None
    calls = []
    monkeypatch.setattr(pipeline, "_trim_heap", lambda: calls.append(1))
    work = [(_Chunk(k), str(tmp_path)) for k in range(6)]
    assert list(pipeline._run_chunks(work, 2, _slow_mark)) == list(range(6))
    assert len(calls) == 6


def test_the_heap_is_trimmed_only_once_enough_of_it_is_free(monkeypatch):
    """A trim gives back every free page, and each one costs a page fault when the next
    arrays use it again: the parent trims only once TRIM_AT_FREE_BYTES are free (always
    where the free bytes are not known)."""
    import platform
    if platform.libc_ver()[0] == "glibc" and tuple(
            int(x) for x in platform.libc_ver()[1].split(".")[:2]) >= (2, 33):
        assert pipeline._heap_free_bytes() >= 0
    trims = []
    monkeypatch.setattr(pipeline, "_malloc_calls", lambda: (trims.append, None))
    for free in (0, pipeline.TRIM_AT_FREE_BYTES - 1, pipeline.TRIM_AT_FREE_BYTES, None):
        monkeypatch.setattr(pipeline, "_heap_free_bytes", lambda free=free: free)
        pipeline._trim_heap()
    assert trims == [0, 0]



def _written(job):
    """Every column, path and event marker of a job's samples, and its summary (timings
    aside)."""
    blocks = list(pipeline.iter_samples(job))
    cols = {f: np.concatenate([getattr(b, f) for b in blocks])
            for f in ("index", "position_m", "length_m", "e_mm", "feature", "gcode_line",
                      "speed_mps", "tension_n")}
    paths = [(m.path_id, m.start_index, m.kind, m.points_m.tobytes())
             for b in blocks for m in b.paths]
    events = [tuple(m) for b in blocks for m in b.events]
    summ = {k: v for k, v in pipeline.summary(job).items() if not k.endswith("_time_s")
            and k != "plan_cpu_s"}
    return cols, paths, events, summ


@pytest.mark.parametrize("keep", [True, False], ids=["kept", "made-again"])
@pytest.mark.parametrize("jobs", [1, 2])
def test_a_job_streamed_in_pieces_writes_what_the_whole_job_writes(small_chunks, monkeypatch,
                                                                  keep, jobs):
    """The G-code parsed 400 bytes at a time and planned a piece at a time, the pieces
    kept from the first pass or made again in the second: the samples, markers and summary
    of the job planned whole; the pieces are let go as their paths are written."""
    from cdpr_slice2traj.frontend import pieces

    cfg = load_config(CONFIG)
    ref = _written(pipeline.plan_file(str(GCODE), cfg, jobs=1))
    monkeypatch.setattr(pieces, "BLOCK_BYTES", 400)
    monkeypatch.setattr(pieces, "KEEP_PIECES_BYTES", 1 << 30 if keep else 0)
    job = pipeline.plan_file(str(GCODE), cfg, jobs=jobs, stream=True)
    assert len(job.toolpaths.piece_sizes()) > 5
    assert (job.toolpaths._kept is not None) == keep
    got = _written(job)
    for name, col in ref[0].items():
        assert np.array_equal(col, got[0][name]), name
    assert got[1:] == ref[1:]
    # held at the end: the last path's piece and the one after it (the file's last lines)
    assert len(job.toolpaths._held) <= 2


def test_a_streamed_job_outside_the_workspace_late_says_what_the_whole_one_says(monkeypatch):
    """A point outside the workspace in the last piece: the whole print's message (every
    failing line, the translation that fits all of it), before anything is planned."""
    from cdpr_slice2traj.errors import WorkspaceError
    from cdpr_slice2traj.frontend import pieces

    cfg = load_config(CONFIG)
    data = GCODE.read_bytes() + b"G1 X1500 Y1500 E100000\n"
    with pytest.raises(WorkspaceError) as whole:
        pipeline.plan_file("far.gcode", cfg, data=data)
    monkeypatch.setattr(pieces, "BLOCK_BYTES", 400)
    with pytest.raises(WorkspaceError) as streamed:
        pipeline.plan_file("far.gcode", cfg, data=data, stream=True)
    assert str(streamed.value) == str(whole.value) and streamed.value.line == whole.value.line
