"""Atomic, checked file output shared by the plotting module and the command line.

A file is first written to a temporary name in the directory it will live in, flushed to
disk, and then renamed over the destination with :func:`os.replace`, which is atomic on
POSIX and Windows.  A failure at any point (a full disk, an exception while rendering, an
interrupt) leaves the destination untouched and removes the temporary file, so a reader
never sees a partial output file (CONVENTIONS.md, "Bad input").
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Collection, Sequence
from pathlib import Path

__all__ = ["FIGURE_FORMATS", "check_output_path", "write_bytes_atomic"]

#: Extensions of the figure files the plotting module and the CLI write.
FIGURE_FORMATS = ("png", "svg", "pdf")

MSG_UNSUPPORTED_SUFFIX = (
    "output file {path!r} has unsupported extension {suffix!r}; use one of {allowed}."
)
MSG_NO_DIRECTORY = "output directory {directory!r} does not exist."
MSG_NOT_A_DIRECTORY = "output directory {directory!r} is not a directory."
MSG_NOT_WRITABLE = "output directory {directory!r} is not writable."
MSG_IS_DIRECTORY = "output path {path!r} is a directory, not a file."


def check_output_path(path: str | os.PathLike[str], suffixes: Collection[str]) -> Path:
    """Check, before any work is done, that ``path`` can be written.

    Parameters
    ----------
    path : str or path-like
        The file to be written.
    suffixes : collection of str
        Allowed lower-case extensions without the dot, e.g. ``{"png", "svg", "pdf"}``.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ValueError
        If the extension is not allowed, the parent directory does not exist or is not
        writable, or ``path`` names a directory.
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in suffixes:
        allowed = ", ".join(f".{s}" for s in sorted(suffixes))
        raise ValueError(
            MSG_UNSUPPORTED_SUFFIX.format(path=str(path), suffix=path.suffix, allowed=allowed)
        )
    directory = path.parent
    if not directory.exists():
        raise ValueError(MSG_NO_DIRECTORY.format(directory=str(directory)))
    if not directory.is_dir():
        raise ValueError(MSG_NOT_A_DIRECTORY.format(directory=str(directory)))
    if not os.access(directory, os.W_OK | os.X_OK):
        raise ValueError(MSG_NOT_WRITABLE.format(directory=str(directory)))
    if path.is_dir():
        raise ValueError(MSG_IS_DIRECTORY.format(path=str(path)))
    return path


def _new_file_mode(path: Path) -> int:
    """Permissions for the finished file: the old file's, or ``0o666`` minus the umask."""
    with contextlib.suppress(OSError):
        return path.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _staged(path: Path, data: bytes) -> str:
    """``data`` in a new temporary file beside ``path`` (with ``path``'s future mode); its
    name.  An ``OSError`` names ``path``, not the temporary file."""
    try:
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as error:
        raise OSError(error.errno, error.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, _new_file_mode(path))
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        if isinstance(error, OSError):
            raise OSError(error.errno, error.strerror, str(path)) from None
        raise
    return tmp_name


def write_files_atomic(files: Sequence[tuple[str | os.PathLike[str], bytes]]) -> list[Path]:
    """Write several files all or nothing: each is staged in a temporary file beside its
    destination, and only when every one is staged are they renamed into place.

    A failure while staging (a missing or read-only directory, a full disk) leaves every
    destination unchanged and no temporary file behind; the ``OSError`` names the
    destination.  (The renames themselves are atomic one by one.)
    """
    paths = [Path(path) for path, _ in files]
    staged: list[str] = []
    try:
        for path, (_, data) in zip(paths, files, strict=True):
            staged.append(_staged(path, data))
        for tmp_name, path in zip(staged, paths, strict=True):
            os.replace(tmp_name, path)
    except BaseException:
        for tmp_name in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp_name)
        raise
    return paths


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same directory, then rename).

    Parameters
    ----------
    path : str or path-like
        Destination; an existing file is replaced, keeping its permissions.
    data : bytes

    Returns
    -------
    Path
        The destination.

    Raises
    ------
    OSError
        If the temporary file cannot be created, written or renamed; the destination is
        then unchanged and no temporary file is left behind.
    """
    return write_files_atomic([(path, data)])[0]
