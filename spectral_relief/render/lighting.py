"""Per-pixel lighting for the ray-cast renderer (numpy only).

Light rigs, the ambient-occlusion pattern, and how light modulates a colour.

Every function works on flat arrays of samples (one row per primary-ray hit),
so that the renderer shades a whole image in a few vectorised passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.camera import Camera
from .shading import _Light, _light_dir, parse_light

__all__ = ["LightRig", "light_rig", "ao_directions", "onb", "ambient_occlusion", "modulate"]

#: Blinn-Phong exponent and weight of the small specular term.
SPEC_EXPONENT = 40.0
SPEC_WEIGHT = 0.10
#: Colour maps keep this share of their value in the darkest shadow, so the hue stays readable.
CMAP_FLOOR = 0.5


@dataclass(frozen=True)
class LightRig:
    """Directional lights of a preset, in world coordinates.

    ``I = ambient * ao + head * |n . e|
    + sum_k weight_k * min(gain_k * max(n . L_k, 0), 1) * visible_k``
    plus a specular highlight of the first light.  ``shadows[k]``: whether
    light ``k`` casts shadows (shadow rays).

    Attributes
    ----------
    directions : (k, 3) float array
        Unit vectors from the surface toward each light.
    weights, gains : (k,) float arrays
        ``weight_k`` and ``gain_k`` of each light.
    shadows : tuple of bool
        Whether each light casts shadows.
    ambient, head : float
        Weights of the ambient term and of the headlight term.
    flat : bool
        No shading at all (colours as given).
    """

    directions: np.ndarray
    weights: np.ndarray
    gains: np.ndarray
    shadows: tuple
    ambient: float
    head: float
    flat: bool = False


def light_rig(light, camera: Camera) -> LightRig:
    """Build the lights of a preset (:func:`~spectral_relief.render.parse_light`) for ``camera``.

    - raking: one grazing key light with shadows; a face toward the viewer gets
      0.8 of it whatever the elevation, slopes toward the light brighten.
    - studio: key (45 deg, upper left) and fill (15 deg, lower right), both
      with shadows, plus some headlight.
    - headlight: a light at the eye; its shadows are hidden behind what they
      fall on (exactly so in orthographic views), so no shadow rays.
    - flat: no shading.

    Parameters
    ----------
    light : str or _Light
        A preset of :func:`~spectral_relief.render.parse_light`.
    camera : Camera
        Its axes place the lights.

    Returns
    -------
    LightRig

    Raises
    ------
    ParameterError
        An invalid preset.
    """
    spec: _Light = parse_light(light)
    none = np.zeros((0, 3))
    if spec.kind == "flat":
        return LightRig(none, np.zeros(0), np.zeros(0), (), 1.0, 0.0, flat=True)
    if spec.kind == "headlight":
        return LightRig(none, np.zeros(0), np.zeros(0), (), 0.25, 0.75)
    if spec.kind == "studio":
        return LightRig(np.stack([_light_dir(camera, 45.0, 135.0),
                                  _light_dir(camera, 15.0, 330.0)]),
                        np.array([0.55, 0.2]), np.array([1.0, 1.0]), (True, True), 0.15, 0.15)
    gain = 0.8 / max(math.sin(math.radians(spec.elevation)), 0.15)
    return LightRig(_light_dir(camera, spec.elevation, spec.azimuth)[None, :], np.array([0.75]),
                    np.array([gain]), (True,), 0.12, 0.13)


def onb(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Complete planar unit normals to orthonormal frames (Duff et al. 2017, branchless).

    Parameters
    ----------
    n : (3, r) float array
        Planar unit normals.

    Returns
    -------
    t, b : (3, r) arrays of ``n``'s floating dtype
        Two unit tangents, so that ``(t, b, n)`` is orthonormal.
    """
    one = np.ones(1, dtype=n.dtype)
    sign = np.where(n[2] >= 0, one, -one)
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    t = np.empty_like(n)
    bt = np.empty_like(n)
    sa = sign * a
    np.multiply(n[0] * n[0], sa, out=t[0])
    t[0] += 1.0
    np.multiply(sign, b, out=t[1])
    np.multiply(-sign, n[0], out=t[2])
    bt[0] = b
    np.multiply(n[1] * n[1], a, out=bt[1])
    bt[1] += sign
    np.negative(n[1], out=bt[2])
    return t, bt


def ao_directions(count: int) -> np.ndarray:
    """Make a fixed cosine-weighted pattern of hemisphere directions around +z.

    A golden-angle spiral, the same on every run.

    Parameters
    ----------
    count : int
        Number of directions.

    Returns
    -------
    (count, 3) float64 array
        Unit vectors with ``z >= 0``.
    """
    i = np.arange(count) + 0.5
    r = np.sqrt(i / count)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - r * r, 0.0))], 1)


