"""Sparse operators on meshes and their factorisations.

``laplacian`` builds the uniform and cotangent Laplacians (positive
semi-definite) and the lumped mass matrix; ``solve`` factors them once and
solves constrained problems many times (``backends`` hides CHOLMOD and
SuperLU behind one :class:`~spectral_relief.operators.backends.Factor`);
``memory`` estimates what a command will allocate before it starts.
"""

from .laplacian import cotangent_laplacian, mass_matrix, uniform_laplacian
from .solve import ConstrainedSolver, Factor, factorize

__all__ = ["cotangent_laplacian", "uniform_laplacian", "mass_matrix", "ConstrainedSolver",
           "Factor", "factorize"]
