"""Shading of one batch of rays for the ray-cast renderer (:mod:`.raytrace`).

:func:`shade` casts the rays through the scene's Embree caster and, at each
hit, interpolates the normal, lights it (:mod:`.lighting`: Lambert, a small
Blinn-Phong highlight), casts the shadow rays from the hits that face a light
and the ambient-occlusion rays from all hits, and returns colours.  Everything
works on flat float32 arrays, one row per hit, in a few vectorised passes;
rows are gathered with ``np.take`` (numpy's row gather, several times faster
than fancy indexing of a 2-D array).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from .lighting import SPEC_EXPONENT, SPEC_WEIGHT, LightRig, ambient_occlusion, modulate

__all__ = ["shade", "base_colours"]


def shade(sc, camera: Camera, rays: np.ndarray, rig: LightRig, mat, normals: str, ao: int,
          pixel: np.ndarray):
    """Shade float32 ``rays`` ``(p, 6)`` (origins relative to the caster's centre).

    Parameters
    ----------
    sc : the renderer's scene
        Its ``caster`` (:class:`~spectral_relief.raycast.RayCaster`), ``faces``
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
    colours : (q, 3) float32 array
    shadow : (q,) bool array
        In the first light's shadow (or facing away from it).
    signal : (q,) float32 array
        The colour's channel sum lit without AO, so that AO's grain does not
        mark edges.

    Notes
    -----
    Only the hits are shaded; shadow rays are cast only from hits that face
    the light, AO rays only from hits.

    The shading normal is never normalised as an array: its dot products
    with the lights, eye and half vector come from one ``(h, 3) x (3, k + 2)``
    product of the raw interpolated normal, scaled by ``sign / |N|``.
    """
    t, ids, uv = sc.caster.cast_block(rays)
    h = np.flatnonzero(ids >= 0)
    if h.size == 0:
        return h, np.empty((0, 3), np.float32), np.zeros(0, bool), np.zeros(0, np.float32)
    fid = ids[h]
    # face normal, a corner's normal and two differences: one gather (np.take: numpy's
    # row gather, several times faster than fancy indexing of a 2-D array)
    ft = np.take(sc.faces, fid, axis=0)
    ortho = camera.projection == "orthographic"
    k_lights = len(rig.weights)
    L = rig.directions.astype(np.float32)  # (k, 3)
    if ortho:  # one direction for all rays
        D = rays[0, 3:]
        e = (-D / np.linalg.norm(D)).astype(np.float32)
        hv = L[:1] + e
        hv /= np.maximum(np.linalg.norm(hv, axis=1, keepdims=True), 1e-12)
        A = np.ascontiguousarray(np.concatenate([L, e[None, :], hv]).T)  # lights, eye, half
        to_eye = None
        ge = ft[:, :3] @ e
    else:
        D = np.take(rays, h, axis=0)[:, 3:]
        to_eye = D * (-1.0 / np.sqrt(_dot(D, D)))[:, None]
        A = np.ascontiguousarray(L.T)
        ge = _dot(ft[:, :3], to_eye)
    sign = np.where(ge < 0, np.float32(-1.0), np.float32(1.0))  # two-sided: toward the eye
    if normals == "face":
        N = ft[:, :3]
        scale = sign
    else:
        uvh = np.take(uv, h, axis=0)
        N = ft[:, 3:6] + uvh[:, :1] * ft[:, 6:9]
        N += uvh[:, 1:] * ft[:, 9:12]
        scale = sign / np.maximum(np.sqrt(_dot(N, N)), np.float32(1e-12))
    G = N @ A
    G *= scale[:, None]  # dot products of the unit, eye-facing normal
    ne = G[:, k_lights] if ortho else _dot(N, to_eye) * scale
    base = base_colours(sc, mat, fid, uv, h)
    base_sum = base.sum(axis=-1)
    if rig.flat:
        return h, np.broadcast_to(base, (h.size, 3)).astype(np.float32), \
            np.zeros(h.size, bool), np.broadcast_to(base_sum, (h.size,)).astype(np.float32)
    shadow = np.zeros(h.size, dtype=bool)
    head = np.clip(ne, 0.0, 1.0)
    direct = float(rig.head) * head
    spec = SPEC_WEIGHT * head ** SPEC_EXPONENT if k_lights == 0 else None
    lift = np.float32(2e-5 * sc.radius)  # shadow and AO rays start just off the surface

    def points(sel, out):  # hit points of the hits ``sel`` (None: all), lifted off the face
        Hs = h if sel is None else h[sel]
        np.multiply(np.take(t, Hs)[:, None],
                    D if ortho or sel is None else np.take(D, sel, axis=0), out=out)
        out += np.take(rays, Hs, axis=0)[:, :3]
        f = ft if sel is None else np.take(ft, sel, axis=0)
        out += (lift * (sign if sel is None else sign[sel]))[:, None] * f[:, :3]
        return out

    P = points(None, np.empty((h.size, 3), dtype=np.float32)) if ao else None
    for k in range(k_lights):
        lam = G[:, k]
        lit = (lam > 0) & ((ft[:, :3] @ L[k]) * sign > -0.2)
        if rig.shadows[k]:
            idx = np.flatnonzero(lit)
            S = np.empty((idx.size, 6), dtype=np.float32)
            if P is None:
                points(idx, S[:, :3])
            else:
                S[:, :3] = np.take(P, idx, axis=0)
            S[:, 3:] = L[k]
            lit[idx[sc.caster.occluded_block(S)]] = False
            if k == 0:
                shadow = ~lit
        contrib = float(rig.weights[k]) * np.minimum(float(rig.gains[k]) * np.maximum(lam, 0.0), 1.0)
        direct = direct + np.where(lit, contrib, 0.0)
        if k == 0:
            if ortho:
                nh = G[:, k_lights + 1]
            else:  # |L + e| = sqrt(2 + 2 L.e) for unit L and e
                nh = (lam + ne) / np.maximum(np.sqrt(2.0 + 2.0 * (to_eye @ L[0])), 1e-12)
            spec = np.where(lit, SPEC_WEIGHT * np.maximum(nh, 0.0) ** SPEC_EXPONENT, 0.0)
    if ao:
        Ng = ft[:, :3] * sign[:, None]
        occl = ambient_occlusion(sc.caster, P, Ng, pixel[h], camera.width, ao,
                                 0.2 * sc.radius)
    else:
        occl = 1.0
    intensity = float(rig.ambient) * occl + direct * (0.75 + 0.25 * occl)
    colours = modulate(base, intensity, spec, colormap=mat.scalars is not None)
    signal = (base_sum * np.minimum(float(rig.ambient) + direct, 1.0) + 3.0 * spec).astype(np.float32)
    return h, colours, shadow, signal

def base_colours(sc, mat, fid: np.ndarray, uv: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Unlit colours of the hits: ``(3,)`` for a plain material, else ``(h, 3)``."""
    from ..colormap import apply_cmap

    if mat.scalars is None and mat.colors.ndim == 1:
        return mat.colors.astype(np.float32)
    w = np.empty((h.size, 3), dtype=np.float32)
    w[:, 1:] = np.take(uv, h, axis=0)
    np.subtract(np.subtract(1.0, w[:, 1], dtype=np.float32), w[:, 2], out=w[:, 0])
    tri = np.take(sc.F, fid, axis=0)
    if mat.scalars is not None:
        s = np.einsum("ij,ij->i", w, mat.scalars[tri])
        return apply_cmap(s, cmap=mat.cmap, vmin=mat.vmin, vmax=mat.vmax)
    return np.einsum("ij,ijk->ik", w, mat.colors[tri])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)
