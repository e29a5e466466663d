"""Writing a file atomically: a reader sees the old file or the whole new one, never a part.

The bytes go to a temporary file in the destination's folder (a name unique to the
process, from :func:`tempfile.mkstemp`, so parallel writers never share one), are flushed
to disk (``fsync``) and then renamed onto the final name with :func:`os.replace`, which is
atomic on POSIX and Windows. On any exception, an interrupt (``KeyboardInterrupt``)
included, the temporary file is removed and the destination is left as it was.

>>> import os, tempfile
>>> path = os.path.join(tempfile.mkdtemp(), "a.txt")
>>> with atomic_open(path, "w") as f:
...     _ = f.write("whole")
>>> open(path).read(), sorted(os.listdir(os.path.dirname(path)))
('whole', ['a.txt'])
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_open", "atomic_path", "new_temp", "publish", "discard", "fsync_file",
           "TEMP_SUFFIX"]

TEMP_SUFFIX = ".tmp"
"""Temporary files are named ``.<final name>.<random>.tmp<final suffix>`` (hidden, and
with the final suffix so that writers which look at the extension see the right one)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def new_temp(path) -> Path:
    """Create an empty temporary file beside ``path`` (same folder, a name no other process
    gets) and return its path. The caller writes it and then calls :func:`publish` or
    :func:`discard`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                               suffix=TEMP_SUFFIX + path.suffix)
    os.close(fd)
    return Path(tmp)


def fsync_file(path) -> None:
    """Flush the file at ``path`` to disk."""
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def _fsync_dir(folder) -> None:
    """Flush a folder's entries (the rename) to disk, where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - Windows cannot open a folder
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse it
        pass
    finally:
        os.close(fd)


def publish(tmp, path, *, sync: bool = True) -> None:
    """Rename the written temporary file ``tmp`` onto ``path`` (atomically), with the
    permissions a newly created file would get (``mkstemp`` makes it private)."""
    os.chmod(tmp, 0o666 & ~_umask())
    if sync:
        fsync_file(tmp)
    os.replace(tmp, path)
    if sync:
        _fsync_dir(Path(path).parent)


def discard(tmp) -> None:
    """Remove a temporary file (no error if it is already gone)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for a writer that wants a file name; after the
    block the file is flushed and renamed onto ``path``. On any exception (also an
    interrupt) it is removed and ``path`` is untouched."""
    tmp = new_temp(path)
    try:
        yield tmp
        publish(tmp, path)
    except BaseException:
        discard(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", **kwargs):
    """``open(path, mode)`` that writes atomically (see the module's docstring). ``mode``
    is a writing mode ("w", "wb", "w+b", ...); kwargs go to :func:`open`."""
    if not mode.startswith("w"):
        raise ValueError(f"atomic_open: expected a writing mode ('w', 'wb', ...), got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f
        f.flush()
        os.fsync(f.fileno())
