"""The Laplacian eigenbasis of a mesh and what is built on it.

``basis`` computes and caches the lowest eigenpairs (``compute_basis``) and
checks them; ``eigensolve`` chooses among the eigensolvers (dense, ARPACK,
the block Krylov method of ``block``, whose BLAS and thread kernels live in
``kernels``); ``subspace`` holds a truncated basis and its Ritz steps;
``prolongation`` lifts a basis computed on a decimated proxy to the full
mesh; ``filters`` smooths coordinates by transfer functions of the spectrum.
"""

from .basis import SpectralBasis
from .compute import compute_basis
from .filters import smooth

__all__ = ["SpectralBasis", "compute_basis", "smooth"]
