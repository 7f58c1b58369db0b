"""``spectral-relief smooth``: spectral smoothing of a mesh's coordinates."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("smooth")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="Smoothed mesh file.")
@click.option("--lowpass", type=click.IntRange(min=1), default=None, metavar="M",
              help="Ideal low-pass: keep the first M frequencies.")
@click.option("--heat", type=click.FloatRange(min=0), default=None, metavar="T",
              help="Heat kernel exp(-T lambda).")
@click.option("--bandpass", type=(float, float), default=None, metavar="LOW HIGH",
              help="Butterworth band in eigenvalue units (with --keep-residual for detail work).")
@click.option("-k", "k", type=click.IntRange(min=1), default=None,
              help="Basis size (default: M for --lowpass, else 200).")
@click.option("--laplacian", type=click.Choice(["cotan", "uniform"]), default="cotan",
              show_default=True)
@click.option("--keep-residual", is_flag=True, help="Keep the frequencies above the basis.")
@click.option("--basis", "basis_path", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Use a basis .npz written by `eigen -o` for this mesh.")
@click.option("--cache/--no-cache", default=False, show_default=True,
              help="Use the on-disk basis cache.")
@json_option
def command(mesh, output, lowpass, heat, bandpass, k, laplacian, keep_residual, basis_path, cache,
            as_json):
    """Smooth MESH by filtering its coordinates' spectral coefficients."""
    import time

    import numpy as np

    from ..errors import ParameterError
    from ..meshio.io import load, save
    from ..spectral import SpectralBasis, compute_basis
    from ..spectral.filters import smooth

    if sum(x is not None for x in (lowpass, heat, bandpass)) != 1:
        raise ParameterError("give exactly one of --lowpass, --heat, --bandpass")
    from ..meshio.outputs import MESH_EXTS, check_output
    check_output(output, MESH_EXTS)
    m = load(mesh)
    t0 = time.perf_counter()
    if basis_path:
        B = SpectralBasis.load(basis_path)
        if B.mesh_hash != m.content_hash():
            raise ParameterError(f"{basis_path} was computed for another mesh than {mesh}")
    else:
        kk = k or (lowpass if lowpass is not None else 200)
        kk = min(kk, m.n_vertices)
        B = compute_basis(m.vertices, m.faces, kk, laplacian=laplacian,
                          cache=True if cache else None)
    t1 = time.perf_counter()
    V2 = smooth(m.vertices, m.faces, basis=B, lowpass=lowpass, heat=heat,
                bandpass=tuple(bandpass) if bandpass else None, keep_residual=keep_residual)
    out = save(m.with_vertices(V2), output)
    diag = float(np.linalg.norm(np.ptp(m.vertices, axis=0)))
    emit({"mesh": mesh, "output": str(out), "vertices": m.n_vertices, "k": B.k,
          "filter": ("lowpass" if lowpass is not None
                     else "heat" if heat is not None else "bandpass"),
          "basis_seconds": round(t1 - t0, 3),
          "filter_seconds": round(time.perf_counter() - t1, 3),
          "rms_displacement_over_diagonal":
              float(np.sqrt(np.mean(np.sum((V2 - m.vertices) ** 2, 1))) / diag)},
         as_json=as_json)
