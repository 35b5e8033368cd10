"""Write an output file all at once or not at all.

``atomic_output`` writes to a hidden temporary file beside the destination
(``.NAME.XXXXXXXX.tmp``), fsyncs it and renames it over the destination only when the
``with`` block finishes normally. On any exception, KeyboardInterrupt included, the
temporary file is removed and an existing destination is left untouched, so an interrupted
run leaves nothing behind. ``"-"`` means standard output: written directly, no temporary.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import IO, Iterator

from ..errors import OutputError

_PENDING: set[str] = set()    # temporary files not yet renamed or removed


def remove_pending() -> None:
    """Remove every temporary file still open, for a process ending without unwinding
    (the CLI's interrupt handler when a KeyboardInterrupt cannot be raised)."""
    for tmp in list(_PENDING):
        _remove(tmp)


@contextlib.contextmanager
def atomic_output(dest: str | Path, *, overwrite: bool, binary: bool) -> Iterator[IO]:
    """Yield a stream that becomes ``dest`` when the block exits without an exception.

    dest: a path, or ``"-"`` for stdout (``sys.stdout.buffer`` if ``binary`` else
    ``sys.stdout``). overwrite: replace an existing ``dest``; without it an existing file is
    an :class:`OutputError` raised before anything is written. binary: ``"wb"`` or text
    ``"w"`` (UTF-8, ``\\n`` line ends). The file gets the usual permissions (0666 minus the
    umask), not the temporary file's 0600.
    """
    if str(dest) == "-":
        stream = sys.stdout.buffer if binary else sys.stdout
        yield stream
        stream.flush()
        return
    path = Path(dest)
    name = str(dest)
    if path.is_dir():
        raise OutputError("is a directory", file=name)
    if not overwrite and (path.exists() or path.is_symlink()):
        raise OutputError("exists; use --overwrite", file=name)
    directory = path.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(f"cannot create output: {exc.strerror}", file=name) from None
    _PENDING.add(tmp)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        if binary:
            stream = os.fdopen(fd, "wb")
        else:
            stream = os.fdopen(fd, "w", encoding="utf-8", newline="")
    except BaseException:
        os.close(fd)
        _remove(tmp)
        raise
    try:
        with stream:
            yield stream
            try:
                stream.flush()
                os.fsync(stream.fileno())
            except OSError as exc:
                raise OutputError(f"cannot write output: {exc.strerror}", file=name) from None
        _commit(tmp, path, overwrite=overwrite, name=name)
        _PENDING.discard(tmp)
    except BaseException:
        _remove(tmp)
        raise
    _fsync_dir(directory)


def _commit(tmp: str, path: Path, *, overwrite: bool, name: str) -> None:
    """Move ``tmp`` to ``path``; without ``overwrite`` never clobber a file that appeared
    meanwhile (hard link, which fails if the name exists, where the file system has them)."""
    try:
        if overwrite:
            os.replace(tmp, path)
            return
        try:
            os.link(tmp, path)
        except FileExistsError:
            raise OutputError("exists; use --overwrite", file=name) from None
        except OSError:             # no hard links here (FAT, some network file systems)
            if path.exists():
                raise OutputError("exists; use --overwrite", file=name) from None
            os.replace(tmp, path)
        else:
            _remove(tmp)
    except OSError as exc:
        raise OutputError(f"cannot write output: {exc.strerror}", file=name) from None


def _remove(tmp: str) -> None:
    _PENDING.discard(tmp)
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
