"""Checks of output paths, made before any work (issue 17, case 4).

A command used to find out that ``-o missing/folder/out.ply`` cannot be
written only after the whole computation.  :func:`check_output` is called by
every command for each of its outputs before it loads the mesh, and by the
batch job validation for the output folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ParameterError

__all__ = ["check_output", "check_outputs", "check_output_folder", "MESH_EXTS", "IMAGE_EXTS"]

MESH_EXTS = (".obj", ".ply", ".stl", ".off")
IMAGE_EXTS = (".png",)


def check_output(path, exts, *, option: str = "-o") -> Path:
    """Raise ParameterError unless ``path`` can be written as one of ``exts``.

    Parameters
    ----------
    path : str or path-like
        The output file.
    exts : sequence of str
        Known extensions, with the dot (``(".ply", ".obj")``).
    option : str
        The option that named the path, for the message.

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    ParameterError
        Unknown extension, a missing folder, a folder that is not writable,
        or a path that is a folder.
    """
    p = Path(path)
    if p.suffix.lower() not in tuple(e.lower() for e in exts):
        shown = f"'{p.suffix}'" if p.suffix else "no extension"
        raise ParameterError(f"{option} {p}: unknown output format ({shown}); use one of "
                             + ", ".join(exts))
    if p.is_dir():
        raise ParameterError(f"{option} {p}: is a folder; give a file name")
    check_output_folder(p.parent if str(p.parent) else Path("."), option=f"{option} {p}")
    return p


def check_outputs(*specs) -> None:
    """Run :func:`check_output` for each ``(option, path, exts)``; skip ``None`` paths.

    Parameters
    ----------
    *specs : tuple of (str, path or None, sequence of str)
        The option name, the output path and its allowed extensions.
    """
    for option, path, exts in specs:
        if path is not None:
            check_output(path, exts, option=option)


def check_output_folder(folder, *, option: str, create: bool = False) -> Path:
    """Check that an output folder exists (or can be created) and is writable.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder.
    option : str
        The option that named it, for messages.
    create : bool
        The folder may be missing if its nearest existing ancestor is writable.

    Returns
    -------
    pathlib.Path
        ``folder`` as a path.

    Raises
    ------
    ParameterError
        When the folder (or, with ``create``, its nearest existing ancestor)
        does not exist, is not a folder or is not writable.
    """
    f = Path(folder)
    probe = f
    if create:
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
    if not probe.exists():
        raise ParameterError(f"{option}: the folder {f} does not exist; create it first")
    if not probe.is_dir():
        raise ParameterError(f"{option}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ParameterError(f"{option}: the folder {probe} is not writable")
    return f
