"""The package's exception hierarchy.

Every error that the package raises on purpose derives from
:class:`SpectralReliefError`, so a caller can catch one type.  The command
line turns these into a one-line message and exit code 1 (2 for
:class:`ParameterError`: bad parameters count as bad usage).
"""

from __future__ import annotations

__all__ = [
    "SpectralReliefError",
    "MeshError",
    "MeshFileError",
    "ParameterError",
    "SolverError",
    "RenderError",
    "DependencyError",
    "MemoryLimitError",
]


class SpectralReliefError(Exception):
    """Base class of every error raised on purpose by spectral_relief."""


class MeshError(SpectralReliefError, ValueError):
    """A mesh is invalid.

    Bad shape, dtype, index range, non-finite coordinates, or a topology that
    the operation cannot handle.
    """


class MeshFileError(MeshError, OSError):
    """A mesh file is missing, unreadable, of an unknown format or holds no mesh."""


class ParameterError(SpectralReliefError, ValueError):
    """A parameter is out of its valid range or inconsistent with the others."""


class SolverError(SpectralReliefError, RuntimeError):
    """A numerical solve failed (singular system, no convergence, ...).

    ``partial`` carries whatever the solver did find, when it found anything
    (scipy's ``ArpackNoConvergence`` is the model).
    """

    def __init__(self, message: str, *, partial=None):
        super().__init__(message)
        self.partial = partial


class RenderError(SpectralReliefError, RuntimeError):
    """Rendering is unavailable or the native renderer failed."""


class DependencyError(SpectralReliefError, ImportError):
    """An optional dependency needed for this operation is not installed."""


class MemoryLimitError(SpectralReliefError, MemoryError):
    """A run would need more memory than the machine (or the worker's limit) has.

    Raised before the allocation, with the estimate and what is available.
    """
