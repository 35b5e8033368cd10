"""One exception tree for cdpr-plan. Every error carries where it happened.

``CdprError.__str__`` gives one line: ``file:line: message`` (parts that are unknown are
left out), which is what the CLI prints before exiting non-zero. Text taken from an input
(a line, a word, a value) goes through :func:`shown`: bounded, with control bytes escaped,
so a hostile file can neither flood the terminal nor send it escape sequences.
"""
from __future__ import annotations

import reprlib

SHOWN_CHARS = 80          # characters of input text quoted in a message
_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxtuple, _BRIEF.maxdict = 2, 4, 4, 4
_BRIEF.maxstring = _BRIEF.maxother = SHOWN_CHARS
# C0 controls, DEL and C1 controls, and the bidirectional overrides that reorder a line
_ESCAPE = {c: f"\\x{c:02x}" for c in [*range(32), *range(127, 160)]}
_ESCAPE.update({c: f"\\u{c:04x}" for c in [*range(0x202A, 0x202F), *range(0x2066, 0x206A)]})


def shown(text, limit: int = SHOWN_CHARS) -> str:
    """``text`` (a str) quoted for a message: at most ``limit`` characters, control
    characters escaped (as ``repr`` does), the length said when it was cut."""
    s = str(text)
    if len(s) > limit:
        return repr(s[:limit]).translate(_ESCAPE) + f"... ({len(s)} characters)"
    return repr(s).translate(_ESCAPE)


def brief(value) -> str:
    """A bounded ``repr`` of any value (a config value may be a huge or deeply nested
    structure: YAML aliases)."""
    return _BRIEF.repr(value).translate(_ESCAPE)


def printable(message: str, limit: int = 2000) -> str:
    """A whole message made safe for a terminal: control characters escaped, bounded."""
    s = message.translate(_ESCAPE)
    return s if len(s) <= limit else s[:limit] + f"... ({len(s)} characters)"


class CdprError(Exception):
    """Base of every error cdpr-plan raises on purpose.

    file: input file name, line: 1-based G-code / config line, row: 1-based row of a CSV
    file (the header is row 1), text: the offending source text, where: any further
    location (path position, cable, config key).
    """

    exit_code = 1

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 text: str | None = None, where: str | None = None, row: int | None = None):
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.text = text
        self.where = where
        self.row = row

    def located(self, *, file: str | None = None, line: int | None = None) -> "CdprError":
        """Fill in a location that a lower layer could not know; returns self."""
        if self.file is None and file is not None:
            self.file = file
        if self.line is None and line is not None:
            self.line = line
        return self

    def __str__(self) -> str:
        head = ""
        if self.file is not None:
            head = f"{self.file}:"
            if self.line is not None:
                head += f"{self.line}:"
            head += " "
        elif self.line is not None:
            head = f"line {self.line}: "
        if self.row is not None:
            head += f"row {self.row}: "
        msg = self.message
        if self.where:
            msg += f" ({self.where})"
        if self.text is not None:
            msg += f": {shown(self.text.strip())}"
        return head + msg


class ConfigError(CdprError):
    """The robot config is missing a key, has an unknown one, or a bad value."""

    exit_code = 2


class InputError(CdprError):
    """An input file (path CSV, trajectory file) cannot be read or is malformed."""

    exit_code = 3


class GcodeError(InputError):
    """A G-code line cannot be understood (malformed number, impossible arc, ...)."""


class WorkspaceError(CdprError):
    """A path point lies outside the static tension workspace: no speed can follow it."""

    exit_code = 4


class PlanningError(CdprError):
    """The planner could not produce a trajectory within the limits."""

    exit_code = 5


class OutputError(CdprError):
    """An output file cannot be written (exists without --overwrite, disk error, ...)."""

    exit_code = 6
