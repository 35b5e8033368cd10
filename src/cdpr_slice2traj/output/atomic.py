"""The files one command writes: all of them or none, never a file it reads.

:class:`Outputs` checks every destination before anything is planned or written, writes
each to a hidden temporary file beside it (``.NAME.XXXXXXXX.tmp``) and renames them all at
the end, only when the ``with`` block finishes normally. On any exception, KeyboardInterrupt
included, every temporary file is removed and an existing destination is left untouched,
so an interrupted or failed run leaves nothing behind.

The rules, whatever the spelling of a path (relative, ``..``, a symbolic or hard link):

- a file the command reads (its input, its config) is never a destination;
- two destinations of one command are never the same file;
- an existing file is replaced only with ``overwrite``, and only a regular file: never a
  directory, a block device, a socket, or the target of a symbolic link;
- ``"-"``, a character device (``/dev/null``, a terminal) or a FIFO is a stream: written
  directly, as it comes (nothing to replace).

A write that fails (disk full, file too large, a closed pipe) is an :class:`OutputError`
naming the destination.
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import stat
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterator

from ..errors import OutputError, shown

_PENDING: set[str] = set()    # temporary files not yet renamed or removed
STDOUT_NAME = "<stdout>"


def remove_pending() -> None:
    """Remove every temporary file still open, for a process ending without unwinding
    (the CLI's interrupt handler when a KeyboardInterrupt cannot be raised)."""
    for tmp in list(_PENDING):
        _remove(tmp)


_making = 0                   # > 0 while a temporary file is made and registered
_deferred: list[int] = []     # signals that arrived meanwhile


def defer_interrupt(signum: int) -> bool:
    """For the CLI's signal handler: True while a temporary file may exist that is not yet
    in _PENDING (the signal is then raised again as soon as it is), so an interrupt at that
    moment does not leave the file behind."""
    if _making:
        _deferred.append(signum)
        return True
    return False


@contextlib.contextmanager
def _making_temporary() -> Iterator[None]:
    global _making
    _making += 1
    try:
        yield
    finally:
        _making -= 1
        if not _making and _deferred:
            signal.raise_signal(_deferred.pop(0))


def _identity(path: str) -> tuple[str, tuple[int, int] | None]:
    """(resolved path, (st_dev, st_ino) or None when it does not exist)."""
    real = os.path.realpath(path)
    try:
        st = os.stat(path)
    except OSError:
        return real, None
    return real, (st.st_dev, st.st_ino)


def _fd_identity(fd: int) -> tuple[int, int] | None:
    """(st_dev, st_ino) of an open regular file (standard input or output), else None."""
    try:
        st = os.fstat(fd)
    except (OSError, ValueError):
        return None
    return (st.st_dev, st.st_ino) if stat.S_ISREG(st.st_mode) else None


class _Guarded:
    """A stream whose write errors name the destination (exit status 6)."""

    def __init__(self, raw: IO, name: str):
        self._raw, self._name = raw, name

    def write(self, data):
        try:
            return self._raw.write(data)
        except OSError as exc:
            raise write_error(exc, self._name) from None

    def flush(self):
        try:
            self._raw.flush()
        except OSError as exc:
            raise write_error(exc, self._name) from None

    def __getattr__(self, attr):
        return getattr(self._raw, attr)


def write_error(exc: OSError, name: str) -> OutputError:
    """The OutputError for a failed write to ``name`` (a closed pipe said as such)."""
    if exc.errno == errno.EPIPE:
        # nothing more can reach the reader; keep the interpreter's own final flush quiet
        if name == STDOUT_NAME:
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        return OutputError("the reader closed the pipe before the end (broken pipe)", file=name)
    return OutputError(f"cannot write output: {exc.strerror or exc}", file=name)


class _Target:
    """A destination: its temporary file (None for a stream), the stream to it, whether
    it replaces an existing file, whether someone else writes the file by its name."""

    def __init__(self, dest: str, tmp: str | None, stream: IO, replace: bool):
        self.dest, self.tmp, self.stream, self.replace = dest, tmp, stream, replace
        self.external = False


class Outputs:
    """The destinations of one command (see the module docstring).

    inputs: the paths the command reads (``"-"`` = standard input, checked by what it is
    redirected from). overwrite: replace existing regular files. Use as a context
    manager; :meth:`add` each destination before the work starts (every check and every
    temporary file happens there), write, and the block's normal end renames them all.
    """

    def __init__(self, *, overwrite: bool, inputs=()):
        self.overwrite = overwrite
        self._inputs: list[tuple[str, str, tuple[int, int] | None]] = []
        for p in inputs:
            if p is None:
                continue
            if str(p) == "-":
                self._inputs.append(("<stdin>", "", _fd_identity(0)))
            else:
                self._inputs.append((str(p), *_identity(str(p))))
        self._targets: list[_Target] = []
        self._seen: list[tuple[str, str, tuple[int, int] | None]] = []

    def __enter__(self) -> "Outputs":
        return self

    def __exit__(self, etype, exc, tb):
        if etype is None:
            self.commit()
        else:
            self.discard()
        return False

    # ---------------------------------------------------------------- destinations

    def _refuse_inputs_and_repeats(self, name: str, real: str, ident) -> None:
        for what, r, i in self._inputs:
            if (ident is not None and ident == i) or (r and r == real):
                raise OutputError(f"is the file {shown(what)} this command reads; not written",
                                  file=name)
        for other, r, i in self._seen:
            if (ident is not None and ident == i) or r == real:
                raise OutputError(f"is the same file as the output {shown(other)}", file=name)
        self._seen.append((name, real, ident))

    def add(self, dest: str | Path, *, binary: bool) -> IO:
        """Check ``dest`` and return the stream to write it with (binary ``"wb"``, or text
        UTF-8 with ``\\n`` line ends)."""
        name = str(dest)
        if name == "-":
            return self._add_stdout(binary)
        try:
            lst = os.lstat(name)
        except FileNotFoundError:
            lst = None
        except OSError as exc:
            raise OutputError(f"cannot use output: {exc.strerror}", file=name) from None
        real, ident = _identity(name)
        self._refuse_inputs_and_repeats(name, real, ident)
        st = None
        if lst is not None:
            try:
                st = os.stat(name)
            except OSError:
                raise OutputError("is a symbolic link to a missing file; not replaced",
                                  file=name) from None
        if st is not None and (stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode)):
            return self._add_stream(name, binary)
        if st is not None:
            self._refuse_existing(name, lst, st)
        return self._add_file(name, binary, replace=st is not None)

    def reserve(self, dest: str | Path) -> str:
        """Check ``dest`` like :meth:`add`, for a writer that opens the file itself: the
        name to give it (a temporary file, or ``dest`` itself when it is a stream)."""
        if str(dest) == "-":
            self.add(dest, binary=False)
            return "-"
        self.add(dest, binary=True)
        t = self._targets[-1]
        t.stream.close()
        if t.tmp is None:
            self._targets.pop()
            return str(dest)
        t.external = True
        return t.tmp

    def _refuse_existing(self, name: str, lst, st) -> None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError("is a directory", file=name)
        if not stat.S_ISREG(st.st_mode):
            raise OutputError("is not a regular file (a block device or a socket); not written",
                              file=name)
        if not self.overwrite:
            raise OutputError("exists; use --overwrite", file=name)
        if stat.S_ISLNK(lst.st_mode):
            raise OutputError(f"is a symbolic link to {shown(os.path.realpath(name))}; not "
                              "replaced (write to that file itself)", file=name)

    def _add_stdout(self, binary: bool) -> IO:
        out = sys.stdout
        if out is None or getattr(out, "closed", False):
            raise OutputError("standard output is closed", file=STDOUT_NAME)
        self._refuse_inputs_and_repeats(STDOUT_NAME, "", _fd_identity(1) if _is_fd1(out) else None)
        stream = out.buffer if binary else out
        self._targets.append(_Target(STDOUT_NAME, None, stream, False))
        return _Guarded(stream, STDOUT_NAME)

    def _add_stream(self, name: str, binary: bool) -> IO:
        try:
            stream = open(name, "wb" if binary else "w", **({} if binary else
                                                             {"encoding": "utf-8", "newline": ""}))
        except OSError as exc:
            raise OutputError(f"cannot open output: {exc.strerror}", file=name) from None
        self._targets.append(_Target(name, None, stream, False))
        return _Guarded(stream, name)

    def _add_file(self, name: str, binary: bool, *, replace: bool) -> IO:
        path = Path(name)
        try:
            with _making_temporary():
                fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                           dir=path.parent)
                _PENDING.add(tmp)
        except OSError as exc:
            raise OutputError(f"cannot create output: {exc.strerror}", file=name) from None
        try:
            os.fchmod(fd, 0o666 & ~_umask())
            stream = (os.fdopen(fd, "wb") if binary else
                      os.fdopen(fd, "w", encoding="utf-8", newline=""))
        except BaseException:
            os.close(fd)
            _remove(tmp)
            raise
        self._targets.append(_Target(name, tmp, stream, replace))
        return _Guarded(stream, name)

    # ---------------------------------------------------------------- the end

    def discard(self) -> None:
        """Remove every temporary file; close the streams."""
        for t in self._targets:
            with contextlib.suppress(Exception):
                if t.tmp is not None:
                    t.stream.close()
            if t.tmp is not None:
                _remove(t.tmp)
        self._targets = []

    def commit(self) -> None:
        """Flush everything, then rename every temporary file onto its destination; if one
        rename fails, the destinations already renamed are taken back."""
        try:
            for t in self._targets:
                _finish(t)
        except BaseException:
            self.discard()
            raise
        done: list[tuple[_Target, str | None]] = []
        try:
            for t in self._targets:
                if t.tmp is not None:
                    done.append((t, _commit(t, overwrite=self.overwrite)))
                    _PENDING.discard(t.tmp)
        except BaseException:
            for t, backup in done:
                _undo(t, backup)
            self.discard()
            raise
        for t, backup in done:
            if backup is not None:
                _remove(backup)
            _fsync_dir(Path(t.dest).parent)
        self._targets = []


