"""One exception tree for cdpr-plan. Every error carries where it happened.

``CdprError.__str__`` gives one line: ``file:line: message`` (parts that are unknown are
left out), which is what the CLI prints before exiting non-zero.
"""
from __future__ import annotations


class CdprError(Exception):
    """Base of every error cdpr-plan raises on purpose.

    file: input file name, line: 1-based G-code / CSV line, text: the offending source text,
    where: any further location (path position, cable, config key).
    """

    exit_code = 1

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 text: str | None = None, where: str | None = None):
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.text = text
        self.where = where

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
        msg = self.message
        if self.where:
            msg += f" ({self.where})"
        if self.text is not None:
            msg += f": {self.text.strip()!r}"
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
