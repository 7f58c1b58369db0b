"""Parameters of the high-relief pipeline, validated once where they enter."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np

from ..errors import ParameterError

__all__ = ["ReliefParams", "SESSION_FIELDS", "SPECTRAL_FIELDS"]

# Fields a session can change without preparing the scene again.
SESSION_FIELDS = frozenset({
    "alpha", "silhouette", "gap", "envelope_resolution", "k", "beta", "depth", "plane_offset",
    "weight", "seed", "width", "base", "solid", "solid_resolution", "detail_scale", "detail",
    "denoise", "connect", "pseudo_weight",
    "clearance", "constraints", "reseat", "keep_hidden", "backend",
    "basis_size", "spectral_compression", "refine", "refine_patch"})
# The spectral solver's knobs (documented in one place: docs/solvers.md).
SPECTRAL_FIELDS = ("basis_size", "spectral_compression", "basis", "proxy_vertices",
                   "proxy_method", "refine", "refine_patch")

_CHOICES = {
    "method": ("envelope", "seed"),
    "laplacian": ("uniform", "cotan"),
    "constraints": ("hard", "soft"),
    "connect": ("push", "none", "nearest", "order"),
    "backend": ("auto", "cholmod", "superlu"),
    "solver": ("auto", "direct", "exact", "spectral"),
    "basis": ("auto", "exact", "proxy"),
    "solid": ("heightfield", "undercut"),
    "proxy_method": ("clustering", "clustering+quadric", "quadric"),
}
_RENAMED = {"full": "direct", "reduced": "spectral"}


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) \
        and bool(np.isfinite(v))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class ReliefParams:
    """Parameters of the high-relief pipeline; the CLI options map one to one.

    Every instance is valid: the constructor (and so ``dataclasses.replace``)
    checks each field and raises :class:`ParameterError` naming the first bad one.

    Two methods share the frame, the forced perspective, the depth budget's
    units and the finishing stages (hidden kept behind, snap, clip at the
    plane, the solid); the fields after ``method`` up to ``k`` are the
    envelope's own, ``k`` to ``solver`` (and the spectral knobs) the seed's.

    Attributes
    ----------
    method : {"envelope", "seed"}, default "envelope"
        ``envelope`` (:mod:`spectral_relief.relief.envelope`): the visible
        surface is the bas relief's gradient compression of the scene's front
        envelope, scaled to the full ``depth``, the hidden surface rebuilt
        behind it from its differential coordinates; x and y are the forced
        perspective's exactly.  Measured with reliefcheck on the 10 shared
        scans, front and auto views (issue 24, ``--width 120 --depth 8 --base
        2``, perspective strength 0.05): appearance 0.46-0.90, against the bas
        relief's 0.42-0.88 (at 5 mm); roughness gain at most 1.13.  ``seed``:
        DESIGN.md 4, k-means attenuation points pulled toward the plane and
        the reconstruction from differential coordinates, then the
        detail-keeping depth compression.  Fixed for a session.
    alpha : float, default 2.0
        Envelope: slope compression ``log(1 + alpha x) / alpha`` of the front
        map's gradients (>= 0; 0: none; the bas relief's ``alpha``).  Slopes
        are dimensionless (depth over x-y distance).
    silhouette : float, default 5.0
        Envelope: slopes above this are depth discontinuities (> 0): they are
        cut, so what lies behind a part across a gap melts up to it (the bas
        relief's ``silhouette``).
    gap : float, default 0.02
        Envelope: the step kept across a depth discontinuity, as a share of
        the depth (in [0, 0.5]), in the direction of the input's step, so a
        part that covers another across a depth gap stands out in front of
        it; parts in continuous contact (no discontinuity) get no step.
    envelope_resolution : int, default 800
        Envelope: grid points on the long side of the front map (>= 16).
        Detail finer than a grid cell is kept per vertex (its depth minus the
        map, scaled by the compression ratio).
    k : int, default 64
        Seed: number of k-means clusters, hence of attenuation points (>= 1, at
        most the number of visible vertices).  Each point is pulled to
        ``beta`` of its depth (less for flat clusters); the reconstruction
        spreads the pull, so more points pull more of the surface toward the
        plane.  Without ``depth`` the relief can still be as deep as the input
        where few points fall (see ``depth``).
    beta : float or sequence of k floats, default 0.1
        Seed: depth scale of the attenuation points (> 0), per cluster when a
        sequence (seed: ``s_i = [1, 1, beta_i]``).
    view : str or (3,) floats, default "auto"
        The side the viewer stands on, in the input's coordinates
        (:mod:`spectral_relief.geometry.camera`: a view vector points from the object
        toward the eye, in every command): ``auto`` (the axis of least extent,
        facing the side that shows more area), a named view (``front`` = the
        eye on +z looking along -z, ``back``, ``left``, ``right``, ``top``,
        ``bottom``), ``"x,y,z"`` or a vector.
    viewpoint : (3,) floats, optional
        The viewer's position, in the input's coordinates.  Default: on the
        view axis through the scene's centre, 2.5 bounding-box diagonals in
        front of the scene.  It must be in front of every vertex.
    perspective : bool, default True
        Apply the forced perspective.
    vanishing : (3,) floats, optional
        The vanishing point, in the input's coordinates.  Default: on the
        view axis, placed so that the back of the scene's bounding box
        shrinks by ``perspective_strength`` toward it.
    perspective_strength : float, default 0.05
        In (0, 1); used when ``vanishing`` is not given: the back of the
        scene's bounding box shrinks by this share toward the vanishing point.
        0.05 since issue 24 (it was 0.2): reliefcheck's appearance compares
        the relief with the orthographic input, and the deformation costs
        what it moves.  Measured with the envelope method on the 10 shared
        scans (front and auto views, ``--width 120 --depth 8 --base 2``,
        machine load 6-13): appearance +0.010 to +0.065 (mean +0.035) at 0.05
        against 0.2; high >= bas on 15 of 20 views against 6, all of issue
        24's targets on 11 against 5.  The perspective is kept, four times
        weaker; give 0.2 for the stronger effect.
    plane_offset : float, default 0.0
        Where the relief plane cuts the scene, as a fraction of the visible
        depth range: 0 puts it behind the deepest visible point, 0.5 halfway
        into the scene (what lies behind it is removed and counted).  In [0, 1).
    depth : float, optional
        Depth budget (> 0): the relief's maximum depth, in model units, or in
        millimetres when ``width`` is given.  Deeper results are compressed
        by a detail-keeping range compression.  None: no budget.
    width : float, optional
        Physical size of the result in mm (> 0): the result is scaled so that
        the longer side of its outline, as seen from the viewer, is ``width``
        (the same rule as the bas relief's ``width``).
    base : float, optional
        Thickness of the backing plate of the printable solid (> 0), in the
        output's units.  None: no solid.
    solid : {"heightfield", "undercut"}, default "heightfield"
        The kind of printable solid ``base`` makes
        (:func:`~spectral_relief.geometry.printable.relief_solid`).
        ``heightfield``: the front envelope seen by the viewer on the plate,
        undercuts filled (millable with a 3-axis tool), its walls on the
        relief surface's own outline (exact, no stair-steps).
        ``undercut``: the relief surface itself, overhangs kept, closed by
        walls dropped from its boundary into the plate (for 3D printing; it
        needs an edge-manifold, consistently oriented surface).
    laplacian : {"uniform", "cotan"}, default "uniform"
        Seed: operator of the differential coordinates (the seed uses uniform).
    constraints : {"soft", "hard"}, default "soft"
        Seed: ``soft``: the seed's energy (eq. 12), the attenuation points pulled
        with weight ``weight``; ``hard``: pinned exactly (the seed's literal
        option, which leaves pinhole dimples around each point).
    weight : float, default 10.0
        Seed: weight ``w`` of soft constraints (> 0).  Lower keeps more of each
        connected surface's shape and leaves more of the flattening to the
        depth budget, but a separate part's translation is not resisted by any
        shape, so at low weight parts slide against each other: measured with
        ``--width 120 --depth 8 --base 2`` seen from the front, w = 0.1 beat
        the hard solve on homer and the bunny (normal deviation 20.7 and 33.4
        degrees against 22.8 and 34.4) while a sheet 5 % in front of a sphere
        kept only 34 % of its visible vertices visible (w = 10: 100 %); see
        docs/quality.md.
    connect : {"push", "none", "nearest", "order"}, default "push"
        Seed: scenes of several parts (a single part is not affected).  ``push``
        moves each part forward as a whole, after the reconstruction, until
        it is at least ``clearance`` in front of the parts it overlaps in the
        view (:func:`~spectral_relief.relief.constraints.push_parts_forward`;
        on the demo scene still visible 0.921 -> 0.996, see
        docs/quality.md).  ``nearest`` ties each part to its nearest
        parts with weak pseudo-edges; ``order`` adds pseudo-edges between
        parts that overlap in the view, keeping the nearer one in front with
        a gap of at least ``clearance`` (see docs/quality.md for what it does
        and does not yet achieve); ``none``: parts are solved on their own.
    pseudo_weight : float, default 1.0
        Seed: weight of the pseudo-edges (> 0).
    clearance : float, default 0.02
        Seed with ``connect="push"`` or ``"order"``: least gap between overlapping parts, as a
        fraction of the relief's depth (>= 0).  Both methods: the gap behind the
        visible surface to which ``keep_hidden`` moves hidden vertices.
    detail : float, default 1.0
        Seed: scale of the detail layer kept by the depth budget (> 0; 1 = the
        seed: the detail keeps its full depth).
    denoise : float, default 1.0
        Seed: spectral denoising of the differential coordinates before the
        reconstruction, as a smoothing length in median edge lengths
        (>= 0; 0 = none): a heat filter ``exp(-t L)`` on the detail band, so
        that scan noise is not carried into the relief.
    seed : int, default 0
        Seed: seed of k-means.
    visibility_tol : float, default 1e-4
        Visibility tolerance, a fraction of the bounding-box diagonal.
    detail_scale : float, default 0.02
        Seed's depth compression: features smaller than this fraction of the
        bounding-box diagonal count as detail.
    solid_resolution : int, default 512
        Height samples on the long side of the heightfield solid's top (>= 8);
        its outline does not depend on it.
    reseat : bool, default True
        Seed: with ``plane_offset`` 0, translate the reconstructed relief along z so
        that its deepest visible vertex lies on the plane again (the
        reconstruction can sink hollows behind the plane, which the clip would
        cut out as holes).  False: clip as reconstructed (the seed's reading).
    keep_hidden : bool, default True
        After the depth budget, move the vertices the viewer did not see that
        came in front of the surface it saw back behind it, along their rays
        from the viewer (:func:`~spectral_relief.relief.occlusion.keep_hidden_behind`):
        the reconstruction keeps their curvature, and where depth is squeezed
        a hidden sheet folds through the visible one (rocker-arm, front view:
        still visible 0.656 -> 0.991).  False: the seed's relief, hidden
        folds and all.  Where it uncovers the visible surface, the outline
        can be left one grid cell wide: the solids of the teapot and spot
        (auto view) get 6 and 1 needles (docs/quality.md).
    backend : {"auto", "cholmod", "superlu"}, default "auto"
        Sparse direct solver (the seed's reconstruction, the envelope's hidden rebuild).
    solver : {"auto", "exact", "direct", "spectral"}, default "auto"
        Seed: the reconstruction (:mod:`spectral_relief.relief.solvers`): ``exact``
        (one factorisation of the grounded operator, hard and soft
        constraints through the constrained vertices' Green's functions),
        ``direct`` (a factorisation of the constrained system per solve),
        ``spectral`` (a truncated spectral basis; the knobs below).  ``auto``:
        ``exact`` when its factorisation fits in memory, else ``spectral``.
    basis_size, spectral_compression, basis, proxy_vertices, proxy_method, refine, refine_patch
        Seed, spectral solver only; see docs/solvers.md.  ``basis_size`` (default
        300) basis vectors; ``spectral_compression`` in [0, 1] flattens the
        low frequencies of the depth; ``basis`` ``auto|exact|proxy`` (auto:
        exact up to 60,000 vertices); ``proxy_vertices`` (>= 100) and
        ``proxy_method`` of the proxy; ``refine`` cycles of exact patch solves
        (None: 2 with an exact basis, 0 with a proxy); ``refine_patch``
        vertices per patch in multiples of n / basis_size.
    """

    method: str = "envelope"
    alpha: float = 2.0
    silhouette: float = 5.0
    gap: float = 0.02
    envelope_resolution: int = 800
    k: int = 64
    beta: float | Sequence[float] = 0.1
    view: str | Sequence[float] = "auto"
    viewpoint: Sequence[float] | None = None
    perspective: bool = True
    vanishing: Sequence[float] | None = None
    perspective_strength: float = 0.05
    plane_offset: float = 0.0
    depth: float | None = None
    width: float | None = None
    base: float | None = None
    solid: str = "heightfield"
    laplacian: str = "uniform"
    constraints: str = "soft"
    weight: float = 10.0
    connect: str = "push"
    pseudo_weight: float = 1.0
    clearance: float = 0.02
    detail: float = 1.0
    denoise: float = 1.0
    seed: int = 0
    visibility_tol: float = 1e-4
    detail_scale: float = 0.02
    reseat: bool = True
    keep_hidden: bool = True
    solid_resolution: int = 512
    backend: str = "auto"
    solver: str = "auto"
    basis_size: int = 300
    spectral_compression: float = 0.0
    basis: str = "auto"
    proxy_vertices: int = 20000
    proxy_method: str = "clustering"
    refine: int | None = None
    refine_patch: float = 2.0

    def __post_init__(self):
        def positive(name, allow_none=False):
            v = getattr(self, name)
            if v is None and allow_none:
                return
            if not (_is_number(v) and v > 0):
                raise ParameterError(f"{name} must be > 0, got {v!r}")

        if not _is_int(self.k) or self.k < 1:
            raise ParameterError(f"k must be an integer >= 1, got {self.k!r}")
        try:
            b = np.asarray(self.beta, dtype=np.float64)
        except (TypeError, ValueError):
            raise ParameterError(f"beta must be a number or k numbers, got {self.beta!r}") from None
        if b.ndim > 1 or (b.ndim == 1 and b.size != self.k):
            raise ParameterError(f"beta must be one number or k = {self.k} numbers, got {b.size}")
        if not np.all(np.isfinite(b)) or np.any(b <= 0):
            raise ParameterError(f"beta must be > 0, got {self.beta!r}")
        for name in ("depth", "width", "base"):
            positive(name, allow_none=True)
        for name in ("weight", "pseudo_weight", "visibility_tol", "detail_scale", "detail",
                     "refine_patch"):
            positive(name)
        for name in ("clearance", "denoise"):
            v = getattr(self, name)
            if not (_is_number(v) and v >= 0):
                raise ParameterError(f"{name} must be >= 0, got {v!r}")
        if not (_is_number(self.perspective_strength) and 0.0 < self.perspective_strength < 1.0):
            raise ParameterError("perspective_strength must be in (0, 1), "
                                 f"got {self.perspective_strength!r}")
        if not (_is_number(self.plane_offset) and 0.0 <= self.plane_offset < 1.0):
            raise ParameterError(f"plane_offset must be in [0, 1), got {self.plane_offset!r}")
        if self.solver in _RENAMED:
            raise ParameterError(f"solver {self.solver!r} is now called {_RENAMED[self.solver]!r}")
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ParameterError(f"{name} must be one of {allowed}, "
                                     f"got {getattr(self, name)!r}")
        if not _is_int(self.basis_size) or self.basis_size < 1:
            raise ParameterError(f"basis_size must be an integer >= 1, got {self.basis_size!r}")
        if self.refine is not None and (not _is_int(self.refine) or self.refine < 0):
            raise ParameterError(f"refine must be an integer >= 0, got {self.refine!r}")
        if not _is_int(self.proxy_vertices) or self.proxy_vertices < 100:
            raise ParameterError("proxy_vertices must be an integer >= 100, "
                                 f"got {self.proxy_vertices!r}")
        if not _is_int(self.seed):
            raise ParameterError(f"seed must be an integer, got {self.seed!r}")
        s = self.spectral_compression
        if not (_is_number(s) and 0.0 <= s <= 1.0):
            raise ParameterError(f"spectral_compression must be in [0, 1], got {s!r}")
        if s > 0 and self.solver not in ("spectral", "auto"):
            raise ParameterError("spectral_compression needs solver='spectral' (the other solvers "
                                 "have no spectral basis)")
        if not (_is_number(self.alpha) and self.alpha >= 0):
            raise ParameterError(f"alpha must be >= 0, got {self.alpha!r}")
        positive("silhouette")
        if not (_is_number(self.gap) and 0.0 <= self.gap <= 0.5):
            raise ParameterError(f"gap must be in [0, 0.5], got {self.gap!r}")
        if not _is_int(self.envelope_resolution) or self.envelope_resolution < 16:
            raise ParameterError("envelope_resolution must be an integer >= 16, got "
                                 f"{self.envelope_resolution!r}")
        if not _is_int(self.solid_resolution) or self.solid_resolution < 8:
            raise ParameterError("solid_resolution must be an integer >= 8, "
                                 f"got {self.solid_resolution!r}")

    @property
    def wants_spectral(self) -> bool:
        """Whether a spectral-only option asks for the spectral solver under ``auto``."""
        return self.solver == "spectral" or (self.solver == "auto"
                                             and self.spectral_compression > 0)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Return the names of the parameters, in declaration order.

        Returns
        -------
        tuple of str
        """
        return tuple(f.name for f in fields(cls))
