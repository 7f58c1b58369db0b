"""``spectral-relief view``: an interactive window on a mesh (where a display exists)."""

from __future__ import annotations

import os
from pathlib import Path

import click


def has_display() -> bool:
    """Tell whether a window can be opened: an X11 or Wayland display is set.

    Returns
    -------
    bool
    """
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@click.command("view")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=Path))
def command(mesh: Path) -> None:
    """Open MESH in an interactive open3d window (needs a display)."""
    from ..errors import RenderError

    if not has_display():
        raise RenderError("no display: DISPLAY and WAYLAND_DISPLAY are not set; use "
                          "'spectral-relief render MESH -o OUT.png' to render offscreen")
    import numpy as np

    from ..meshio.io import load

    m = load(mesh)
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - a dependency
        from ..errors import DependencyError

        raise DependencyError("view needs open3d") from exc
    tm = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(m.V)),
                                   o3d.utility.Vector3iVector(np.asarray(m.F, dtype=np.int32)))
    tm.compute_vertex_normals()
    try:
        o3d.visualization.draw_geometries([tm], window_name=f"spectral-relief: {mesh.name}",
                                          mesh_show_back_face=True)
    except Exception as exc:  # noqa: BLE001 - native failure, re-raised as ours
        raise RenderError(f"could not open a window: {exc}") from exc
