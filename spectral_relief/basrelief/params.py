"""The bas relief's parameters and result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError

__all__ = ["BasReliefParams", "BasReliefResult"]


@dataclass(frozen=True)
class BasReliefParams:
    """Parameters of the bas-relief pipeline; the CLI options map one to one.

    Gradients are slopes (height difference over pixel size, dimensionless), so
    ``alpha`` and ``silhouette`` do not depend on the model's units or the
    resolution.

    Attributes
    ----------
    alpha : float, default 4.0
        Strength of the magnitude compression ``log(1 + alpha x) / alpha``,
        >= 0.  0 is no compression; 1-10 is the useful range.
    silhouette : float, default 5.0
        Slope above which an edge is a depth discontinuity and its gradient
        set to 0, > 0 (``inf`` disables it).  5 is a surface at 79 degrees to
        the image plane.
    detail_strength : float, default 0.0
        Unsharp-masking gain on the compressed gradient field, >= 0
        (0 = off; 0.5-3 is the useful range).
    detail_radius : float, default 4.0
        Gaussian radius (sigma) of the unsharp mask, in pixels, > 0.
    height : float, default 5.0
        Relief height (highest point above the lowest), in output units
        (mm for a carving), > 0.
    width : float or None, default 100.0
        Physical size in output units of the plate's longer side, the
        margin included (the high relief's rule: its plate is the outline);
        sets the output pixel size.  None keeps the model's pixel size
        (model units).
    view : str or (3,) floats, default "auto"
        The side the viewer stands on (:mod:`spectral_relief.geometry.camera`: a view
        vector points from the object toward the eye, in every command);
        ``auto``: the axis of least extent, the side showing more surface.
    up : (3,) tuple or None, default None
        World direction shown upward in the image (None: +y, or -z/+z when
        looking along y).
    resolution : int, default 512
        Pixels on the long side of the depth map, 8-16384.
    projection : {"orthographic", "perspective"}, default "orthographic"
        Camera of the depth map.
    fov : float, default 30.0
        Perspective only: full angle in degrees under which the scene's
        bounding sphere is seen, in (0, 170).
    margin : float, default 0.02
        Empty border around the object, fraction of the long side, [0, 0.25),
        inside the plate that ``width`` measures.
    solver : {"auto", "multigrid", "direct"}, default "auto"
        ``"multigrid"``: multigrid-preconditioned CG (the default for
        ``"auto"``); ``"direct"``: sparse Cholesky (CHOLMOD when
        scikit-sparse is installed, else SuperLU), for checks on small maps.
    solver_tol : float, default 1e-10
        Relative residual at which the iterative solve stops, in (0, 1e-2].
    """

    alpha: float = 4.0
    silhouette: float = 5.0
    detail_strength: float = 0.0
    detail_radius: float = 4.0
    height: float = 5.0
    width: float | None = 100.0
    view: str | tuple = "auto"
    up: tuple | None = None
    resolution: int = 512
    projection: str = "orthographic"
    fov: float = 30.0
    margin: float = 0.02
    solver: str = "auto"
    solver_tol: float = 1e-10

    def __post_init__(self) -> None:
        def bad(name, why):
            raise ParameterError(f"BasReliefParams.{name} = {getattr(self, name)!r}: {why}")

        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            bad("alpha", "must be a finite number >= 0")
        if not (self.silhouette > 0):  # inf allowed
            bad("silhouette", "must be > 0 (inf disables the threshold)")
        if not (math.isfinite(self.detail_strength) and self.detail_strength >= 0):
            bad("detail_strength", "must be >= 0")
        if not (math.isfinite(self.detail_radius) and self.detail_radius > 0):
            bad("detail_radius", "must be > 0 (pixels)")
        if not (math.isfinite(self.height) and self.height > 0):
            bad("height", "must be > 0")
        if self.width is not None and not (math.isfinite(self.width) and self.width > 0):
            bad("width", "must be > 0 or None")
        if not 8 <= int(self.resolution) <= 16384:
            bad("resolution", "must be in [8, 16384]")
        if self.projection not in ("orthographic", "perspective"):
            bad("projection", "must be 'orthographic' or 'perspective'")
        if not 0 < self.fov < 170:
            bad("fov", "must be in (0, 170) degrees")
        if not 0 <= self.margin < 0.25:
            bad("margin", "must be in [0, 0.25)")
        if self.solver not in ("auto", "multigrid", "direct"):
            bad("solver", "must be 'auto', 'multigrid' or 'direct'")
        if not 0 < self.solver_tol <= 1e-2:
            bad("solver_tol", "must be in (0, 1e-2]")



@dataclass(frozen=True)
class BasReliefResult:
    """A bas relief as a heightfield.

    Attributes
    ----------
    height : (H, W) float64 array
        Relief height per pixel in output units, in ``[0, params.height]``;
        the background holds ``background_level`` (0 unless the relief has
        hollows below the background plane).
    mask : (H, W) bool array
        Object pixels.
    pixel_size : float
        Output units per pixel (``params.width / max(H, W)``, or the model's
        pixel size when ``params.width`` is None).
    background_level : float
        Height of the background pixels.
    metrics : dict
        ``input_range`` (model units), ``output_range`` (output units),
        ``range_ratio`` (output over input range, both measured in pixels:
        the depth compression factor), ``silhouette_fraction`` (share of mask pixels with
        an edge clipped by the threshold; the outline against the background
        is not counted), ``normal_deviation_mean_deg``/``_p95_deg`` (inside
        the mask, output rescaled to the input's range, against the
        uncompressed depth map), ``solver``, ``solve_iterations``,
        ``solve_residual``, ``solve_time_s``, ``total_time_s``.
    params : BasReliefParams
    depth_map : DepthMap or None
        The depth map it was made from, when made from a mesh.
    """

    height: np.ndarray
    mask: np.ndarray
    pixel_size: float
    background_level: float
    metrics: dict
    params: BasReliefParams
    depth_map: object = field(default=None, repr=False)
