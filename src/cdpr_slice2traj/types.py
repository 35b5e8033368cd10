"""Array containers that travel between pipeline stages.

Columns of numpy arrays; ragged data as points plus offsets (item ``i`` owns rows
``offsets[i]:offsets[i+1]``). Everything is SI in the robot frame (z down) except the
extruder position, which stays in the G-code's millimetres of filament (``e_mm``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

BOUNDARY, FILL, TRAVEL = 0, 1, 2
FEATURE_NAMES = ("boundary", "fill", "travel")
FEATURE_CODES = {n: i for i, n in enumerate(FEATURE_NAMES)}


@dataclass(frozen=True)
class Events:
    """Non-motion commands (M104, M106, T0, macros ...) kept in order.

    after_path: (K,) int64, the event happens after this many paths have run (0 = before
    the first path). line: (K,) int64 G-code line. text: the command text, K strings.
    """

    after_path: np.ndarray
    line: np.ndarray
    text: tuple[str, ...]

    @staticmethod
    def empty() -> "Events":
        return Events(np.zeros(0, np.int64), np.zeros(0, np.int64), ())


@dataclass(frozen=True)
class Dwells:
    """Pauses at rest between paths: G4, and E-only moves (retract, prime).

    after_path: (D,) int64 as in Events; duration_s: (D,); e_start_mm, e_end_mm: (D,) the
    extruder moves linearly between them during the dwell; line: (D,) int64.
    """

    after_path: np.ndarray
    duration_s: np.ndarray
    e_start_mm: np.ndarray
    e_end_mm: np.ndarray
    line: np.ndarray

    @staticmethod
    def empty() -> "Dwells":
        z = np.zeros(0)
        return Dwells(np.zeros(0, np.int64), z, z, z, np.zeros(0, np.int64))


@dataclass
class FrontTally:
    """What the front end warns of, counted over the pieces of a file (each piece's
    segment and smooth_fill add to it), told once at the file's end.

    tags: per feature tag of extruding moves that gcode.features does not name (None: no
    tag), [moves, first line], in order of first appearance. no_feed: [E-only moves
    without a feedrate, the first one's line]. unsmoothed: fill paths left as in the
    G-code.
    """

    tags: dict = field(default_factory=dict)
    no_feed: list = field(default_factory=lambda: [0, 0])
    unsmoothed: int = 0


@dataclass(frozen=True)
class Toolpaths:
    """Polylines to follow, in the robot frame, one per run of same-feature motion.

    points_m: (N, 3) vertices. offsets: (P+1,) int64. kind: (P,) int8 (BOUNDARY, FILL,
    TRAVEL). e_mm: (N,) extruder position at each vertex. line: (N,) int64 G-code line of
    the move that ends at the vertex. speed_cap_mps: (N,) cap on the speed of the segment
    that ends at the vertex (inf = none; entry 0 of a path unused). exact: (N,) bool, the
    vertex must be passed through exactly (G-code vertices of boundary paths).
    """

    points_m: np.ndarray
    offsets: np.ndarray
    kind: np.ndarray
    e_mm: np.ndarray
    line: np.ndarray
    speed_cap_mps: np.ndarray
    exact: np.ndarray
    dwells: Dwells = field(default_factory=Dwells.empty)
    events: Events = field(default_factory=Events.empty)
    smoothing_deviation_m: float = 0.0   # largest fill deviation from the G-code polyline
    warnings: tuple[str, ...] = ()

    @property
    def n_paths(self) -> int:
        return len(self.offsets) - 1

    def take(self, p0: int, p1: int) -> "Toolpaths":
        """Paths p0:p1 as their own Toolpaths (offsets rebased; no dwells or events)."""
        a, b = int(self.offsets[p0]), int(self.offsets[p1])
        return Toolpaths(self.points_m[a:b], self.offsets[p0:p1 + 1] - a, self.kind[p0:p1],
                         self.e_mm[a:b], self.line[a:b], self.speed_cap_mps[a:b],
                         self.exact[a:b])

    def points_after_resampling(self, segment_length_m: float) -> np.ndarray:
        """(P,) about how many points each path has once PATHSPLIT resamples it at
        ``segment_length_m``: its vertices and one per segment length."""
        off = np.asarray(self.offsets, np.int64)
        return np.diff(off) + path_lengths_m(self.points_m, off) / segment_length_m

    # what a job reads of its toolpaths, whole here, a piece at a time in a streamed job
    # (frontend.pieces.StreamedToolpaths)

    def pieces(self):
        """(paths before it, Toolpaths) of each piece, in order: here one, the whole."""
        return iter([(0, self)])

    def piece_sizes(self) -> list[tuple[int, int, int]]:
        """(first path, end path, vertices) of each piece."""
        return [(0, self.n_paths, len(self.points_m))]

    def first_point(self):
        """(position (3,), e, line) of the first vertex, or None without any."""
        if not len(self.points_m):
            return None
        return self.points_m[0], float(self.e_mm[0]) if len(self.e_mm) else 0.0, int(self.line[0])

    def path(self, p: int) -> tuple[int, np.ndarray]:
        """(kind, vertices (n, 3)) of path ``p``."""
        a, b = int(self.offsets[p]), int(self.offsets[p + 1])
        return int(self.kind[p]), self.points_m[a:b]

    @staticmethod
    def single(points_m: np.ndarray, speed_cap_mps: np.ndarray | None = None,
               kind: int = BOUNDARY) -> "Toolpaths":
        """One path from an (N, 3) array of points (an xyz path file)."""
        p = np.ascontiguousarray(points_m, dtype=float)
        n = len(p)
        cap = np.full(n, np.inf) if speed_cap_mps is None else np.asarray(speed_cap_mps, float)
        return Toolpaths(p, np.array([0, n], np.int64), np.array([kind], np.int8),
                         np.zeros(n), np.arange(1, n + 1, dtype=np.int64), cap,
                         np.zeros(n, bool))


# path_lengths_m's steps are made this many at a time (a print's points are millions)
LENGTH_BLOCK_ROWS = 1 << 16


def path_lengths_m(points_m: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(P,) the length of each path (rows offsets[i]:offsets[i+1] of points_m (N, 3)): the
    sum of its own steps, so the same in whatever set of paths it is; the steps are made
    a block at a time."""
    off = np.asarray(offsets, np.int64)
    n = len(points_m)
    steps = np.zeros(n)
    for lo in range(1, n, LENGTH_BLOCK_ROWS):
        hi = min(lo + LENGTH_BLOCK_ROWS, n)
        steps[lo:hi] = np.linalg.norm(points_m[lo:hi] - points_m[lo - 1:hi - 1], axis=1)
    heads = off[:-1][off[:-1] < n]      # (an empty path at the end has no row)
    steps[heads] = 0.0                  # the step into a path's first point is not its own
    out = np.zeros(len(off) - 1)
    if len(heads):
        out[:len(heads)] = np.add.reduceat(steps, heads)
    return out


class PathMarker(NamedTuple):
    """A G-code path to draw, starting at sample ``start_index``: path_id, kind (feature
    code) and its vertices points_m (M, 3) in the robot frame."""

    path_id: int
    start_index: int
    kind: int
    points_m: np.ndarray


class EventMarker(NamedTuple):
    """A non-motion command at sample ``index``: G-code line, text and a foxglove.Log
    level (2 info, 3 warning, 4 error)."""

    index: int
    line: int
    text: str
    level: int = 2


@dataclass(frozen=True)
class SampleBlock:
    """A run of consecutive controller-rate samples (the writers' input).

    index: (K,) int64 sample numbers; sample k is at exactly k / rate_hz seconds.
    t_s: (K,) = index / rate_hz. position_m: (K, 3). length_m: (K, N) cable lengths.
    e_mm: (K,) extruder. feature: (K,) int8. gcode_line: (K,) int64 (0 = none).
    speed_mps: (K,). tension_n: (K, N). motor_counts: (K, N) or None.
    """

    index: np.ndarray
    t_s: np.ndarray
    position_m: np.ndarray
    length_m: np.ndarray
    e_mm: np.ndarray
    feature: np.ndarray
    gcode_line: np.ndarray
    speed_mps: np.ndarray
    tension_n: np.ndarray
    motor_counts: np.ndarray | None = None
    events: tuple = ()
    paths: tuple = ()

    def __len__(self) -> int:
        return len(self.index)