def _is_fd1(out) -> bool:
    try:
        return out.fileno() == 1
    except (AttributeError, OSError, ValueError):
        return False


def _finish(t: _Target) -> None:
    try:
        if t.external:
            fd = os.open(t.tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            return
        t.stream.flush()
        if t.tmp is not None:
            os.fsync(t.stream.fileno())
            t.stream.close()
        elif t.dest != STDOUT_NAME:
            t.stream.close()
    except OSError as exc:
        raise write_error(exc, t.dest) from None


def _commit(t: _Target, *, overwrite: bool) -> str | None:
    """Move ``t.tmp`` to ``t.dest``; return the backup of a replaced file (a hard link to
    it, for taking the rename back), if any. Without ``overwrite`` never clobber a file
    that appeared meanwhile (a hard link, which fails if the name exists)."""
    name, tmp = t.dest, t.tmp
    try:
        if overwrite and os.path.lexists(name):
            backup = tmp + ".old"
            try:
                os.link(name, backup)
            except OSError:
                backup = None
            os.replace(tmp, name)
            return backup
        try:
            os.link(tmp, name)
        except FileExistsError:
            raise OutputError("exists; use --overwrite", file=name) from None
        except OSError as exc:
            if exc.errno == errno.ENOENT:
                raise
            if os.path.lexists(name):     # no hard links here (FAT, some network file systems)
                raise OutputError("exists; use --overwrite", file=name) from None
            os.replace(tmp, name)
        else:
            _remove(tmp)
        t.replace = False
        return None
    except OSError as exc:
        raise OutputError(f"cannot write output: {exc.strerror}", file=name) from None


def _undo(t: _Target, backup: str | None) -> None:
    with contextlib.suppress(OSError):
        if backup is not None:
            os.replace(backup, t.dest)
        elif not t.replace:
            os.unlink(t.dest)


@contextlib.contextmanager
def atomic_output(dest: str | Path, *, overwrite: bool, binary: bool, inputs=()) -> Iterator[IO]:
    """One destination: a stream that becomes ``dest`` when the block exits without an
    exception (``"-"`` = standard output). See :class:`Outputs`."""
    with Outputs(overwrite=overwrite, inputs=inputs) as outs:
        yield outs.add(dest, binary=binary)


@contextlib.contextmanager
def temporary_dir() -> Iterator[str]:
    """A private directory for files made before they are written as outputs; removed on
    the way out, and by :func:`remove_pending`."""
    with _making_temporary():
        tmp = tempfile.mkdtemp(prefix="cdpr-plan.")
        _PENDING.add(tmp)
    try:
        yield tmp
    finally:
        _remove(tmp)


def _remove(tmp: str) -> None:
    _PENDING.discard(tmp)
    if os.path.isdir(tmp) and not os.path.islink(tmp):
        shutil.rmtree(tmp, ignore_errors=True)
        return
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable; best effort (not every platform can open a directory)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
