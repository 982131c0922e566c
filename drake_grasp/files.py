"""Atomic file output: a reader (or a resumed job) never sees a half-written file.

Everything is written to a temporary file in the destination's folder and then moved over the
final name with ``os.replace``, which is atomic on POSIX and Windows.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temporary path to write; on success it replaces ``path``, on error it is removed.

    The temporary name keeps the destination's suffix, so writers that pick a format from the
    suffix (matplotlib's ``savefig``, trimesh's ``export``) behave as for ``path``. Missing
    folders are created.

    Example::

        with atomic_output("plots/roc.png") as temporary:
            figure.savefig(temporary)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix
    )
    os.close(descriptor)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o644)  # mkstemp creates files readable by the owner only
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | os.PathLike, payload: bytes) -> Path:
    """Writes ``payload`` to ``path`` atomically; returns the path."""
    with atomic_output(path) as temporary:
        temporary.write_bytes(payload)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Writes UTF-8 ``text`` to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


LOCK_FILE_NAME = ".drake_grasp.lock"


class FolderInUseError(RuntimeError):
    """Another process holds the lock of an output folder (see :func:`folder_lock`)."""


def writable_folder(path: str | os.PathLike, *, flag: str) -> Path:
    """Creates the output folder ``path`` if needed and checks that files can be written in it.

    Checked before any work, so that a long build or report never fails at its first write.

    Args:
        path: the folder.
        flag: how the user named it (e.g. "--out"), for the message.

    Returns:
        The folder.

    Raises:
        NotADirectoryError: ``path`` (or a parent) is an existing file.
        PermissionError: the folder cannot be created or written (naming it and the fix).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{flag} {str(path)!r} is a file, not a folder; name a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        # Trying is the only reliable test (os.access says yes to root on read-only mounts).
        with tempfile.TemporaryFile(dir=path):
            pass
    except (NotADirectoryError, FileExistsError) as error:
        raise NotADirectoryError(
            f"{flag} {str(path)!r}: a parent of it is a file ({error.strerror}); name a folder"
        ) from error
    except OSError as error:
        raise PermissionError(
            f"{flag} {str(path)!r} cannot be written ({error.strerror}); choose a folder you "
            "can write to"
        ) from error
    return path


def writable_file(path: str | os.PathLike, *, flag: str) -> Path:
    """Checks, before any work, that the file ``path`` can be written (its folder is created).

    Raises:
        IsADirectoryError: ``path`` is a folder.
        NotADirectoryError, PermissionError: its folder cannot be created or written.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{flag} {str(path)!r} is a folder; name a file inside it")
    writable_folder(path.parent if str(path.parent) else Path("."), flag=f"{flag} folder")
    return path


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, *, what: str = "drake-grasp") -> Iterator[Path]:
    """Holds an exclusive lock on an output folder: a second writer fails at once.

    The lock is ``flock`` on ``folder/.drake_grasp.lock``, which holds the holder's PID. The
    kernel releases it when the holder exits, however it exits, so no stale lock survives a
    crash; the file itself stays (removing it would let a third writer lock a new file while
    the second still holds the old one).

    Args:
        folder: an existing folder.
        what: what holds the lock (e.g. "build"), written into the lock file.

    Yields:
        The lock file.

    Raises:
        FolderInUseError: another process holds the folder (naming it and that PID).
    """
    import fcntl

    path = Path(folder) / LOCK_FILE_NAME
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 200, 0).decode(errors="replace").strip() or "unknown"
            raise FolderInUseError(
                f"folder '{folder}' is in use by another drake-grasp process ({holder}); wait "
                "for it to finish or choose another folder"
            ) from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{what}, PID {os.getpid()}".encode(), 0)
        yield path
    finally:
        os.close(descriptor)  # releases the lock
