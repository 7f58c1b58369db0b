"""Shading of one batch of rays for the ray-cast renderer (:mod:`.raytrace`).

:func:`shade` casts the rays through the scene's Embree caster and, at each
hit, interpolates the normal, lights it (:mod:`.lighting`: Lambert, a small
Blinn-Phong highlight), casts the shadow rays from the hits that face a light
and the ambient-occlusion rays from all hits, and returns colours.

Everything works on *planar* float32 arrays: a quantity with three components
is a ``(3, q)`` array, one contiguous row per component.  numpy runs a
``(q, 3)`` row array's element-wise operations as an inner loop of length 3
(much slower than one pass over a contiguous row:
docs/benchmarks/docstring_timings.md), so only the arrays Embree reads or
writes are ``(q, 6)`` rows.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from ..geometry.camera import Camera
from .lighting import SPEC_EXPONENT, SPEC_WEIGHT, LightRig, ambient_occlusion, modulate

__all__ = ["shade", "base_colours", "power", "gather_planar"]


def shade(sc, camera: Camera, rays: np.ndarray, rig: LightRig, mat, normals: str, ao: int,
          pixel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Shade float32 ``rays`` ``(p, 6)`` (origins relative to the caster's centre).

    Parameters
    ----------
    sc : the renderer's scene
        Its ``caster`` (:class:`~spectral_relief.geometry.raycast.RayCaster`), ``faces``
        table ``(m, 12)`` (face normal, ``n0``, ``n1 - n0``, ``n2 - n0``), ``F``
        and ``radius``.
    camera : Camera
    rays : (p, 6) float32 array
    rig : LightRig
    mat : the renderer's material (plain colour, vertex colours or scalars)
    normals : {"smooth", "face"}
    ao : int
        Ambient-occlusion rays per hit (0: none).
    pixel : (p,) int array
        Each ray's pixel index, which turns its AO pattern.

    Returns
    -------
    h : (q,) int array
        Indices of the rays that hit; the rest are background.
    colours : (3, q) float32 array
        Planar: one row per channel.
    shadow : (q,) bool array
        In the first light's shadow (or facing away from it).
    signal : (q,) float32 array
        The colour's channel sum lit without AO, so that AO's grain does not
        mark edges.

    Notes
    -----
    Only the hits are shaded; shadow rays are cast only from hits that face
    the light, AO rays only from hits.  The shading normal is never
    normalised as an array: its dot products with the lights, eye and half
    vector come from ``(k + 2, 3) x (3, q)`` products of the raw
    interpolated normal, scaled by ``sign / |N|``.
    """
    t, ids, uv = sc.caster.cast_block(rays)
    h = np.flatnonzero(ids >= 0)
    q = h.size
    if q == 0:
        return h, np.empty((3, 0), np.float32), np.zeros(0, bool), np.zeros(0, np.float32)
    fid = np.take(ids, h)
    ft = gather_planar(sc.faces, fid)  # (12, q): fn, n0, n1 - n0, n2 - n0
    fn = ft[0:3]
    ray_h = np.take(rays, h, axis=0)  # (q, 6)
    ortho = camera.projection == "orthographic"
    k_lights = len(rig.weights)
    L = rig.directions.astype(np.float32)  # (k, 3)
    if ortho:  # one direction for all rays
        D = rays[0, 3:]
        e = (-D / np.linalg.norm(D)).astype(np.float32)
        hv = L[:1] + e
        hv /= np.maximum(np.linalg.norm(hv, axis=1, keepdims=True), 1e-12)
        A = np.concatenate([L, e[None, :], hv])  # (k + 2, 3): lights, eye, half vector
        to_eye = None
    else:
        D = np.ascontiguousarray(ray_h[:, 3:].T)  # (3, q)
        to_eye = D * (-1.0 / np.sqrt(np.einsum("ij,ij->j", D, D)))
        A = L
    # the face normal's products with the eye (two-sided: the sign turns it toward the
    # eye) and with each light (whether the face, not only the normal, faces it)
    # small products by einsum: numpy's BLAS calls for K = 3 were slower, and threaded
    ge = (np.einsum("i,iq->q", e, fn) if ortho
          else np.einsum("ij,ij->j", fn, cast(np.ndarray, to_eye)))
    fl = [np.einsum("i,iq->q", L[k], fn) for k in range(k_lights)]
    sign = np.where(ge < 0, np.float32(-1.0), np.float32(1.0))
    if normals == "face":
        N = fn
        scale = sign
    else:
        uvh = np.take(uv, h, axis=0)
        N = ft[6:9] * uvh[:, 0]
        N += ft[9:12] * uvh[:, 1]
        N += ft[3:6]
        scale = np.einsum("ij,ij->j", N, N)
        np.sqrt(scale, out=scale)
        np.maximum(scale, np.float32(1e-12), out=scale)
        np.divide(sign, scale, out=scale)
    # dot products of the unit, eye-facing normal with lights, eye, half vector:
    # k + 2 rows in orthographic views, k in perspective ones
    G = np.empty((len(A), q), dtype=np.float32)
    for j in range(len(A)):
        np.einsum("i,iq->q", A[j], N, out=G[j])
    G *= scale
    ne = G[k_lights] if ortho else np.einsum("ij,ij->j", N, cast(np.ndarray, to_eye)) * scale
    base = base_colours(sc, mat, fid, uv, h)
    base_sum = base.sum(axis=0)
    if rig.flat:
        return h, np.broadcast_to(base.reshape(3, -1), (3, q)).astype(np.float32), \
            np.zeros(q, bool), np.broadcast_to(base_sum, (q,)).astype(np.float32)
    shadow = np.zeros(q, dtype=bool)
    head = np.clip(ne, 0.0, 1.0)
    direct = np.float32(rig.head) * head
    spec = SPEC_WEIGHT * power(head, SPEC_EXPONENT) if k_lights == 0 else None
    P = None
    if ao or any(rig.shadows):
        # hit points, lifted off the face toward the eye so that shadow and AO rays
        # do not find the face they start on
        P = np.multiply(D[:, None] if ortho else D, np.take(t, h), dtype=np.float32)
        P += ray_h[:, :3].T
        P += fn * (np.float32(2e-5 * sc.radius) * sign)
    for k in range(k_lights):
        lam = G[k]
        lit = (lam > 0) & (fl[k] * sign > -0.2)
        if rig.shadows[k]:
            idx = np.flatnonzero(lit)
            lit[idx[sc.caster.occluded_block(_rays_from(cast(np.ndarray, P), idx, L[k]))]] = False
            if k == 0:
                shadow = ~lit
        contrib = np.maximum(lam, 0.0)
        contrib *= np.float32(rig.gains[k])
        np.minimum(contrib, 1.0, out=contrib)
        contrib *= np.float32(rig.weights[k])
        contrib[~lit] = 0.0
        direct += contrib
        if k == 0:
            if ortho:
                nh = G[k_lights + 1]
            else:  # |L + e| = sqrt(2 + 2 L.e) for unit L and e
                nh = (lam + ne) / np.maximum(np.sqrt(2.0 + 2.0 * (L[0] @ to_eye)), 1e-12)
            spec = power(np.maximum(nh, 0.0), SPEC_EXPONENT)
            spec *= np.float32(SPEC_WEIGHT)
            spec[~lit] = 0.0
    if ao:
        occl = ambient_occlusion(sc.caster, cast(np.ndarray, P), fn * sign, pixel[h],
                                 camera.width, ao, 0.2 * sc.radius)
        intensity = np.float32(rig.ambient) * occl + direct * (0.75 + 0.25 * occl)
    else:
        intensity = direct + np.float32(rig.ambient)
    # spec is set: by the headlight term without lights, else by the first light
    colours = modulate(base, intensity, cast(np.ndarray, spec), colormap=mat.scalars is not None)
    signal = np.minimum(direct + np.float32(rig.ambient), 1.0)
    signal *= base_sum
    signal += 3.0 * cast(np.ndarray, spec)
    return h, colours, shadow, signal


