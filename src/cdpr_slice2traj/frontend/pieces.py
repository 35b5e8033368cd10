"""The G-code front end a piece at a time.

The G-code is parsed a block of whole lines at a time (:class:`.gcode.BlockParser`). Its
records are cut where a path starts or after a break (:func:`.segment.piece_starts`), and
each piece is segmented and its fill smoothed on its own, with the record before it as
its start. Joined, the pieces are the toolpaths of the whole file, path for path
(tests/frontend/test_segment.py, tests/smooth/test_smooth.py); the warnings are counted
over the pieces and told once, at the end.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
from typing import Iterator

import numpy as np

from ..config import Config
from ..errors import GcodeError, WorkspaceError
from ..smooth.fill import smooth_fill, unsmoothed_warning
from ..types import Dwells, Events, FrontTally, Toolpaths
from .encoding import InputLines, text_encoding_problem
from .gcode import BlockParser, Moves, has_tag_lines
from .segment import piece_starts, segment, tag_warnings

BLOCK_BYTES = 1 << 22       # G-code parsed at a time: whole lines, about this many bytes


class GcodePieces:
    """The toolpaths of a G-code file, piece by piece (iterate once, in order): each a
    :class:`Toolpaths` of whole paths whose dwells and events count the paths of the piece
    (``path0``: the paths before it). Once iterated, ``n_lines``, ``warnings()`` and the
    events and dwells seen are those of the whole file."""

    def __init__(self, source: bytes | InputLines, cfg: Config, name: str,
                 block_bytes: int | None = None):
        self.source = source if isinstance(source, InputLines) else InputLines(source, "G-code")
        self.cfg, self.name = cfg, name
        self.block_bytes = block_bytes or BLOCK_BYTES
        self.parser = BlockParser(name, cfg.gcode.home_mm, cfg.planner.segment_length_m * 1000.0,
                                  5.0, self._scan())
        self.tally = FrontTally()
        self.n_lines = 0
        self.n_paths = 0

    def _scan(self) -> bool:
        """A first read of the file: its text encoding checked (a GcodeError), its sha256
        taken; whether it has comment-only tag lines (how its moves are tagged)."""
        offset = lines = 0
        tags = False
        sha = hashlib.sha256()
        for block in self.source.blocks(self.block_bytes):
            problem = text_encoding_problem(block, offset, lines)
            if problem is not None:
                raise GcodeError(problem[0], file=self.name, line=problem[1])
            tags = tags or has_tag_lines(block, offset == 0)
            sha.update(block)
            offset += len(block)
            lines += block.count(b"\n")
        self.sha256 = sha.hexdigest()
        return tags

    def __iter__(self) -> Iterator[tuple[int, Toolpaths]]:
        """(path0, piece) in file order."""
        pending = None
        start = np.zeros(3), 0.0        # the record before the pending ones (pos mm, e mm)
        for block in self.source.blocks(self.block_bytes):
            known = self.parser.start_known()
            mv = self.parser.parse(block)
            if pending is not None and not known and self.parser.start_known():
                pending.pos_mm[:] = mv.start_mm     # before the first motion: at its start
                start = mv.start_mm.copy(), 0.0
            pending = mv if pending is None else _joined(pending, mv)
            if pending is mv:
                start = mv.start_mm.copy(), 0.0
            if not self.parser.start_known():
                continue
            cuts = piece_starts(dataclasses.replace(pending, start_mm=start[0],
                                                    start_e_mm=start[1]), self.cfg)
            cut = int(cuts[-1]) if len(cuts) else 0
            if cut <= 0:
                continue
            head, pending = _split(pending, cut)
            yield self._piece(head, start)
            start = head.pos_mm[-1].copy(), float(head.e_mm[-1])
        if pending is None:
            return
        self.parser.finish(pending)
        if not self.parser.start_known():
            start = pending.start_mm.copy(), 0.0
        self.n_lines = self.parser.lines
        yield self._piece(pending, start)

    def _piece(self, mv: Moves, start) -> tuple[int, Toolpaths]:
        tp = segment(dataclasses.replace(mv, start_mm=start[0], start_e_mm=start[1]), self.cfg,
                     self.name, self.tally)
        tp = smooth_fill(tp, self.cfg, self.tally)
        path0 = self.n_paths
        self.n_paths += tp.n_paths
        return path0, tp

    def warnings(self) -> tuple[str, ...]:
        """The file's warnings: the parser's, then segment's and the smoothing's."""
        out = self.parser.warnings() + tuple(tag_warnings(self.name, self.tally))
        if self.tally.unsmoothed:
            out += (unsmoothed_warning(self.tally.unsmoothed, self.cfg),)
        return out


# the per-record columns of Moves
_RECORD_COLUMNS = ("pos_mm", "e_mm", "feed_mmps", "line", "kind", "flags", "dwell_s", "feature")


def _joined(a: Moves, b: Moves) -> Moves:
    """The records of ``a`` then ``b`` (b's events counted on)."""
    cols = {f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in _RECORD_COLUMNS}
    return dataclasses.replace(
        b, **cols, start_mm=a.start_mm,
        event_before=np.concatenate([a.event_before, b.event_before + len(a)]),
        event_line=np.concatenate([a.event_line, b.event_line]),
        event_text=a.event_text + b.event_text)


def _split(mv: Moves, cut: int) -> tuple[Moves, Moves]:
    """The records before ``cut`` (with the events before them) and from it on."""
    ev = np.asarray(mv.event_before)
    k = int(np.searchsorted(ev, cut, side="left"))
    head = dataclasses.replace(mv, **{f: getattr(mv, f)[:cut] for f in _RECORD_COLUMNS},
                               event_before=ev[:k], event_line=mv.event_line[:k],
                               event_text=mv.event_text[:k])
    tail = dataclasses.replace(mv, **{f: getattr(mv, f)[cut:] for f in _RECORD_COLUMNS},
                               event_before=ev[k:] - cut, event_line=mv.event_line[k:],
                               event_text=mv.event_text[k:])
    return head, tail


_VERTEX_COLUMNS = ("points_m", "kind", "e_mm", "line", "speed_cap_mps", "exact")


def joined_toolpaths(pieces) -> Toolpaths:
    """The pieces ((path0, Toolpaths), in order) as one Toolpaths (its warnings are the
    caller's to set)."""
    pieces = list(pieces)
    if len(pieces) == 1:
        return pieces[0][1]
    if not pieces:
        return Toolpaths(np.zeros((0, 3)), np.zeros(1, np.int64), np.zeros(0, np.int8),
                         np.zeros(0), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool))
    tps = [tp for _, tp in pieces]
    n_pts = np.cumsum([0] + [len(tp.points_m) for tp in tps])
    offsets = np.concatenate([[0]] + [tp.offsets[1:] + n for tp, n in zip(tps, n_pts)])
    cols = {f: np.concatenate([getattr(tp, f) for tp in tps]) for f in _VERTEX_COLUMNS}
    dwells, events = _joined_gaps([(path0, tp.dwells, tp.events) for path0, tp in pieces])
    return Toolpaths(offsets=offsets.astype(np.int64), dwells=dwells, events=events,
                     smoothing_deviation_m=max(tp.smoothing_deviation_m for tp in tps),
                     **cols)


