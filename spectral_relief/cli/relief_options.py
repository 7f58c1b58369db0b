"""The relief options shared by ``relief`` and ``tune``.

Their defaults are taken from :class:`~spectral_relief.relief.ReliefParams`
(one source of truth).

Options marked ``advanced`` are hidden from ``--help`` and shown by
``--help-all`` (the spectral solver's knobs are also described in
docs/solvers.md).
"""

from __future__ import annotations

from dataclasses import fields

import click

from .common import parse_vector, parse_view

__all__ = ["relief_options", "help_all_option", "params_from_options", "DEFAULTS"]


def _defaults() -> dict:
    from ..relief.params import ReliefParams

    return {f.name: f.default for f in fields(ReliefParams)}


DEFAULTS = _defaults()


def _beta(ctx, param, value):
    if value is None:
        return None
    try:
        vals = tuple(float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter("give a number, or k numbers separated by commas") from None
    return vals[0] if len(vals) == 1 else vals


def _show_all(ctx, param, value):
    if not value or ctx.resilient_parsing:
        return
    for p in ctx.command.params:
        p.hidden = False
    click.echo(ctx.get_help())
    ctx.exit(0)


help_all_option = click.option("--help-all", is_flag=True, expose_value=False, is_eager=True,
                                callback=_show_all,
                                help="Show every option, the advanced ones too, and exit.")

D = DEFAULTS
# (decls, kwargs, advanced); the first group is what --help shows.
_OPTIONS = [
    (("--width",), dict(type=float, default=None,
                        help="Size in mm: the longer side of the outline as seen from the viewer "
                             "(the same rule as basrelief --width)."), False),
    (("--depth",), dict(type=float, default=None,
                        help="Depth budget: the relief's maximum depth (mm with --width, else "
                             "model units)."), False),
    (("--base",), dict(type=float, default=None,
                       help="Write a printable solid on a backing plate this thick (output "
                            "units)."),
     False),
    (("--solid",), dict(type=click.Choice(["heightfield", "undercut"]), default=D["solid"],
                        show_default=True,
                        help="With --base: heightfield (what the viewer sees on the plate, "
                             "undercuts filled; for milling) or undercut (the relief surface "
                             "itself, overhangs kept; for 3D printing)."), False),
    (("--view",), dict(default=D["view"], show_default=True, callback=parse_view,
                       help="The side the viewer stands on: auto (the axis of least extent, the "
                            "side showing more surface), front|back|left|right|top|bottom, or "
                            "X,Y,Z pointing from the object toward the eye (as in render "
                            "--view)."), False),
    (("--method",), dict(type=click.Choice(["envelope", "seed"]), default=D["method"],
                         show_default=True,
                         help="envelope: the bas relief's gradient compression of the visible "
                              "envelope, scaled to the full --depth, hidden surface rebuilt behind "
                              "it; seed: the seed's k-means attenuation and reconstruction (the "
                              "options marked 'seed')."), False),
    (("--alpha",), dict(type=float, default=D["alpha"], show_default=True,
                        help="envelope: slope compression log(1 + alpha x) / alpha (0: none)."),
     False),
    (("--silhouette",), dict(type=float, default=D["silhouette"], show_default=True,
                             help="envelope: slopes above this are depth discontinuities, cut."),
     False),
    (("--gap",), dict(type=float, default=D["gap"], show_default=True,
                      help="envelope: step kept where one part covers another across a depth "
                           "gap, as a share of the depth, in [0, 0.5]; continuous contact gets "
                           "none."), False),
    (("--envelope-resolution",), dict(type=int, default=D["envelope_resolution"],
                                      show_default=True,
                                      help="envelope: grid points on the long side of the front "
                                           "map."), True),
    (("--k",), dict(type=int, default=D["k"], show_default=True,
                    help="seed: attenuation points (k-means clusters), each pulled to --beta of "
                         "its depth: more points pull more of the surface toward the plane. "
                         "Without --depth the relief can stay as deep as the input where few "
                         "points fall; --depth sets the depth."), False),
    (("--beta",), dict(default=str(D["beta"]), show_default=True, callback=_beta,
                       help="seed: depth scale of the attenuation points (> 0); one value or k "
                            "values a,b,..."), True),
    (("--constraints",), dict(type=click.Choice(["soft", "hard"]), default=D["constraints"],
                              show_default=True,
                              help="seed: soft: attenuation points pulled with --weight (the "
                                   "seed's energy, no dimples); hard: pinned exactly (the seed's "
                                   "literal option; leaves a pinhole dimple at each "
                                   "point)."), True),
    (("--weight",), dict(type=float, default=D["weight"], show_default=True,
                         help="seed: weight of soft constraints (> 0)."), True),
    (("--detail",), dict(type=float, default=D["detail"], show_default=True,
                         help="seed: scale of the detail layer the depth budget keeps (1 = the "
                              "seed: full depth; below 1 softens scan texture)."), True),
    (("--denoise",), dict(type=float, default=D["denoise"], show_default=True,
                          help="seed: smooth scan noise out of the depth before the "
                               "reconstruction, over this many edge lengths (0: off)."), True),
    (("--connect",), dict(type=click.Choice(["push", "none", "nearest", "order"]),
                          default=D["connect"], show_default=True,
                          help="seed: separate parts: push moves a part forward as a whole until "
                               "it is in front of the parts it overlaps in the view; nearest ties "
                               "each to its nearest parts; order keeps overlapping parts in order "
                               "with pseudo-edges (bending them); none solves them on their own."),
     True),
    (("--plane-offset",), dict(type=float, default=D["plane_offset"], show_default=True,
                               help="Move the relief plane into the scene, as a share of the "
                                    "visible depth range, in [0, 1); what lies behind is cut off."),
     False),
    (("--no-perspective",), dict(is_flag=True, help="No forced perspective."), False),
    (("--solver",), dict(type=click.Choice(["auto", "exact", "direct", "spectral"]),
                         default=D["solver"], show_default=True,
                         help="seed: reconstruction: exact (one factorisation, exact hard or soft "
                              "constraints), direct, spectral (truncated basis; its options in "
                              "--help-all); auto: exact when it fits in memory."), False),
    # advanced
    (("--viewpoint",), dict(default=None, callback=parse_vector, metavar="X,Y,Z",
                            help="Viewer position in the input's coordinates (default: on the view "
                                 "axis, 2.5 diagonals away)."), True),
    (("--vanishing",), dict(default=None, callback=parse_vector, metavar="X,Y,Z",
                            help="Vanishing point of the forced perspective, input coordinates."),
     True),
    (("--perspective-strength",), dict(type=float, default=D["perspective_strength"],
                                       show_default=True,
                                       help="Without --vanishing: how much the back of the scene "
                                            "shrinks, in (0, 1)."), True),
    (("--clearance",), dict(type=float, default=D["clearance"], show_default=True,
                            help="seed --connect push or order: least gap between overlapping "
                                 "parts; both methods: how far --keep-hidden moves hidden surface "
                                 "behind the visible one; a share of the depth."), True),
    (("--pseudo-weight",), dict(type=float, default=D["pseudo_weight"], show_default=True,
                                help="seed: weight of the pseudo-edges between parts."), True),
    (("--solid-resolution",), dict(type=int, default=D["solid_resolution"], show_default=True,
                                   help="Grid points on the long side of the solid's top."), True),
    (("--laplacian",), dict(type=click.Choice(["uniform", "cotan"]), default=D["laplacian"],
                            show_default=True, help="seed: operator of the differential "
                                                    "coordinates."),
     True),
    (("--seed",), dict(type=int, default=D["seed"], show_default=True,
                       help="seed: seed of k-means."), True),
    (("--backend",), dict(type=click.Choice(["auto", "cholmod", "superlu"]), default=D["backend"],
                          show_default=True, help="Sparse direct solver (the seed's "
                                                  "reconstruction, the envelope's hidden "
                                    "rebuild)."), True),
    (("--no-reseat",), dict(is_flag=True,
                            help="seed: clip the reconstruction as it is, even where it sinks "
                                 "visible parts behind the plane."), True),
    (("--keep-hidden/--no-keep-hidden",), dict(
        default=D["keep_hidden"], show_default=True,
        help="Move hidden surface that the solve folded in front of the visible surface back "
             "behind it, along the viewer's rays; --no-keep-hidden leaves the folds "
             "(docs/quality.md)."), True),
    (("--basis-size",), dict(type=int, default=D["basis_size"], show_default=True,
                             help="seed, spectral solver: basis vectors m."), True),
    (("--spectral-compression",), dict(type=float, default=D["spectral_compression"],
                                       show_default=True,
                                       help="seed, spectral solver: flatten the low frequencies "
                                            "of the depth by up to this share, in [0, 1]."), True),
    (("--basis", "basis_kind"), dict(type=click.Choice(["auto", "exact", "proxy"]),
                                     default=D["basis"], show_default=True,
                                     help="seed, spectral solver: the mesh's own eigenbasis or one "
                                          "lifted from a decimated proxy (auto: exact up to "
                                          "60,000 vertices)."), True),
    (("--proxy-vertices",), dict(type=int, default=D["proxy_vertices"], show_default=True,
                                 help="seed, spectral solver: vertices of the proxy."), True),
    (("--proxy-method",), dict(type=click.Choice(["clustering", "clustering+quadric", "quadric"]),
                               default=D["proxy_method"], show_default=True,
                               help="seed, spectral solver: decimation of the proxy."), True),
    (("--refine",), dict(type=int, default=None,
                         help="seed, spectral solver: cycles of exact patch solves after the basis "
                              "solve (default 2 with an exact basis, 0 with a proxy)."), True),
    (("--refine-patch",), dict(type=float, default=D["refine_patch"], show_default=True,
                               help="seed, spectral solver: vertices per refinement patch, in "
                                    "multiples of n / m."), True),
]

# Options a session fixes (tune takes them on its command line only).
FIXED_ONLY = {"--method", "--viewpoint", "--vanishing", "--perspective-strength", "--laplacian",
              "--solver", "--basis", "--proxy-vertices", "--proxy-method", "--no-perspective",
              "--view"}


def relief_options(func):
    """Decorate a click command with every relief option.

    The advanced ones are hidden from ``--help`` (``relief --help-all``
    lists them); every option maps onto a :class:`ReliefParams` field
    (:func:`params_from_options`).

    Parameters
    ----------
    func : callable
        The click command function.

    Returns
    -------
    callable
        ``func`` with the options attached.
    """
    for decls, kwargs, advanced in reversed(_OPTIONS):
        func = click.option(*decls, hidden=advanced, **kwargs)(func)
    return func


def params_from_options(opts: dict):
    """Build the :class:`ReliefParams` of parsed options (validated by its constructor).

    Parameters
    ----------
    opts : dict
        The relief options as click parsed them (keyword names of
        :func:`relief_options`).

    Returns
    -------
    ReliefParams

    Raises
    ------
    ParameterError
        When a value is out of its range.
    """
    from ..relief.params import ReliefParams

    o = dict(opts)
    o["perspective"] = not o.pop("no_perspective", False)
    o["reseat"] = not o.pop("no_reseat", False)
    o["basis"] = o.pop("basis_kind", D["basis"])
    if o.get("beta") is None:
        o["beta"] = D["beta"]
    names = set(ReliefParams.field_names())
    return ReliefParams(**{k: v for k, v in o.items() if k in names})
