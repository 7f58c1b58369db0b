"""``spectral-relief compress``: Karni-Gotsman spectral geometry compression."""

from __future__ import annotations

import click

from ._common import emit, json_option


@click.command("compress")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="The .srz file to write.")
@click.option("-k", "k", type=click.IntRange(min=1), required=True,
              help="Spectral coefficients kept per coordinate (over all patches).")
@click.option("--bits", type=click.IntRange(2, 24), default=10, show_default=True,
              help="Bits per quantised coefficient.")
@click.option("--patch-size", type=click.IntRange(min=16), default=1000, show_default=True,
              help="Target vertices per patch.")
@click.option("--no-connectivity", is_flag=True,
              help="Do not embed the faces (the file references them by SHA-256).")
@json_option
def command(mesh, output, k, bits, patch_size, no_connectivity, as_json):
    """Encode the geometry of MESH into OUTPUT (.srz)."""
    import time

    from ..compression import compress
    from ..io import load
    from ..outputs import check_output

    check_output(output, (".srz",))
    m = load(mesh)
    t0 = time.perf_counter()
    _memory_guard(mesh, m, k=k, patch_size=patch_size)
    rep = compress(m.vertices, m.faces, output, k=min(k, m.n_vertices), bits=bits,
                   patch_size=patch_size, embed_faces=not no_connectivity)
    rep.pop("reconstruction")
    emit({"mesh": mesh, "output": output, "vertices": m.n_vertices, **rep,
          "seconds": round(time.perf_counter() - t0, 3)}, as_json=as_json)


def _memory_guard(name: str, m, *, k: int, patch_size: int) -> None:
    """Fail before the coder allocates when its patches would not fit in memory."""
    import numpy as np

    from ..compression import partition
    from ..memory import estimate_compress, require

    sizes = np.bincount(partition(m.n_vertices, m.faces, patch_size=patch_size))
    require(estimate_compress(sizes, k=k), what=f"{name}: compress",
            hint=f"its largest patch has {int(sizes.max())} vertices (of {m.n_vertices}); "
                 "remove unreferenced vertices and small pieces first (spectral-relief clean) "
                 "or give a smaller --patch-size")
