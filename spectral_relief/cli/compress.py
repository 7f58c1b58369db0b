"""``spectral-relief compress``: Karni-Gotsman spectral compression into a .srz file."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("compress")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="The .srz file to write.")
@click.option("-k", "k", type=click.IntRange(min=1), required=True,
              help="Spectral coefficients kept per coordinate (over all patches).")
@click.option("--bits", type=click.IntRange(4, 24), default=12, show_default=True,
              help="Quantisation step: bounding-box diagonal / 2**bits.")
@click.option("--patch-size", type=click.IntRange(16, 4096), default=300, show_default=True,
              help="Largest patch, vertices.")
@click.option("--no-connectivity", is_flag=True,
              help="Do not embed the faces (the file references them by SHA-256; vertex order "
                   "kept).")
@click.option("--permutation", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Write the input vertex of every decoded vertex here (.npy): the decoded "
                   "vertex order is Draco's, not the input's.")
@json_option
def command(mesh, output, k, bits, patch_size, no_connectivity, permutation, as_json):
    """Encode MESH into OUTPUT (.srz)."""
    import time

    import numpy as np

    from ..compression import compress
    from ..meshio.io import load
    from ..meshio.outputs import check_output

    check_output(output, (".srz",))
    m = load(mesh)
    t0 = time.perf_counter()
    _memory_guard(mesh, m, k=k, patch_size=patch_size)
    rep = compress(m.vertices, m.faces, output, k=k, bits=bits, patch_size=patch_size,
                   connectivity="external" if no_connectivity else "draco")
    seconds = time.perf_counter() - t0
    perm = rep.pop("permutation")
    for key in ("reconstruction", "faces"):
        rep.pop(key)
    if permutation:
        np.save(permutation, perm)
    emit({"mesh": mesh, "output": output, **rep, "seconds": round(seconds, 3)}, as_json=as_json)


def _memory_guard(name: str, m, *, k: int, patch_size: int) -> None:
    """Fail before the coder allocates when its patches would not fit in memory.

    A bound that needs no partition (which took 2-3 s of the encode at 0.56M
    vertices): every patch has at most ``patch_size`` vertices; a patch
    solved densely holds about 5 ``s x s`` matrices (two at once, one per
    thread); a patch keeps ``n_p m_p`` floats of basis, and with
    ``m_p <= 1.5 + k n_p / n`` that sums to at most ``1.5 n + k s``; plus
    the codes and the per-vertex work arrays.
    """
    from ..operators.memory import require

    n = max(int(m.n_vertices), 1)
    ps = min(int(patch_size), n)
    need = 8 * (2 * 5 * ps * ps + (1.5 * n + k * ps) + 3 * k + 64 * n)
    require(int(need), what=f"{name}: compress",
            hint=f"its largest patch has {ps} vertices at most (of {n}); "
                 "give a smaller --patch-size")
