"""The metrics every relief result carries (DESIGN.md 9, docs/quality.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..meshops.normals import face_cross, vertex_normals
from ..meshops.topology import adjacency
from . import metrics as _m
from .attenuation import visible_vertices
from .fidelity import solid_fidelity
from .quality import dimple_depths

if TYPE_CHECKING:
    import scipy.sparse as sp

    from .finish import CutResult
    from .params import ReliefParams
    from .scene import Scene
    from .seed import Reconstruction

__all__ = ["relief_metrics", "contour_vertices"]


def contour_vertices(V: np.ndarray, F: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Vertices on the contour seen from ``eye``: their faces face both ways.

    Such a vertex is seen edge-on, visible only within the visibility
    tolerance.  A depth compression by ``s`` multiplies the depth slope of
    its back-facing faces by ``1 / s`` (the normal's depth component grows
    by ``1 / s``), so the relief's own front sheet covers it: on a closed
    surface a back-facing point is never visible.  Orientation-free: only
    the agreement of neighbouring faces counts.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    eye : (3,) float array
        The viewpoint.

    Returns
    -------
    (n,) bool array
    """
    centroids = (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0
    facing = np.einsum("ij,ij->i", face_cross(V, F), centroids - eye)
    n = V.shape[0]
    pos = np.zeros(n, bool)
    neg = np.zeros(n, bool)
    pos[F[facing > 0].reshape(-1)] = True
    neg[F[facing < 0].reshape(-1)] = True
    return pos & neg


def relief_metrics(sc: Scene, p: ReliefParams, st: Reconstruction, cut: CutResult, *,
                   L: sp.spmatrix, solver_choice: str, light: bool, cache: dict) -> dict:
    """Gather the figures of one solve (DESIGN.md 9, docs/quality.md).

    Parameters
    ----------
    sc : Scene
        The prepared scene (:func:`~spectral_relief.relief.scene.prepare_scene`).
    p : ReliefParams
        The solve's parameters.
    st : Reconstruction
        The method's relief before the finishing stages: the scene in the
        relief frame (``Vin``, ``Vs``, ``shift``, ``scale``), the constraints,
        pseudo-edges, re-seating lift, anchored parts and the solver's figures.
    cut : CutResult
        What :func:`~spectral_relief.relief.finish.cut_and_close` made of it.
    L : (s, s) sparse matrix
        The relief operator: the residuals are those of its differential
        coordinates ``L @ st.Vs``.
    solver_choice : str
        Which solver ran, and why (reported as given).
    light : bool
        Report the costly figures (residuals, normal deviation, depth order,
        visibility, dimples, the solid's fidelity) as None.
    cache : dict
        Keeps what depends on the geometry only (input normals, the vertex
        adjacency) across the solves of a session; filled here.

    Returns
    -------
    dict
        The figures, keyed as in ``ReliefResult.metrics`` (without the
        timings, which the session adds).
    """
    Xc, clip, surface, solid = cut.X, cut.clip, cut.surface, cut.solid
    Vin, Vs, shift, scale, cons, pseudo = st.Vin, st.Vs, st.shift, st.scale, st.cons, st.pseudo
    solve_info = st.info
    recon_residual = None
    Fs = sc.faces
    kept = clip.kept
    vis_s = sc.vis
    nvis = sc.nvis
    z_in = Vin[:, 2]
    in_front = z_in >= 0
    diff_res = normal_dev = order = still = still_off = dimples = None
    n_contour = None
    figures = None
    if not light:
        delta = L @ Vs
        recon_residual = _m.differential_residual(L, st.X, delta)
        E = sc.edges
        if "normals_in" not in cache:
            cache["normals_in"] = vertex_normals(Vin, Fs)  # translation-invariant
            cache["adjacency"] = adjacency(sc.sub.size, E)
        N_in, A = cache["normals_in"], cache["adjacency"]
        N_out = vertex_normals(Xc, Fs)
        diff_res = _m.differential_residual(L, Xc, delta, kept)
        normal_dev = _m.normal_deviation(N_in, N_out, kept & vis_s)
        order = _m.depth_order_preserved(E, z_in, Xc[:, 2], kept)
        # Still visible: the input's visible vertices that the viewer sees on the relief.
        idx = clip.vertex_map[vis_s & kept]
        seen = visible_vertices(clip.vertices, clip.faces, sc.viewpoint - shift,
                                vertices=idx[idx >= 0])  # only the rays counted
        still = float(np.count_nonzero(seen)) / nvis
        # The same share without the contour's vertices, which are seen edge-on
        # and which a depth compression turns away (contour_vertices).
        still_mask = np.zeros(vis_s.size, bool)
        ok = np.flatnonzero(vis_s & kept)[idx >= 0]
        still_mask[ok[seen]] = True
        contour = contour_vertices(Vs, Fs, sc.viewpoint - shift)
        off = vis_s & ~contour
        n_contour = int(np.count_nonzero(vis_s & contour))
        still_off = float(np.count_nonzero(still_mask & off)) / max(int(np.count_nonzero(off)), 1)
        att = cons.attenuation.vertices
        h = sc.edge_length
        d_in = dimple_depths(z_in, Fs, att, h, A)
        d_out = dimple_depths(Xc[:, 2], Fs, att, h, A)
        sink = d_in - d_out
        dimples = {"worst_sink_edges": float(sink.max()) if sink.size else 0.0,
                   "median_sink_edges": float(np.median(sink)) if sink.size else 0.0}
        # From the solid that is written, against the input, as a file-based
        # check takes them (relief.fidelity): what the renders show.
        made = solid if solid is not None else surface
        figures = solid_fidelity(Vin, Fs, made.vertices, made.faces)
    vis_kept = int(np.count_nonzero(vis_s & kept))
    in_range = _m.depth_range(np.maximum(z_in, 0.0), in_front)
    out_range = float(surface.vertices[:, 2].max() - surface.vertices[:, 2].min())
    a = sc.vanishing
    met = {
        "vertices_in": sc.n, "faces_in": sc.n_faces,
        "vertices_out": surface.n_vertices, "faces_out": surface.n_faces,
        "view": sc.view if isinstance(sc.view, str) else list(map(float, cast(Any, sc.view))),
        "input_depth_range": in_range * scale,
        "output_depth_range": out_range,
        "depth_ratio": out_range / (in_range * scale) if in_range > 0 else float("nan"),
        "visible_vertices": nvis,
        "visible_kept": vis_kept,
        "visible_clipped": nvis - vis_kept - int(np.count_nonzero(sc.visible & ~sc.keep_v)),
        "visible_kept_fraction": vis_kept / nvis,
        "visible_still_visible": still,
        "visible_still_visible_off_contour": still_off,
        "visible_contour_vertices": n_contour,
        "reconstruction_residual": recon_residual,
        "differential_residual": diff_res,
        "normal_deviation": normal_dev,
        "depth_order_preserved": order,
        "dimples": dimples,
        "attenuation_points": int(cons.attenuation.vertices.size),
        "extra_part_constraints": int(cons.extra.size),
        "parts": sc.nparts_all,
        "parts_anchored": int(st.anchored),
        "parts_dropped_hidden": sc.dropped_parts,
        "pseudo_edges": 0 if pseudo is None else len(pseudo),
        "ordering_edges": 0 if pseudo is None else int(pseudo.ordering),
        "cut_vertices": clip.cut_vertices,
        "reseat_lift": st.lift * scale,
        "depth_budget": p.depth,
        "depth_compression": cut.budget,
        "scale": scale,
        "units": "mm" if p.width is not None else "model",
        "solver": solve_info.get("solver"),
        "solver_choice": solver_choice,
        "constraints": p.constraints,
        "backend": solve_info.get("backend"),
        "vanishing_point_frame": None if a is None else (a - shift).tolist(),
        "viewpoint_frame": (sc.viewpoint - shift).tolist(),
    }
    if sc.view_info:
        met["view_auto"] = sc.view_info
    if figures is not None:
        met["fidelity"] = figures
    if "parts_pushed" in solve_info:
        met["parts_pushed"] = solve_info["parts_pushed"]
        met["push_max"] = solve_info["push_max"]
    if "reduced" in solve_info:
        met["reduced"] = solve_info["reduced"]
    if "new_columns" in solve_info:
        met["exact"] = {k: solve_info[k] for k in ("rows", "new_columns", "factor_seconds",
                                                   "solve_seconds")}
    if solid is not None:
        met["solid_vertices"] = solid.n_vertices
        met["solid_faces"] = solid.n_faces
    return met