def _joined_gaps(gaps) -> tuple[Dwells, Events]:
    """The dwells and events of pieces ((path0, Dwells, Events), in order), their path
    numbers counted on."""
    if not gaps:
        return Dwells.empty(), Events.empty()
    dwells = Dwells(np.concatenate([d.after_path + p for p, d, _ in gaps]),
                    *(np.concatenate([getattr(d, f) for _, d, _ in gaps])
                      for f in ("duration_s", "e_start_mm", "e_end_mm", "line")))
    events = Events(np.concatenate([e.after_path + p for p, _, e in gaps]),
                    np.concatenate([e.line for _, _, e in gaps]),
                    tuple(itertools.chain.from_iterable(e.text for _, _, e in gaps)))
    return dwells, events


# a streamed job keeps the pieces its first pass made while they add up to at most this
# many bytes (prints of a few hours); past it its second pass makes them again
KEEP_PIECES_BYTES = 48 << 20


def _nbytes(tp: Toolpaths) -> int:
    return tp.offsets.nbytes + sum(getattr(tp, f).nbytes for f in _VERTEX_COLUMNS)


class StreamedToolpaths:
    """The toolpaths of a G-code file for a job that plans and writes them a piece at a
    time (the front end's stages as pipeline.toolpaths_from_gcode runs them, on each
    piece).

    A first pass over the pieces checks the workspace (a piece outside it makes the whole
    file's message) and keeps what the job needs of the whole file: its paths, their
    estimated resampled points (``segment_length_m``), its dwells, events and warnings,
    the largest smoothing deviation and the first point. :meth:`pieces` then gives the
    pieces once, kept from that pass while they add up to at most KEEP_PIECES_BYTES, made
    again from the G-code past it; :meth:`path` reads the paths of the pieces given so
    far, in order, each piece dropped once a later one's path is read.
    """

    def __init__(self, source: InputLines, cfg: Config, name: str, segment_length_m: float):
        from .workspace import check_toolpaths_workspace

        self._source, self._cfg, self._name = source, cfg, name
        front = GcodePieces(source, cfg, name)
        self.sha256 = front.sha256
        kept, size = [], 0
        est, sizes, gaps = [], [], []
        self._first = None
        self.smoothing_deviation_m = 0.0
        for path0, tp in front:
            tp = all_exact(tp)
            try:
                check_toolpaths_workspace(tp, cfg, name)
            except WorkspaceError:
                self._whole_workspace_error()
                raise
            est.append(tp.points_after_resampling(segment_length_m))
            sizes.append((path0, path0 + tp.n_paths, len(tp.points_m)))
            gaps.append((path0, tp.dwells, tp.events))
            self.smoothing_deviation_m = max(self.smoothing_deviation_m, tp.smoothing_deviation_m)
            if self._first is None:
                self._first = tp.first_point()
            if kept is not None:
                size += _nbytes(tp)
                if size > KEEP_PIECES_BYTES:
                    kept = None
                else:
                    kept.append((path0, tp))
        self._kept = kept
        self.n_paths = front.n_paths
        self.n_lines = front.n_lines
        self.warnings = front.warnings()
        self._est = np.concatenate(est) if est else np.zeros(0)
        self._sizes = sizes
        self.dwells, self.events = _joined_gaps(gaps)
        self._held: list = []

    def _whole_workspace_error(self):
        """Check the whole file's toolpaths, joined, for the workspace message about all of
        them (the smallest translation that fits the whole print)."""
        from .workspace import check_toolpaths_workspace
        check_toolpaths_workspace(all_exact(joined_toolpaths(GcodePieces(self._source, self._cfg,
                                                                       self._name))),
                                  self._cfg, self._name)

    def points_after_resampling(self, segment_length_m: float) -> np.ndarray:
        """(P,) Toolpaths.points_after_resampling of every path (at the segment length
        given when made)."""
        return self._est

    def piece_sizes(self) -> list[tuple[int, int, int]]:
        return self._sizes

    def first_point(self):
        return self._first

    def pieces(self) -> Iterator[tuple[int, Toolpaths]]:
        """(paths before it, Toolpaths) of each piece, once, in order."""
        if self._kept is not None:
            kept, self._kept = self._kept, None
            kept.reverse()
            while kept:
                piece = kept.pop()
                self._held.append(piece)
                yield piece
            return
        for path0, tp in GcodePieces(self._source, self._cfg, self._name):
            piece = (path0, all_exact(tp))
            self._held.append(piece)
            yield piece

    def path(self, p: int) -> tuple[int, np.ndarray]:
        """Toolpaths.path of path ``p`` of a piece given by :meth:`pieces` (read in order)."""
        while self._held[0][0] + self._held[0][1].n_paths <= p:
            self._held.pop(0)
        path0, tp = self._held[0]
        return tp.path(p - path0)


def all_exact(tp: Toolpaths) -> Toolpaths:
    """Every point the front end made is a kept vertex: G-code vertices, arc points and
    smoothed fill points are all on the intended path; PATHSPLIT only subdivides."""
    return dataclasses.replace(tp, exact=np.ones(len(tp.exact), bool))
