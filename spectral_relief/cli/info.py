"""``spectral-relief info``: describe a mesh."""

from __future__ import annotations

import click

from .common import emit, json_option


@click.command("info")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@json_option
def command(mesh: str, as_json: bool) -> None:
    """Print vertices, faces, components, boundary, manifoldness, genus, size of MESH."""
    from ..meshio.io import load
    from ..meshops.description import describe

    d = describe(load(mesh))
    emit({"file": mesh, **d.as_dict()}, as_json=as_json)
