"""G-code parser: slicer G-code bytes -> :class:`Moves`, one row per motion record.

The work is done by one numba pass over the byte buffer (:mod:`.modal`, reading words
with :mod:`.lexer`, arcs with :mod:`.arcs`, into the tables of :mod:`.records`); Python
only decodes the rare lines that matter as text (events, feature tags, warnings, errors:
:mod:`.messages`).

What is understood
    G0/G1 (any axis subset, E, F), G2/G3 in I/J and R form (R < 0 = the long way), full
    circles, helical Z, E along arcs by angle; G4 (P ms, S s); G17 (G18/G19 are errors);
    G20/G21; G28 (all axes or the named ones, to ``home_mm``); G90/G91 (which also set the
    E mode, as in Marlin); M82/M83; G92 (XYZ and E). ``N`` line numbers and ``*``
    checksums (a wrong one is a warning), ``;`` and ``( )`` comments, any letter case,
    words without spaces, ``.5``, ``+1``, ``-0.000``.

Everything else (M104, T0, M117 text, Klipper macros, RRF M669, Hangprinter G8/G95 ...) is
kept as an event, in file order; G codes that are not understood also give a warning.

Positions are machine-consistent: G92 shifts the coordinate system, it does not move the
head, so ``pos_mm`` stays in the frame of the first coordinate system (the G-code's own).
Likewise ``e_mm`` is continuous filament position across ``G92 E0``. G28 puts the homed
axes at ``home_mm`` and cancels their G92 offset, as Marlin does.

Position at file start is unknown per axis. G28, G92 or an absolute move naming the axis
makes it known; a relative move or an arc on an unknown axis is an error. At the first
MOTION record every axis still unknown is taken from ``home_mm`` with a warning, and
``start_mm`` (and the position of any E-only or dwell record before it) is the position
so learned, with home for whatever was never given.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import modal, records as _k
from .messages import gcode_error, warnings_text
from ..errors import GcodeError, shown
from .encoding import read_input, text_encoding_problem

MOTION, E_ONLY, DWELL = 0, 1, 2          # record kinds
FLAG_VERTEX = 1    # record ends a G-code command (an original G-code vertex)
FLAG_ARC = 2       # record is a point on a G2/G3 arc
FLAG_G0 = 4        # came from G0 (or G28)

__all__ = ["MOTION", "E_ONLY", "DWELL", "FLAG_VERTEX", "FLAG_ARC", "FLAG_G0", "Moves",
           "parse_gcode", "parse_gcode_file", "no_motion_text"]



@dataclass(frozen=True)
class Moves:
    """Parsed G-code: bed frame, millimetres, absolute, z up, as the G-code means them.

    pos_mm: (M, 3) position at the end of each record. e_mm: (M,) absolute, continuous
    extruder position at the end. feed_mmps: (M,) feedrate in effect in mm/s (nan before
    any F, and for G28 moves). line: (M,) int64 1-based source line. kind: (M,) int8
    MOTION / E_ONLY / DWELL. flags: (M,) uint8 FLAG_* bits. dwell_s: (M,) seconds of DWELL
    records, else 0. feature: (M,) int32 index into feature_names, -1 if none.
    feature_names: lower-cased slicer feature tags in order of first appearance.
    start_mm / start_e_mm: state before the first record. event_before: (K,) index of the
    first record after each event; event_line: (K,); event_text: command text without
    comment, line number or checksum. n_lines: lines in the file. warnings: one
    human-readable line per kind of problem, naming file:line and how often it occurred.
    """

    pos_mm: np.ndarray
    e_mm: np.ndarray
    feed_mmps: np.ndarray
    line: np.ndarray
    kind: np.ndarray
    flags: np.ndarray
    dwell_s: np.ndarray
    feature: np.ndarray
    feature_names: tuple[str, ...]
    start_mm: np.ndarray
    start_e_mm: float
    event_before: np.ndarray
    event_line: np.ndarray
    event_text: tuple[str, ...]
    n_lines: int
    warnings: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.pos_mm.shape[0])


def parse_gcode(data: bytes | str, name: str = "<gcode>", *, home_mm=(0.0, 0.0, 0.0),
                arc_segment_mm: float = 1.0, arc_max_angle_deg: float = 5.0) -> Moves:
    """Parse G-code text or bytes. Raises :class:`GcodeError` on input it cannot understand."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    elif not isinstance(data, bytes):
        data = bytes(data)
    problem = text_encoding_problem(data)
    if problem is not None:
        raise GcodeError(problem[0], file=name, line=problem[1])
    parser = BlockParser(name, home_mm, arc_segment_mm, arc_max_angle_deg,
                         has_tag_lines(data))
    moves = parser.parse(data)
    parser.finish(moves)
    return dataclasses.replace(moves, warnings=parser.warnings())


