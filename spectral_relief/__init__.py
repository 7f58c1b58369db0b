"""spectral_relief: high reliefs, bas reliefs and spectral processing of meshes.

The top-level namespace stays light: heavy dependencies (pymeshlab, open3d)
are imported only by the modules that use them, when they are used.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import (  # noqa: E402
    DependencyError,
    MeshError,
    MeshFileError,
    ParameterError,
    RenderError,
    SolverError,
    SpectralReliefError,
)
from .mesh import Mesh  # noqa: E402


def load(path, **kwargs):
    """Load a mesh file; see :func:`spectral_relief.meshio.io.load`.

    Parameters
    ----------
    path : str or os.PathLike
        The mesh file.
    **kwargs
        Passed on to :func:`spectral_relief.meshio.io.load`.

    Returns
    -------
    Mesh
        The mesh read.
    """
    from .meshio.io import load as _load

    return _load(path, **kwargs)


def save(mesh, path, **kwargs):
    """Save a mesh atomically; see :func:`spectral_relief.meshio.io.save`.

    Parameters
    ----------
    mesh : Mesh or tuple of (V, F)
        The mesh to write.
    path : str or os.PathLike
        The output file; its extension gives the format.
    **kwargs
        Passed on to :func:`spectral_relief.meshio.io.save`.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from .meshio.io import save as _save

    return _save(mesh, path, **kwargs)


__all__ = [
    "__version__",
    "Mesh",
    "load",
    "save",
    "SpectralReliefError",
    "MeshError",
    "MeshFileError",
    "ParameterError",
    "SolverError",
    "RenderError",
    "DependencyError",
]