def gather_planar(table: np.ndarray, idx: np.ndarray, *, chunk: int = 16384) -> np.ndarray:
    """Gather rows of a row table into a planar array: ``table[idx].T``.

    Rows are gathered and transposed a cache-sized chunk at a time.  A row is
    one cache line, so gathering rows costs one miss per hit where a planar
    table costs ``k`` (measured: docs/benchmarks/docstring_timings.md); numpy's
    transposing copy of the whole gather is fast only while it stays in cache.

    Parameters
    ----------
    table : (m, k) array
        One row per item (e.g. the ``(m, 12)`` face table).
    idx : (n,) int array
        Rows to gather.
    chunk : int, default 16384
        Rows per gather-and-transpose step.

    Returns
    -------
    (k, n) array of ``table``'s dtype
    """
    out = np.empty((table.shape[1], idx.size), dtype=table.dtype)
    for s in range(0, idx.size, chunk):
        e = min(s + chunk, idx.size)
        out[:, s:e] = np.take(table, idx[s:e], axis=0).T
    return out


def _rays_from(P: np.ndarray, idx: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Build rays ``(n, 6)`` from the planar points ``P[:, idx]`` along one ``direction``.

    Written column by column (a ``[P; 1]^T M`` product through BLAS was slower,
    docs/benchmarks/docstring_timings.md, and its threads compete with Embree's).
    """
    S = np.empty((idx.size, 6), dtype=np.float32)
    Pk = np.take(P, idx, axis=1)
    for c in range(3):
        S[:, c] = Pk[c]
        S[:, 3 + c] = direction[c]
    return S


def power(x: np.ndarray, p: float) -> np.ndarray:
    """Raise a float32 array to the power ``p``, by repeated squaring for whole ``p``.

    numpy's float32 ``pow`` is a scalar libm call, slower than the products
    (docs/benchmarks/docstring_timings.md); a ``p`` that is not a whole
    number in [1, 256] goes to ``np.power``.

    Parameters
    ----------
    x : float32 array
    p : float
        The exponent.

    Returns
    -------
    float32 array of the shape of ``x``
        A new array.
    """
    n = int(p)
    if n != p or not 1 <= n <= 256:
        return np.power(x, np.float32(p))
    out: np.ndarray | None = None
    sq = x
    while True:
        if n & 1:
            out = sq.copy() if out is None else np.multiply(out, sq, out=out)
        n >>= 1
        if not n:
            return cast(np.ndarray, out)  # set when the highest bit was seen
        sq = sq * sq


def base_colours(sc, mat, fid: np.ndarray, uv: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Compute the unlit colours of the hits, interpolated with their barycentric coordinates.

    Parameters
    ----------
    sc : PreparedMesh
        The scene (its ``F``).
    mat : Material
        Plain colour, vertex colours or scalars with a colour map.
    fid : (q,) int array
        Face hit by each of the ``q`` hits.
    uv : (p, 2) float32 array
        Barycentric coordinates of all ``p`` rays (weights of corners 1 and 2).
    h : (q,) int array
        Indices of the rays that hit.

    Returns
    -------
    (3,) or (3, q) float32 array
        One colour for a plain material, else planar colours per hit.
    """
    from .colormap import apply_cmap

    if mat.scalars is None and mat.colors.ndim == 1:
        return mat.colors.astype(np.float32)
    w = np.empty((h.size, 3), dtype=np.float32)
    w[:, 1:] = np.take(uv, h, axis=0)
    np.subtract(np.subtract(1.0, w[:, 1], dtype=np.float32), w[:, 2], out=w[:, 0])
    tri = np.take(sc.F, fid, axis=0)
    if mat.scalars is not None:
        s = np.einsum("ij,ij->i", w, mat.scalars[tri])
        return np.ascontiguousarray(apply_cmap(s, cmap=mat.cmap, vmin=mat.vmin,
                                               vmax=mat.vmax).T, dtype=np.float32)
    return np.ascontiguousarray(np.einsum("ij,ijk->ki", w, mat.colors[tri]), dtype=np.float32)