def has_tag_lines(data: bytes, first: bool = True) -> bool:
    """Whether the G-code (whole lines: the file's first when ``first``) has a
    comment-only feature tag line (``;TYPE:...``, ``; feature ...``): a file that has
    one is tagged by such lines alone, one that has none by trailing comments on moves."""
    return bool(modal.has_tag_lines(np.frombuffer(data, dtype=np.uint8), first))


class BlockParser:
    """The G-code parsed a block of whole lines at a time, in file order: the modal state,
    the feature tags in force and the warnings are carried from one block to the next.

    ``tag_lines``: whether the file has comment-only tag lines (has_tag_lines of all of
    it), which decides how its moves are tagged. Records before the first motion hold the
    position so far: :meth:`start_known` says when the start position is known, and
    :meth:`finish` puts the records of a file that never moves at its end position.
    """

    def __init__(self, name: str, home_mm, arc_segment_mm: float, arc_max_angle_deg: float,
                 tag_lines: bool):
        home = np.array(home_mm, dtype=np.float64).reshape(-1)
        if home.shape != (3,) or not np.all(np.isfinite(home)):
            raise ValueError(f"home_mm must be three finite numbers, got {home_mm!r}")
        if not (arc_segment_mm > 0 and math.isfinite(arc_segment_mm)):
            raise ValueError(f"arc_segment_mm must be > 0, got {arc_segment_mm!r}")
        if not 0 < arc_max_angle_deg <= 180:
            raise ValueError(f"arc_max_angle_deg must be in (0, 180], got {arc_max_angle_deg!r}")
        self.name, self.home = name, home
        self.seg_mm, self.max_ang_rad = float(arc_segment_mm), math.radians(arc_max_angle_deg)
        self.stf, self.sti = modal.initial_state(home)
        self.lines = 0          # lines parsed
        self.tags = _Tags(tag_lines)
        # the warning notes, their spans moved into ``snips`` (the rest of their lines)
        self._warn: list[np.ndarray] = []
        self._snips = bytearray()

    def start_known(self) -> bool:
        return modal.started(self.sti)

    def parse(self, block: bytes) -> Moves:
        """The records of the next block of whole lines (Moves; ``start_mm`` is the start
        position once known, else the position so far; no warnings: :meth:`warnings`).
        The block's text encoding is the caller's to check (text_encoding_problem)."""
        buf = np.frombuffer(block, dtype=np.uint8)
        nl = block.count(b"\n")
        cap = nl + min(2 * nl, 1 << 22) + 1024   # room for arc points; untouched pages are free
        P, S, L, K, nrec, notes, nn, start, n_lines, err, errf = modal.parse_kernel(
            buf, self.home, self.seg_mm, self.max_ang_rad, cap, self.stf, self.sti, self.lines)
        if err[0]:
            raise gcode_error(block, self.name, err, errf, self.lines)
        notes = notes[:nn]
        ntype = notes[:, 0]
        line = L[:nrec]           # views: the unused capacity behind them was never touched
        ev = notes[ntype == _k.N_EVENT]
        event_text = tuple(block[s:e].decode("utf-8", "replace") for s, e in zip(ev[:, 3], ev[:, 4]))
        feature = self.tags.features(block, notes, ntype, line, nrec)
        self._keep_warnings(block, notes[ntype >= _k.W_UNKNOWN_G])
        self.lines = int(n_lines)
        return Moves(
            pos_mm=P[:nrec],
            e_mm=S[0, :nrec],
            feed_mmps=S[1, :nrec],
            line=line,
            kind=K[0, :nrec].view(np.int8),
            flags=K[1, :nrec],
            dwell_s=S[2, :nrec],
            feature=feature,
            feature_names=tuple(self.tags.names),
            start_mm=start.copy(),
            start_e_mm=0.0,
            event_before=np.ascontiguousarray(ev[:, 2]),
            event_line=np.ascontiguousarray(ev[:, 1]),
            event_text=event_text,
            n_lines=self.lines,
            warnings=(),
        )

    def finish(self, moves: Moves) -> None:
        """At the end of the file: a file that never moved holds its records (``moves``)
        at its end position."""
        if not self.start_known():
            moves.pos_mm[:] = modal.position(self.stf)
            moves.start_mm[:] = modal.position(self.stf)

    def warnings(self) -> tuple[str, ...]:
        """The parser's warnings so far, one per kind (messages.warnings_text)."""
        notes = np.concatenate(self._warn) if self._warn else np.empty((0, 6), np.int64)
        return warnings_text(bytes(self._snips), self.name, notes, self.home)

    def _keep_warnings(self, block: bytes, notes: np.ndarray) -> None:
        """The warning notes with their spans in a copy of the rest of their lines."""
        if not len(notes):
            return
        notes = notes.copy()
        for row in notes:
            s, e = int(row[3]), int(row[4])
            eol = block.find(b"\n", s)
            base = len(self._snips)
            self._snips += block[s:max(len(block) if eol < 0 else eol + 1, e)]
            row[3], row[4] = base, base + (e - s)
        self._warn.append(notes)


