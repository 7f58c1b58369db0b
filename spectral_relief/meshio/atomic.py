"""Atomic writes: every output of the package is written to a temporary file, then renamed.

:func:`atomic_path` yields a temporary path beside the target; on success the
file is renamed over the target (with the permissions a direct write would
have given it), on any exception it is removed, so an interrupted run leaves
no half-written result.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Literal

from ..errors import MeshFileError

__all__ = ["atomic_path"]


def atomic_path(path) -> "_AtomicPath":
    """Return a context manager yielding a temporary path next to ``path``.

    Write to the yielded path; on success it is renamed over ``path``, on any
    exception it is removed, so ``path`` is either untouched or complete.
    The temporary name keeps the extension, for writers that choose the
    format by extension.

    Parameters
    ----------
    path : str or os.PathLike
        The final file.

    Returns
    -------
    context manager
        Its ``__enter__`` makes a private temporary folder beside ``path`` and
        returns the temporary file's :class:`~pathlib.Path` in it.

    Raises
    ------
    MeshFileError
        On entering, when the folder of ``path`` does not exist.
    """
    return _AtomicPath(Path(path))



class _AtomicPath:
    # The temporary file lives in a fresh hidden folder beside the target and
    # has the target's own name: writers that record the file name inside the
    # file (MeshLab's OBJ header does) then write the same bytes as a direct
    # write would.
    def __init__(self, target: Path):
        self.target = target

    def __enter__(self) -> Path:
        folder = self.target.parent if str(self.target.parent) else Path(".")
        if not folder.is_dir():
            raise MeshFileError(f"{self.target}: the folder {folder} does not exist")
        self.tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".tmp",
                                            dir=folder))
        self.tmp = self.tmpdir / self.target.name
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> Literal[False]:
        try:
            if exc_type is None:
                os.chmod(self.tmp, 0o666 & ~_umask())
                os.replace(self.tmp, self.target)
        finally:
            self.tmp.unlink(missing_ok=True)
            try:
                self.tmpdir.rmdir()
            except OSError:
                pass
        return False



def _umask() -> int:
    """Read the process umask without changing it.

    ``os.umask`` would set it, process-wide, for a moment that other threads
    could write files in.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return _UMASK_AT_IMPORT



def _read_umask_once() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask



_UMASK_AT_IMPORT = _read_umask_once()
