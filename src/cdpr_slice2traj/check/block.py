"""A block of samples as the readers hand them to the checker, and the file's format."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError


@dataclass
class Block:
    """Consecutive samples of a trajectory file."""

    t: np.ndarray                    # (n,) s
    lengths: np.ndarray              # (N, n) m
    gcode_line: np.ndarray | None    # (n,) int64
    first: int                       # index of the first sample in the file
    lines: np.ndarray | None = None  # (n,) CSV line numbers (1-based)
    tensions: np.ndarray | None = None   # (N, n) N, when the file carries them


def format_of(path: str) -> str:
    """The format of a trajectory file, "mcap" or "csv": by the suffix, else by the magic."""
    suf = Path(path).suffix.lower()
    if suf == ".mcap":
        return "mcap"
    if suf in (".csv", ".txt"):
        return "csv"
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise InputError(f"cannot read trajectory: {exc.strerror}", file=path) from None
    return "mcap" if magic.startswith(b"\x89MCAP") else "csv"


def open_input(path: str):
    """The file opened for binary reading; an InputError naming it if it cannot be."""
    try:
        return open(path, "rb")
    except OSError as exc:
        raise InputError(f"cannot read trajectory: {exc.strerror}", file=path) from None
