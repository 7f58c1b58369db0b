"""``spectral-relief eigen``: the lowest Laplacian eigenpairs of a mesh."""

from __future__ import annotations

import click

from .common import emit, json_option, progress_enabled


@click.command("eigen")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-k", "k", type=click.IntRange(min=1), required=True, help="Number of eigenpairs.")
@click.option("--laplacian", type=click.Choice(["cotan", "uniform"]), default="cotan",
              show_default=True,
              help="Cotangent Laplacian with Voronoi mass, or the graph Laplacian (M = I).")
@click.option("--method", type=click.Choice(["auto", "arpack", "block", "dense"]), default="auto",
              show_default=True, help="Eigensolver (see spectral_relief.spectral.basis).")
@click.option("--backend", type=click.Choice(["auto", "cholmod", "superlu"]), default="auto",
              show_default=True, help="Sparse factorisation of L - sigma M.")
@click.option("--sigma", type=float, default=None, help="Negative shift (default: automatic).")
@click.option("--tol", type=float, default=None,
              help="Convergence tolerance (default: 1e-10 arpack, 1e-8 block).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the start vector.")
@click.option("--cache/--no-cache", default=False, show_default=True,
              help="Reuse/store the basis in the on-disk cache ($SPECTRAL_RELIEF_CACHE).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Write the basis to this .npz file.")
@click.option("--render", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Render a sheet of the first eigenvectors (colour on the mesh) to this PNG.")
@json_option
def command(mesh, k, laplacian, method, backend, sigma, tol, seed, cache, output, render, as_json):
    """Compute the K lowest eigenpairs of the Laplacian of MESH.

    Prints the eigenvalues, the timings and the relative residuals
    |L phi - lambda M phi| / |lambda M phi| of the returned pairs.
    """
    import time

    import numpy as np

    from ..meshio.io import load
    from ..meshio.outputs import IMAGE_EXTS, check_output
    from ..meshops.description import check_surface
    from ..operators.laplacian import laplacian as operators
    from ..operators.memory import estimate_eigen, require
    from ..spectral.compute import compute_basis, orthonormality_error, residuals
    from .selfcheck import check_eigenpairs, check_foreground

    if output:
        check_output(output, (".npz",))
    if render:
        check_output(render, IMAGE_EXTS, option="--render")
    m = load(mesh)
    check_surface(m.vertices, m.faces, name=mesh)
    require(estimate_eigen(m.n_vertices, k=k, method=method), what=f"{mesh}: eigen -k {k}",
            hint="ask for fewer eigenpairs or decimate the mesh (spectral-relief clean --decimate)")
    t0 = time.perf_counter()
    say = None
    if progress_enabled():  # a terminal: say what the solver is doing, with the time so far
        say = lambda stage: click.echo(f"eigen: {time.perf_counter() - t0:6.1f} s  {stage} ...",  # noqa: E731
                                       err=True)
    B = compute_basis(m.vertices, m.faces, k, laplacian=laplacian, sigma=sigma, tol=tol, seed=seed,
                      backend=backend, method=method, cache=True if cache else None, progress=say)
    seconds = time.perf_counter() - t0
    used = np.zeros(m.n_vertices, bool)
    used[m.faces.reshape(-1)] = True
    # Residuals on the operators of the vertices that faces use (see spectral notes).
    remap = np.cumsum(used) - 1
    L, _ = operators(m.vertices[used], remap[m.faces], kind=laplacian)
    sub = type(B)(B.eigenvalues, B.eigenvectors[used], B.mass[used][:, used], B.laplacian_kind,
                  B.mesh_hash, B.info)
    res = residuals(sub, L)
    orth = orthonormality_error(sub)
    check_eigenpairs(res, orth, name=mesh)  # before anything is written
    report = {"mesh": mesh, "vertices": m.n_vertices, "k": B.k, "laplacian": laplacian,
              "method": B.info.get("method"), "backend": B.info.get("backend"),
              "seconds": round(seconds, 3), "max_residual": float(res.max()),
              "orthonormality_error": orth,
              "eigenvalues": [float(f"{x:.10g}") for x in B.eigenvalues]}
    if output:
        report["output"] = str(B.save(output))
    if render:
        try:
            from ..render import eigenvector_sheet, save_png
        except ImportError as exc:
            from ..errors import DependencyError

            raise DependencyError(f"--render needs spectral_relief.render ({exc})") from exc
        # the first non-constant eigenvectors, up to 8 panels
        idx = list(range(1 if B.k > 1 else 0, min(B.k, 9)))
        img = eigenvector_sheet(m.vertices, m.faces, B.eigenvectors, idx, eigenvalues=B.eigenvalues,
                                title=f"{mesh}: {laplacian} eigenvectors")
        check_foreground(img, name=mesh)
        report["render"] = str(save_png(img, render))
    emit(report, as_json=as_json, title=None)
