"""Which solver a relief runs (stage 6), and why.

``ReliefParams.solver`` names it, or ``auto`` lets the size of the scene and
the memory the machine (or a batch worker) leaves decide; the solvers
themselves are in :mod:`spectral_relief.relief.solvers` and
:mod:`spectral_relief.relief.spectral_solver`.
"""

from __future__ import annotations

from .params import ReliefParams

__all__ = ["exact_fits_in_memory", "relief_solver_for"]


def exact_fits_in_memory(n: int) -> tuple[bool, int]:
    """Whether an exact-solver relief of ``n`` vertices fits in memory.

    The estimate is :func:`spectral_relief.operators.memory.estimate_relief` (the CHOLMOD
    factor of the grounded operator, the scene and the Green's functions);
    it fits when it takes at most 70 % of
    :func:`spectral_relief.operators.memory.available_memory` (the machine, or a batch
    worker's limit).

    Parameters
    ----------
    n : int
        Vertices of the relief's scene.

    Returns
    -------
    fits : bool
    estimate : int
        The estimated peak memory, in bytes.
    """
    from ..operators.memory import available_memory, estimate_relief

    est = estimate_relief(n, solver="exact")
    return est <= 0.7 * available_memory()[0], est


def relief_solver_for(n: int, params: ReliefParams) -> tuple[str, str]:
    """Choose the solver a relief of ``n`` vertices runs with ``params``, and say why.

    ``auto`` resolves to ``spectral`` when a spectral option was given or
    the exact solver does not fit (:func:`exact_fits_in_memory`), else
    ``exact``.

    Parameters
    ----------
    n : int
        Vertices of the relief's scene.
    params : ReliefParams
        Its ``solver`` (and, under ``auto``, its spectral options) decide.

    Returns
    -------
    name : str
        ``"exact"``, ``"direct"`` or ``"spectral"``.
    reason : str
        Why ``auto`` chose it; empty unless ``params.solver`` is ``auto``.
    """
    name = params.solver
    if name != "auto":
        return name, ""
    if params.wants_spectral:
        return "spectral", "a spectral option was given"
    fits, est = exact_fits_in_memory(n)
    if fits:
        return "exact", f"it fits in memory (estimate {est / 2**30:.1f} GiB)"
    return "spectral", f"the exact solver would not fit in memory (estimate {est / 2**30:.1f} GiB)"
