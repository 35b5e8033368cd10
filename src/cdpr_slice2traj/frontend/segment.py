"""Parsed G-code moves -> tagged polylines in the robot frame.

Every motion record is tagged boundary, fill or travel. A record that moves without
extruding (dE <= 0, or a G0) is travel; an extruding record takes its kind from
``cfg.gcode.features[tag]``; an unknown or missing tag is boundary (followed exactly),
with one warning per distinct tag. Consecutive records of one kind form a path. A path also
ends at an E-only record or a dwell (both become :class:`Dwells` at rest: |dE| / feed,
25 mm/s with a warning when there is no feed; G4 for its dwell_s). Events (M-codes,
macros) do not end paths; their ``after_path`` is the number of paths completed before
them, so an event in the middle of a path runs before that path starts.

Motion records shorter than 1 nm are dropped (no zero-length segments); if such a record
changes E it counts as an E-only move. E-only records that do not change E are no-ops.

Each path starts at the end point of the record before its first move, so consecutive paths
share their junction point. Paths are not split at corners here (PATHSPLIT does that).
Millimetres become metres once, in :func:`bed_to_robot`.

Bed frame -> robot frame (right-handed to right-handed)::

    p_robot = bed.origin_m + F @ Rz(rotation_deg) @ p_mm / 1000

``Rz(theta)`` turns the G-code x axis towards the G-code y axis, i.e. counter-clockwise
seen from above in the G-code's z-up frame: a positive ``rotation_deg`` turns the part on
the bed the way a slicer's "rotate" does. ``F = diag(1, -1, -1)`` when ``flip_z`` (the
z-up bed frame turned upside down about its x axis: (x, y, z) -> (x, -y, -z), so robot
z = origin_z - z_mm / 1000), else the identity. det(F Rz) = +1. In robot-frame terms,
with ``flip_z`` the rotation is ``Rz(-theta)`` about the robot's (downward) z axis, which
is counter-clockwise when looked at from above.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..config import Bed, Config
from ..errors import shown
from ..types import BOUNDARY, FEATURE_CODES, TRAVEL, Dwells, Events, FrontTally, Toolpaths

if TYPE_CHECKING:  # pragma: no cover
    from .gcode import Moves

# Record kinds and flags of gcode.Moves (kept equal to gcode.py; a test checks it).
MOTION, E_ONLY, DWELL = 0, 1, 2
FLAG_VERTEX, FLAG_ARC, FLAG_G0 = 1, 2, 4

MIN_SEGMENT_MM = 1e-6        # shorter motion records are zero-length (1 nm)
MIN_DE_MM = 1e-9             # smaller extruder changes are no extrusion
DEFAULT_E_FEED_MMPS = 25.0   # E-only move without a usable feedrate
# segment's per-record temporaries (steps between records, rows gathered for the output)
# are made this many rows at a time, so that a long print's front end holds little more
# than its records and its toolpaths
BLOCK_ROWS = 1 << 16


def bed_matrix(bed: Bed) -> np.ndarray:
    """(3, 3) rotation A with ``p_robot = origin_m + A @ p_mm / 1000`` (see module doc)."""
    th = math.radians(bed.rotation_deg)
    c, s = math.cos(th), math.sin(th)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if bed.flip_z:
        return np.diag([1.0, -1.0, -1.0]) @ rz
    return rz


def bed_to_robot(points_mm, bed: Bed) -> np.ndarray:
    """G-code bed-frame points (N, 3) mm -> robot-frame points (N, 3) m."""
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    a = bed_matrix(bed) / 1000.0
    out = np.empty(p.shape)
    for r in range(3):          # explicit columns: BLAS on (N, 3) x (3, 3) is slower
        out[:, r] = bed.origin_m[r] + a[r, 0] * p[:, 0] + a[r, 1] * p[:, 1] + a[r, 2] * p[:, 2]
    return out


def _to_robot_in_place(points_mm: np.ndarray, bed: Bed) -> None:
    """bed_to_robot of the (N, 3) rows, written over them a block at a time: the rows and
    their copy in metres are not both held whole."""
    for lo in range(0, len(points_mm), BLOCK_ROWS):
        points_mm[lo:lo + BLOCK_ROWS] = bed_to_robot(points_mm[lo:lo + BLOCK_ROWS], bed)


def robot_to_bed(points_m, bed: Bed) -> np.ndarray:
    """Inverse of :func:`bed_to_robot`: robot-frame m -> G-code bed-frame mm."""
    p = np.asarray(points_m, dtype=float)
    return ((p - np.asarray(bed.origin_m, float)) @ bed_matrix(bed)) * 1000.0


def robot_to_bed_vector(vec_m, bed: Bed) -> np.ndarray:
    """A robot-frame displacement (m) as a G-code-frame displacement (mm)."""
    return (np.asarray(vec_m, float) @ bed_matrix(bed)) * 1000.0


def normalise_tag(tag: str) -> str:
    """Feature tag as looked up in ``gcode.features``: lower case, single spaces."""
    return " ".join(str(tag).lower().split())


def speed_caps_mps(feed_mmps: np.ndarray, mode: str, scale: float = 1.0) -> np.ndarray:
    """Per-record speed cap from the feedrate in effect (nan or <= 0 feed: no cap)."""
    f = np.asarray(feed_mmps, dtype=float)
    if mode == "ignore":
        return np.full(f.shape, np.inf)
    k = scale if mode == "scale" else 1.0
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(f) & (f > 0)
    return np.where(ok, f * k / 1000.0, np.inf)


def _record_kinds(moves, gc, moving, extruding, line, tally: FrontTally) -> np.ndarray:
    """Path kind of each record (M,) int8: TRAVEL for moves without extrusion, the kind
    of its feature tag for extruding ones (BOUNDARY when the tag is missing or unknown,
    counted in ``tally``), -1 for records that do not move."""
    m = len(moving)
    feature = np.asarray(moves.feature).reshape(m)
    # feature tag -> kind; slot n_names stands for "no tag"
    names = tuple(moves.feature_names)
    table = np.full(len(names) + 1, BOUNDARY, np.int8)
    known = np.zeros(len(names) + 1, bool)
    features = {normalise_tag(k): v for k, v in gc.features.items()}
    for i, tag in enumerate(names):
        kind_name = features.get(normalise_tag(tag))
        if kind_name is not None:
            table[i] = FEATURE_CODES[kind_name]
            known[i] = True
    fidx = np.where((feature >= 0) & (feature < len(names)), feature, len(names))
    rec_kind = np.full(m, -1, np.int8)
    rec_kind[moving] = TRAVEL
    rec_kind[extruding] = table[fidx[extruding]]

    unknown = extruding & ~known[fidx]
    if unknown.any():
        slots, first = np.unique(fidx[unknown], return_index=True)
        first_rec = np.flatnonzero(unknown)[first]
        for slot, r in sorted(zip(slots, first_rec), key=lambda t: t[1]):
            n = int(np.count_nonzero(unknown & (fidx == slot)))
            count = tally.tags.setdefault(None if slot == len(names) else names[slot],
                                          [0, int(line[r])])
            count[0] += n
    return rec_kind


def tag_warnings(name: str, tally: FrontTally) -> list[str]:
    """The warnings of the counts segment added to ``tally``: untagged and unknown tags of
    extruding moves (by first line), then E-only moves without a feedrate."""
    out = []
    for tag, (n, first) in sorted(tally.tags.items(), key=lambda kv: kv[1][1]):
        if tag is None:
            out.append(f"{name}: {n} extruding moves have no feature tag (first at line "
                       f"{first}); they are treated as boundary (followed exactly)")
        else:
            out.append(f"{name}: feature tag {shown(tag)} is not in gcode.features ({n} moves, "
                       f"first at line {first}); treated as boundary (followed exactly)")
    n, first = tally.no_feed
    if n:
        out.append(f"{name}: {n} E-only moves have no feedrate (first at line {first}); timed "
                   f"at {DEFAULT_E_FEED_MMPS:g} mm/s")
    return out


def _codes(moves, gc, tally: FrontTally):
    """The records that matter, in order, as segment sees them: (steps of e (M,), E-only
    at rest (M,) bool, kind of each record (M,), the rows that matter (moves, E-only moves
    at rest and dwells), their codes (the path kind, 3 for a break))."""
    pos = np.asarray(moves.pos_mm, dtype=float).reshape(-1, 3)
    m = len(pos)
    rkind = np.asarray(moves.kind).reshape(m)
    flags = np.asarray(moves.flags).reshape(m)
    seg2 = _squared_steps(pos, np.asarray(moves.start_mm, dtype=float).reshape(3))
    de = _steps(np.asarray(moves.e_mm, dtype=float).reshape(m), float(moves.start_e_mm))
    motion = rkind == MOTION
    moving = motion & (seg2 > MIN_SEGMENT_MM ** 2)
    del seg2
    # An E change without (measurable) motion is an E-only move at rest.
    e_rest = ((rkind == E_ONLY) | (motion & ~moving)) & (np.abs(de) > MIN_DE_MM)
    extruding = moving & (de > MIN_DE_MM) & ((flags & FLAG_G0) == 0)
    rec_kind = _record_kinds(moves, gc, moving, extruding,
                             np.asarray(moves.line, dtype=np.int64).reshape(m), tally)
    sel = np.flatnonzero(moving | e_rest | (rkind == DWELL))
    code = np.where(moving[sel], rec_kind[sel], 3)
    return de, e_rest, rec_kind, sel, code


def piece_starts(moves: "Moves", cfg: Config) -> np.ndarray:
    """Records where the moves may be cut into pieces that segment gives, joined, the
    toolpaths of the whole (each piece with the record before it as its start): the first
    move of each path, and the record after each break (an E-only move or a dwell)."""
    _, _, _, sel, code = _codes(moves, cfg.gcode, FrontTally())
    heads = sel[(code != np.concatenate([[3], code[:-1]])) & (code != 3)]
    return np.union1d(heads, sel[code == 3] + 1)


def segment(moves: "Moves", cfg: Config, name: str = "<gcode>",
            tally: FrontTally | None = None) -> Toolpaths:
    """Cut parsed moves into boundary / fill / travel paths in the robot frame (m, z down).

    Fills every field of :class:`Toolpaths`: points, offsets, kind, e_mm, line (the
    record's line; a path's first point takes the line of its first move), speed_cap_mps
    (from the feedrate and ``gcode.feedrate``: honour F/1000, scale F*scale/1000, ignore
    inf; no feed -> inf), exact (G-code vertices and arc points of boundary paths, and
    every path's end points), dwells, events and warnings (the parser's first).
    """
    gc = cfg.gcode
    own = tally is None
    tally = FrontTally() if own else tally
    pos = np.asarray(moves.pos_mm, dtype=float).reshape(-1, 3)
    m = len(pos)
    e = np.asarray(moves.e_mm, dtype=float).reshape(m)
    flags = np.asarray(moves.flags).reshape(m)
    feed = np.asarray(moves.feed_mmps, dtype=float).reshape(m)
    line = np.asarray(moves.line, dtype=np.int64).reshape(m)
    dwell_s = np.asarray(moves.dwell_s, dtype=float).reshape(m)
    start = np.asarray(moves.start_mm, dtype=float).reshape(3)
    start_e = float(moves.start_e_mm)

    de, e_rest, rec_kind, sel, code = _codes(moves, gc, tally)
    prev_code = np.concatenate([[3], code[:-1]]) if len(code) else code
    is_move = code != 3
    mv = sel[is_move]                                  # moving records, in order
    is_start = (code != prev_code)[is_move]
    br = sel[~is_move]                                 # breaks: E-only moves and dwells
    del sel, code, prev_code, is_move
    pid = np.cumsum(is_start) - 1
    n_paths = int(is_start.sum())
    start_ord = np.flatnonzero(is_start)
    del is_start
    first_rec = mv[start_ord]
    last_rec = mv[np.concatenate([start_ord[1:] - 1, [len(mv) - 1]])] if n_paths else mv[:0]

    n_pts = len(mv) + n_paths
    offsets = np.empty(n_paths + 1, np.int64)
    offsets[:-1] = start_ord + np.arange(n_paths)
    offsets[-1] = n_pts
    at = np.arange(len(mv)) + pid + 1                  # output row of each move's end point
    heads = offsets[:-1]
    path_kind = rec_kind[first_rec].astype(np.int8)
    caps = speed_caps_mps(feed, gc.feedrate, gc.feedrate_scale)

    pts = np.empty((n_pts, 3))
    _gather(pts, at, pos, mv)
    pts[heads] = _before(pos, start, first_rec)
    e_out = np.empty(n_pts)
    _gather(e_out, at, e, mv)
    e_out[heads] = _before(e, start_e, first_rec)
    line_out = np.empty(n_pts, np.int64)
    _gather(line_out, at, line, mv)
    line_out[heads] = line[first_rec]
    cap_out = np.empty(n_pts)
    _gather(cap_out, at, caps, mv)
    cap_out[heads] = caps[first_rec]
    del caps
    exact = np.zeros(n_pts, bool)
    exact[at] = (path_kind[pid] == BOUNDARY) & ((flags[mv] & (FLAG_VERTEX | FLAG_ARC)) != 0)
    exact[heads] = True
    exact[offsets[1:] - 1] = True
    del at, pid, mv
    _to_robot_in_place(pts, gc.bed)

    # Dwells: E-only moves (|dE| / feed) and G4 (dwell_s), at rest between paths.
    is_e = e_rest[br]
    f_br = feed[br]
    bad_feed = is_e & ~(np.isfinite(f_br) & (f_br > 0))
    if bad_feed.any():
        if not tally.no_feed[0]:
            tally.no_feed[1] = int(line[br[bad_feed][0]])
        tally.no_feed[0] += int(bad_feed.sum())
    f_use = np.where(bad_feed, DEFAULT_E_FEED_MMPS, f_br)
    with np.errstate(invalid="ignore", divide="ignore"):
        dur = np.where(is_e, np.abs(de[br]) / f_use, dwell_s[br])
    dur = np.where(np.isfinite(dur) & (dur > 0), dur, 0.0)
    dwells = Dwells(np.searchsorted(last_rec, br, side="left").astype(np.int64), dur,
                    _before(e, start_e, br), e[br].copy(), line[br].copy())

    ev_before = np.asarray(moves.event_before, dtype=np.int64)
    events = Events(np.searchsorted(last_rec, ev_before, side="left").astype(np.int64),
                    np.asarray(moves.event_line, dtype=np.int64).copy(), tuple(moves.event_text))

    warnings = tuple(moves.warnings) + (tuple(tag_warnings(name, tally)) if own else ())
    return Toolpaths(pts, offsets, path_kind, e_out, line_out, cap_out, exact, dwells=dwells,
                     events=events, smoothing_deviation_m=0.0, warnings=warnings)


def _squared_steps(pos: np.ndarray, start: np.ndarray) -> np.ndarray:
    """(M,) the squared length of each record's step from the one before (the first's from
    ``start`` (3,)), of the records' end points pos (M, 3)."""
    out = np.empty(len(pos))
    for lo in range(0, len(pos), BLOCK_ROWS):
        hi = min(lo + BLOCK_ROWS, len(pos))
        prev = pos[lo - 1:hi - 1] if lo else np.vstack([start, pos[:hi - 1]])
        d = pos[lo:hi] - prev
        out[lo:hi] = np.einsum("ij,ij->i", d, d)
    return out


