"""The seed's reconstruction (DESIGN.md 4, steps 4-7).

Also what every method hands to the shared finishing stages.

``method="seed"``: k-means attenuation points pulled toward the plane, the
reconstruction from differential coordinates with them as constraints, one
constraint per part, pseudo-edges or the rigid push of overlapping parts, then
re-seating.  :class:`~spectral_relief.relief.session.ReliefSession` drives it
with its cached labels, pseudo-edge pairs and solver.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ParameterError
from .constraints import (
    Constraints,
    PseudoEdges,
    anchor_lost_parts,
    attenuation_constraints,
    depth_ratio,
    push_parts_forward,
)
from .finish import physical_scale, reseat
from .scene import place_plane
from .solvers import ReliefSolver

__all__ = ["Reconstruction", "seed_reconstruction"]


@dataclass(frozen=True, eq=False)
class Reconstruction:
    """A method's relief before the shared finishing stages.

    The stages are :func:`~spectral_relief.relief.finish.cut_and_close`.

    Attributes
    ----------
    X : (s, 3) float array
        The relief on the scene's vertices, in model units, the plane at z = 0.
    Vs, Vin : (s, 3) float arrays
        The deformed and the undeformed scene in the relief frame.
    shift : (3,) float array
        The plane shift (:func:`~spectral_relief.relief.scene.place_plane`).
    scale : float
        Model units to output units.
    visible : (s,) bool array
        The vertices the method saw (the occlusion stage keeps the others behind them).
    eye : (3,) float array
        Where the occlusion stage casts from, in the frame of ``X``.
    cons : Constraints
        The seed's constraints (none for the envelope).
    pseudo : PseudoEdges or None
        The seed's pseudo-edges.
    constrained : (c,) int array
        Every vertex held by the method (indices into the scene's vertices).
    info : dict
        The solve's figures (``solver``, ``backend``, ...).
    split, s_max, couple :
        The depth budget's options (:func:`~spectral_relief.relief.depth_budget.compress_depth`).
    lift : float
        Re-seating's lift, model units.
    anchored : int
        Parts anchored after the first solve.
    envelope : dict or None
        The envelope method's figures.
    """

    X: np.ndarray
    Vs: np.ndarray
    Vin: np.ndarray
    shift: np.ndarray
    scale: float
    visible: np.ndarray
    eye: np.ndarray
    cons: Constraints
    constrained: np.ndarray
    info: dict
    pseudo: PseudoEdges | None = None
    split: Callable | None = None
    s_max: float = 1.0
    couple: np.ndarray | None = None
    lift: float = 0.0
    anchored: int = 0
    envelope: dict | None = None


def seed_reconstruction(sc, solver: ReliefSolver, p, timings: dict, *, say: Callable[[str], None],
                        deformed: np.ndarray, labels: dict,
                        pseudo_edges: Callable, overlap: Callable[[], np.ndarray],
                        release: bool) -> Reconstruction:
    """Run the seed's stages 4-7 and re-seating, for one set of parameters.

    Parameters
    ----------
    sc : Scene
    solver : ReliefSolver
        Exact, direct or spectral.
    p : ReliefParams
    timings : dict
        Stage times are added here.
    say : callable
        Called with the name of each stage.
    deformed : (s, 3) float array
        The (denoised) deformed scene.
    labels : dict
        k-means labels per ``(k, seed)``, updated.
    pseudo_edges : callable
        ``pseudo_edges(p, Vs, cons)``: the pseudo-edges of ``connect`` (or None).
    overlap : callable
        Returns the vertex pairs of different parts that overlap in the view.
    release : bool
        Free what only a re-solve would reuse after the solve (one-shot runs;
        the exact solver's Green's functions).

    Returns
    -------
    Reconstruction

    Raises
    ------
    ParameterError
        ``k`` is more than the visible vertices; and the solver's own errors
        (hard constraints for the spectral solver, a part without a
        constraint, ...).
    """
    if p.k > sc.nvis:
        raise ParameterError(f"k = {p.k} is more than the {sc.nvis} visible vertices; lower k")
    clock = time.perf_counter
    shift, Vs, Vin = place_plane(sc, p.plane_offset, deformed)

    t0 = clock()
    say("attenuation")
    key = (p.k, p.seed)
    cons, lab = attenuation_constraints(Vs, sc.vis, sc.part, sc.nparts, k=p.k, beta=p.beta,
                                        seed=p.seed, labels=labels.get(key))
    labels[key] = lab
    pseudo = pseudo_edges(p, Vs, cons)
    timings["attenuation"] = clock() - t0

    t0 = clock()
    say("reconstruction")
    extra = solver.solve_options(p)
    X, info = solver.solve(Vs, cons, pseudo, mode=p.constraints, weight=p.weight, **extra)
    anchored = 0
    more = anchor_lost_parts(X, Vs, sc.vis, sc.part, sc.nparts, cons, lab, k=p.k, beta=p.beta)
    if more is not None:
        anchored = int(more.vertices.size - cons.vertices.size)
        cons = more
        X, info = solver.solve(Vs, cons, pseudo, mode=p.constraints, weight=p.weight, **extra)
    if p.connect == "push" and sc.nparts > 1:
        zvis = Vs[sc.vis, 2]
        gap = p.clearance * float(zvis.max() - zvis.min()) * depth_ratio(Vs, cons, sc.diag)
        X, pushed = push_parts_forward(X, overlap(), sc.part, sc.nparts, min_gap=gap)
        info = {**info, "parts_pushed": int(np.count_nonzero(pushed > 0)),
                "push_max": float(pushed.max())}
    timings["reconstruction"] = clock() - t0
    if release:
        # Not kept for re-solves: free the exact solver's n x r Green's functions
        # (1.1 GB at 2.2M vertices, 64 columns) before the depth budget and the solid.
        solver.release_columns()

    lift = 0.0
    if p.reseat and p.plane_offset == 0.0:
        X, lift = reseat(X, sc.vis)
    split, s_max = solver.budget_split(p, sc.diag)
    # With push the parts are already in order with a gap; coupling their bases
    # at the overlap pairs then dents the front part at each pair (the notches
    # along the demo torus's rim), so the budget scales each part's own base.
    couple = None if split is not None or p.connect == "push" else overlap()
    return Reconstruction(X=X, Vs=Vs, Vin=Vin, shift=shift, scale=physical_scale(X, p.width),
                          visible=sc.vis, eye=sc.viewpoint - shift, cons=cons, pseudo=pseudo,
                          constrained=cons.vertices, info=info, split=split, s_max=s_max,
                          couple=couple, lift=lift, anchored=anchored)