def parse_gcode_file(path, **kw) -> Moves:
    """Read a G-code file (``"-"`` = standard input) and parse it."""
    data, name = read_input(path, "G-code")
    kw.setdefault("name", name)
    return parse_gcode(data, **kw)


def no_motion_text(moves: Moves) -> str:
    """Why a G-code file gives nothing to plan (a firmware macro, a config file, nothing)."""
    kinds = np.asarray(moves.kind)
    what = [f"{moves.n_lines} lines", f"{len(moves.event_text)} commands kept as events"]
    if moves.event_text:
        what[-1] += (f" (first: {shown(moves.event_text[0].strip(), 40)} at line "
                     f"{int(moves.event_line[0])})")
    n_dw, n_e = int(np.count_nonzero(kinds == DWELL)), int(np.count_nonzero(kinds == E_ONLY))
    if n_dw or n_e:
        what.append(f"{n_dw} dwells and {n_e} extruder-only moves")
    return ("no motion to plan: no G0/G1/G2/G3/G28 in the file moves the end-effector ("
            + ", ".join(what) + ")")


# ---------------------------------------------------------------------------------------

class _Tags:
    """The feature tags met so far: their names in order of first appearance, and, where
    the file is tagged by comment-only lines (``lines``), the tag in force."""

    def __init__(self, lines: bool):
        self.lines = lines
        self.names: list[str] = []
        self.index: dict[str, int] = {}
        self.current = -1

    def features(self, data, notes, ntype, line, nrec):
        """Feature index per record of a block (its notes), from its ;TYPE:/; feature lines
        and the tag in force before them, else from trailing comments."""
        tags = notes[ntype == (_k.N_TAG if self.lines else _k.N_TRAIL)]
        if len(tags) == 0:
            return np.full(nrec, self.current if self.lines else -1, np.int32)
        uniq, first, inverse = np.unique(tags[:, 5], return_index=True, return_inverse=True)
        hash_id = np.empty(len(uniq), np.int64)
        for u in np.argsort(first, kind="stable"):       # in order of first appearance
            t = tags[first[u]]
            text = data[t[3]:t[4]].decode("utf-8", "replace").strip().lower()
            if not text:
                hash_id[u] = -1
                continue
            if text not in self.index:
                self.index[text] = len(self.names)
                self.names.append(text)
            hash_id[u] = self.index[text]
        tag_id = hash_id[inverse.reshape(-1)]
        if not self.lines:
            # trailing comments tag only the records of their own line
            tl = tags[:, 1]
            k = np.minimum(np.searchsorted(tl, line), len(tl) - 1)
            return np.where(tl[k] == line, tag_id[k], -1).astype(np.int32)
        # tag k applies from record tags[k, 2] on, until the next tag (of tags at the same
        # record the last): each tag's run of records, the one in force before the first
        edges = np.concatenate([[0], np.minimum(tags[:, 2], nrec), [nrec]])
        ids = np.concatenate([[self.current], tag_id]).astype(np.int32)
        self.current = int(tag_id[-1])
        return np.repeat(ids, np.diff(edges))