def pixel_rotation(pixel: np.ndarray, width: int) -> np.ndarray:
    """Compute a fixed per-pixel rotation angle of the AO pattern.

    Interleaved gradient noise (Jimenez 2014), so that neighbouring pixels
    sample different directions and AO reads as fine grain rather than bands.

    Parameters
    ----------
    pixel : (r,) int array
        Flat pixel indices (row-major).
    width : int
        Image width in pixels.

    Returns
    -------
    (r,) float64 array
        Angles in radians, in ``[0, 2 pi)``.
    """
    x = (pixel % width).astype(np.float64)
    y = (pixel // width).astype(np.float64)
    return 2.0 * math.pi * np.modf(52.9829189 * np.modf(0.06711056 * x + 0.00583715 * y)[0])[0]


def ambient_occlusion(caster, P: np.ndarray, Ng: np.ndarray, pixel: np.ndarray, width: int,
                      count: int, reach: float, *, max_rays: int = 1 << 22) -> np.ndarray:
    """Compute the share of a fixed cosine-weighted pattern of ``count`` rays that escape.

    Parameters
    ----------
    caster : spectral_relief.geometry.raycast.RayCaster
    P, Ng : (3, r) float32 arrays
        Planar ray origins (just off the surface, relative to the caster's centre)
        and the unit face normals the pattern's hemisphere turns around.
    pixel : (r,) int array
        Flat pixel index of each sample: the pattern turns by a fixed angle per
        pixel (:func:`pixel_rotation`).
    width : int
        Image width in pixels.
    count : int
        Rays per sample (:func:`ao_directions`).
    reach : float
        Length of the rays (world units).
    max_rays : int, default 4M
        Rays go to Embree in batches of at most ``max_rays`` (a whole number of samples).

    Returns
    -------
    (r,) float32 array
        Per sample, in [0, 1]: 1 when no ray hits within ``reach``.

    Notes
    -----
    A sample's rays are consecutive in the batch (they start at one point, so
    Embree finds the same tree nodes in cache), and samples keep their order
    (the renderer's tiles).  All rays of a batch, origins and directions, are
    one matrix product: column ``[T1, T2, Ng, P]`` of a sample (its turned frame
    and origin, 12 numbers; planar, so built in passes over contiguous rows)
    against a fixed ``(12, 6 count)`` matrix that holds the pattern, which gives
    ``count`` rays ``(P, x T1 + y T2 + z Ng)``.
    """
    n = P.shape[1]
    t1, t2 = onb(Ng)
    a = pixel_rotation(pixel, width).astype(np.float32)
    ca, sa = np.cos(a), np.sin(a)
    frame = np.empty((12, n), dtype=np.float32)
    np.multiply(ca, t1, out=frame[0:3])  # the tangent frame turned per pixel
    frame[0:3] += sa * t2
    np.multiply(ca, t2, out=frame[3:6])
    frame[3:6] -= sa * t1
    frame[6:9] = Ng
    frame[9:12] = P
    dirs = ao_directions(count).astype(np.float32)
    pattern: np.ndarray = np.zeros((12, count, 6), dtype=np.float32)
    for c in range(3):  # direction = x T1 + y T2 + z Ng
        for d in range(3):
            pattern[3 * c + d, :, 3 + d] = dirs[:, c]
        pattern[9 + c, :, c] = 1.0  # origin = P
    pattern = pattern.reshape(12, 6 * count)
    chunk = max(1, min(n, max_rays // count))
    rays = np.empty((chunk, 6 * count), dtype=np.float32)
    free = np.empty(n, dtype=np.float32)
    for s in range(0, n, chunk):
        m = min(chunk, n - s)
        np.matmul(frame[:, s:s + m].T, pattern, out=rays[:m])
        hit = caster.occluded_block(rays[:m].reshape(-1, 6), tfar=reach)
        free[s:s + m] = count - hit.view(np.uint8).reshape(m, count).sum(axis=1, dtype=np.int32)
    return free / np.float32(count)


def modulate(base: np.ndarray, intensity: np.ndarray, spec: np.ndarray, *,
             colormap: bool) -> np.ndarray:
    """Shade colours: planar ``(3, r)`` in [0, 1], from unlit ``base`` colours.

    Plain materials: ``base * intensity + spec``.  Colour maps: the value is
    scaled within ``[CMAP_FLOOR, 1]`` and the highlight is white; scaling and
    adding white keep the hue, and a colour that would clip is scaled back
    rather than clipped per channel, so the hue at every pixel is the unlit
    map's.

    Parameters
    ----------
    base : (3, r) or (3,) float array
        Planar unlit colours, or one plain colour.
    intensity : (r,) float array
        Light per sample, clipped to [0, 1].
    spec : (r,) float array
        Specular highlight per sample.
    colormap : bool
        Whether ``base`` comes from a colour map.

    Returns
    -------
    (3, r) float32 array
    """
    k = np.clip(intensity, 0.0, 1.0).astype(np.float32)
    s = np.asarray(spec, dtype=np.float32)
    if colormap:
        k = CMAP_FLOOR + (1.0 - CMAP_FLOOR) * k
        s = 0.5 * s
    base = np.asarray(base, dtype=np.float32)
    if base.ndim == 1:  # a plain colour: the brightest channel is known
        rgb = base[:, None] * k
        peak = k * base.max() + s
    else:
        rgb = base * k
    rgb += s
    if base.ndim > 1:
        peak = np.maximum(np.maximum(rgb[0], rgb[1]), rgb[2])
    over = np.flatnonzero(peak > 1.0)
    rgb[:, over] /= peak[over]
    return rgb
