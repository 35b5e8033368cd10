"""xyz path files: a header ``x,y,z``, then one point per row, in metres (robot frame).

Errors name the file and the row, counted as a spreadsheet does (the header is row 1, so a
row number is also the file's line number).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from .encoding import read_input, text_encoding_problem

MAX_COORD_M = 1000.0      # |x|, |y|, |z|: a cable robot spans metres; more is a unit mistake


def read_path_csv(path: str | Path) -> np.ndarray:
    """The points (N, 3) in metres of an xyz path file (see :func:`read_path_rows`)."""
    return read_path_rows(path)[0]


def read_path_rows(path: str | Path, data: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The points (N, 3) in metres and their rows (N,) int64 (1-based file lines).

    ``data``: the file's bytes already read. Raises :class:`InputError` naming the file
    and the row: not text, a wrong header, a value that is not a number, NaN or beyond
    :data:`MAX_COORD_M`, fewer than two distinct points."""
    name = str(path)
    if data is None:
        data, name = read_input(path, "path file")
    problem = text_encoding_problem(data)
    if problem is not None:
        raise InputError(problem[0], file=name, row=problem[1])
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte 0x{data[exc.start]:02x})", file=name,
                         row=data.count(b"\n", 0, exc.start) + 1) from None
    lines = text.split("\n")
    header = lines[0]
    cols = [c.strip().lower() for c in header.strip().split(",")]
    if cols[:3] != ["x", "y", "z"]:
        raise InputError("header must start with x,y,z", file=name, row=1, text=header)
    rows, where = [], []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        rows.append(_point(line, name, n))
        where.append(n)
    pts = np.array(rows, float).reshape(-1, 3)
    distinct = (np.concatenate([[True], np.any(np.diff(pts, axis=0) != 0, axis=1)])
                if len(pts) else np.zeros(0, bool))
    if distinct.sum() < 2:
        raise InputError("a path needs at least two distinct points", file=name)
    return pts, np.asarray(where, np.int64)


def _point(line: str, name: str, n: int) -> list[float]:
    parts = line.strip().split(",")
    if len(parts) < 3:
        raise InputError("needs 3 values x,y,z", file=name, row=n, text=line)
    try:
        vals = [float(v) for v in parts[:3]]
    except ValueError:
        raise InputError("not a number", file=name, row=n, text=line) from None
    if not all(math.isfinite(v) for v in vals):
        raise InputError("NaN or infinite coordinate", file=name, row=n, text=line)
    if max(abs(v) for v in vals) > MAX_COORD_M:
        raise InputError(f"coordinate beyond {MAX_COORD_M:g} m (a path file is in metres, "
                         "not millimetres)", file=name, row=n, text=line)
    return vals
