"""The Laplacian eigenbasis of a mesh as an object.

Projection, reconstruction, truncation, and its file format (what the cache
and ``eigen -o`` write).

The basis holds the pairs of ``L phi = lambda M phi`` (DESIGN.md sections 3
and 5): ``L`` positive semi-definite (cotangent or uniform), ``M`` the lumped
mass matrix (identity for the uniform Laplacian), eigenvalues ascending from
0, eigenvectors M-orthonormal (``Phi^T M Phi = I``).  Projection uses the
mass-matrix inner product, ``X = Phi^T M V``, never the plain transpose.
:func:`spectral_relief.spectral.compute.compute_basis` computes one.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError

__all__ = ["SpectralBasis", "mesh_hash", "FORMAT_VERSION"]

FORMAT_VERSION = 1


def mesh_hash(V: np.ndarray, F: np.ndarray) -> str:
    """Return the SHA-256 of the mesh content, the same value as :meth:`Mesh.content_hash`.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    str
        The hex digest.
    """
    from ..mesh import Mesh

    return Mesh(V, F).content_hash()


def _frozen(a) -> np.ndarray:
    """Return a read-only float64 array holding ``a``.

    Read-only input is kept as it is (views of a basis share its memory),
    anything writable is copied first, so a basis never aliases an array its
    caller can still change.
    """
    arr = np.asarray(a, dtype=np.float64)
    if arr.flags.writeable:
        arr = arr.copy()
        arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SpectralBasis:
    """The lowest ``k`` eigenpairs of ``L phi = lambda M phi`` on one mesh.

    Built once (costly), used many times: projection, reconstruction,
    filtering, reduced solves.  Arrays are read-only.

    Attributes
    ----------
    eigenvalues : (k,) float array
        Ascending, ``>= 0`` up to round-off.
    eigenvectors : (n, k) float array
        M-orthonormal columns (``Phi^T M Phi = I``), canonical signs.
    mass : (n, n) sparse matrix
        The mass matrix used (identity for the uniform Laplacian).
    laplacian_kind : str
        ``"cotan"`` or ``"uniform"``.
    mesh_hash : str
        SHA-256 of the mesh content (:meth:`Mesh.content_hash`).
    info : dict
        How the basis was computed (method, sigma, tol, seed, seconds, ...).
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    mass: sp.spmatrix
    laplacian_kind: str
    mesh_hash: str
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        lam = _frozen(self.eigenvalues).reshape(-1)
        phi = _frozen(self.eigenvectors)
        if phi.ndim != 2 or phi.shape[1] != lam.size:
            raise ParameterError(
                f"eigenvectors must have shape (n, {lam.size}), got {phi.shape}")
        mass = sp.csr_matrix(self.mass)
        if mass.shape != (phi.shape[0], phi.shape[0]):
            raise ParameterError(f"mass must be ({phi.shape[0]}, {phi.shape[0]}), got {mass.shape}")
        lam.setflags(write=False)
        phi.setflags(write=False)
        object.__setattr__(self, "eigenvalues", lam)
        object.__setattr__(self, "eigenvectors", phi)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "info", dict(self.info))

    # -- sizes -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of vertices."""
        return int(self.eigenvectors.shape[0])

    @property
    def k(self) -> int:
        """Number of eigenpairs."""
        return int(self.eigenvalues.size)

    def __repr__(self) -> str:
        return (f"<SpectralBasis {self.laplacian_kind}: {self.k} pairs on {self.n} vertices, "
                f"lambda in [{self.eigenvalues[0]:.4g}, {self.eigenvalues[-1]:.4g}]>")

    # -- projection --------------------------------------------------------
    def project(self, X) -> np.ndarray:
        """Spectral coefficients ``Phi^T M X`` of a per-vertex signal.

        Parameters
        ----------
        X : (n,) or (n, d) float array
            Coordinates or any per-vertex signal.

        Returns
        -------
        (k,) or (k, d) float array
        """
        X = self._signal(X)
        return self.eigenvectors.T @ (self.mass @ X)

    def reconstruct(self, coeffs) -> np.ndarray:
        """Signal ``Phi @ coeffs`` from spectral coefficients.

        Parameters
        ----------
        coeffs : (j,) or (j, d) float array, j <= k
            The first ``j`` coefficients (missing ones count as zero).

        Returns
        -------
        (n,) or (n, d) float array

        Raises
        ------
        ParameterError
            When ``j > k``.
        """
        c = np.asarray(coeffs, dtype=np.float64)
        j = c.shape[0]
        if j > self.k:
            raise ParameterError(f"coeffs has {j} rows but the basis has only {self.k} pairs")
        return self.eigenvectors[:, :j] @ c

    def energy_spectrum(self, X) -> np.ndarray:
        """Energy per frequency and coordinate: squared coefficients ``(Phi^T M X)**2``.

        Parameters
        ----------
        X : (n,) or (n, d) float array
            A signal on the vertices.

        Returns
        -------
        (k,) or (k, d) float array
            Summed over frequencies this is the M-norm of the part of ``X``
            that the basis holds (Parseval).
        """
        return self.project(X) ** 2

    def truncate(self, m: int) -> "SpectralBasis":
        """Return the basis of the lowest ``m`` pairs (a view, no copy of the mass).

        Parameters
        ----------
        m : int
            Number of pairs kept, ``1 <= m <= k``.

        Returns
        -------
        SpectralBasis
            The first ``m`` eigenpairs, sharing this basis's arrays; its
            ``info`` records ``truncated_from``.

        Raises
        ------
        ParameterError
            When ``m`` is outside ``[1, k]``.
        """
        if not 1 <= m <= self.k:
            raise ParameterError(f"m must be in [1, {self.k}], got {m}")
        return SpectralBasis(self.eigenvalues[:m], self.eigenvectors[:, :m], self.mass,
                             self.laplacian_kind, self.mesh_hash,
                             {**self.info, "truncated_from": self.k})

    def _signal(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.shape[0] != self.n:
            raise ParameterError(f"signal has {X.shape[0]} rows but the mesh has {self.n} vertices")
        if not np.all(np.isfinite(X)):
            raise ParameterError("signal has NaN or infinite values")
        return X

    # -- files ---------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the basis to a ``.npz`` file atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            The path written.
        """
        from ..meshio.io import atomic_path

        path = Path(path)
        mass = self.mass.tocsr()
        meta = {"format": FORMAT_VERSION, "laplacian_kind": self.laplacian_kind,
                "mesh_hash": self.mesh_hash, "info": _jsonable(self.info)}
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, eigenvalues=self.eigenvalues, eigenvectors=self.eigenvectors,
                         mass_data=mass.data, mass_indices=mass.indices, mass_indptr=mass.indptr,
                         meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        return path

    @classmethod
    def load(cls, path) -> "SpectralBasis":
        """Read a basis written by :meth:`save`.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        SpectralBasis

        Raises
        ------
        ParameterError
            When the file is missing, unreadable or not a basis file.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode())
                lam = z["eigenvalues"]
                phi = z["eigenvectors"]
                n = phi.shape[0]
                mass = sp.csr_matrix((z["mass_data"], z["mass_indices"], z["mass_indptr"]),
                                     shape=(n, n))
            if meta.get("format") != FORMAT_VERSION:
                raise ParameterError(f"{path}: basis format {meta.get('format')} is not supported "
                                     f"(expected {FORMAT_VERSION}); recompute it")
            return cls(lam, phi, mass, meta["laplacian_kind"], meta["mesh_hash"],
                       meta.get("info", {}))
        except ParameterError:
            raise
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ParameterError(f"{path}: not a readable spectral basis file ({exc})") from exc


def _jsonable(obj):
    """``info`` as JSON types (numpy scalars become Python numbers)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


# ---------------------------------------------------------------------------
# Computing a basis


