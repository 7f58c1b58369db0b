"""``spectral-relief decompress``: decode a .srz file into a mesh."""

from __future__ import annotations

import click

from ._common import emit, json_option


@click.command("decompress")
@click.argument("srz", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="Mesh file to write.")
@click.option("--connectivity", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Mesh whose faces the file was encoded with (when it does not embed them).")
@json_option
def command(srz, output, connectivity, as_json):
    """Decode SRZ (written by `compress`) into the mesh file OUTPUT."""
    import time

    from ..compression import decompress
    from ..io import load, save
    from ..mesh import Mesh

    from ..outputs import MESH_EXTS, check_output
    check_output(output, MESH_EXTS)
    faces = load(connectivity).faces if connectivity else None
    t0 = time.perf_counter()
    V, F = decompress(srz, faces=faces)
    out = save(Mesh(V, F), output)
    emit({"input": srz, "output": str(out), "vertices": int(V.shape[0]), "faces": int(F.shape[0]),
          "seconds": round(time.perf_counter() - t0, 3)}, as_json=as_json)
