"""``spectral-relief decompress``: decode a .srz file (or a prefix of it) into a mesh."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("decompress")
@click.argument("srz", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=str), required=True,
              help="Mesh file to write.")
@click.option("--connectivity", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="Mesh whose faces the file was encoded with (when it does not embed them).")
@click.option("--coefficients", "coefficients", type=click.IntRange(min=1), default=None,
              help="Decode only the first N coefficients per coordinate (a coarser mesh; "
                   "reads only the first part of the file).")
@json_option
def command(srz, output, connectivity, coefficients, as_json):
    """Decode SRZ (written by `compress`) into the mesh file OUTPUT."""
    import time

    from ..compression import decode_srz
    from ..mesh import Mesh
    from ..meshio.io import load, save
    from ..meshio.outputs import MESH_EXTS, check_output
    check_output(output, MESH_EXTS)
    faces = load(connectivity).faces if connectivity else None
    t0 = time.perf_counter()
    d = decode_srz(srz, faces=faces, coefficients=coefficients)
    seconds = time.perf_counter() - t0
    out = save(Mesh(d.vertices, d.faces), output)
    emit({"input": srz, "output": str(out), "vertices": int(d.vertices.shape[0]),
          "faces": int(d.faces.shape[0]), "coefficients": d.coefficients,
          "total_coefficients": d.total_coefficients, "bytes_read": d.bytes_read,
          "vertex_order": d.vertex_order, "seconds": round(seconds, 3)}, as_json=as_json)