def _steps(col: np.ndarray, start: float) -> np.ndarray:
    """(M,) each record's change of ``col`` (M,) from the one before (the first's from
    ``start``)."""
    out = np.empty_like(col)
    if len(col):
        out[0] = col[0] - start
        np.subtract(col[1:], col[:-1], out=out[1:])
    return out


def _before(col: np.ndarray, start, rows: np.ndarray) -> np.ndarray:
    """The values of ``col`` (M, ...) at the records before ``rows`` (``start`` before the
    first record)."""
    out = col[np.maximum(rows - 1, 0)]
    out[rows == 0] = start
    return out


def _gather(dst: np.ndarray, at: np.ndarray, src: np.ndarray, rows: np.ndarray) -> None:
    """dst[at] = src[rows], a block of rows at a time."""
    for lo in range(0, len(rows), BLOCK_ROWS):
        dst[at[lo:lo + BLOCK_ROWS]] = src[rows[lo:lo + BLOCK_ROWS]]


__all__ = ["segment", "piece_starts", "tag_warnings", "bed_to_robot", "robot_to_bed",
           "robot_to_bed_vector", "bed_matrix", "speed_caps_mps", "normalise_tag", "MOTION",
           "E_ONLY", "DWELL", "FLAG_VERTEX", "FLAG_ARC", "FLAG_G0"]
