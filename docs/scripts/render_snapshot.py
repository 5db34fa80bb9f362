# SPDX-License-Identifier: GPL-3.0-or-later
"""Render the picture of a run shown on the "What the results mean" page.

    python docs/scripts/render_snapshot.py RESULTS_DIR docs/_static/stream_snapshot.png

A matplotlib rendering of the snapshot data a run writes (``particles/*.vtp`` and ``gas/*.vtr``,
the VTK XML files ParaView opens, read back with :func:`powderstream.outputs.vtk.decode_array`; or
their ``.npz`` form, written when the VTK writer is not installed). Left: the gas speed in the plane y = 0 with the
nozzle body (grey) and the particles within +-0.75 mm of that plane; right: every particle in flight
projected onto the x-z plane, coloured by its speed. Not run at docs build time (it needs a run); the
PNG is committed with the command that made it in its caption.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def _last(folder: Path, stem: str) -> Path:
    files = sorted(folder.glob(f"{stem}_*.vt?")) or sorted(folder.glob(f"{stem}_*.npz"))
    if not files:
        raise SystemExit(f"no {stem}_* snapshot in {folder}")
    return files[-1]


def _read_vtk(path: Path) -> dict[str, np.ndarray]:
    """The DataArrays of one of our VTK XML files (inline base64), by name, reshaped."""
    import xml.etree.ElementTree as ET

    from powderstream.outputs.vtk import decode_array

    root = ET.parse(path).getroot()
    out: dict[str, np.ndarray] = {}
    piece = root.find(".//Piece")
    for parent in piece.iter():
        for da in parent.findall("DataArray"):
            a = decode_array(da.text or "", da.get("type"))
            nc = int(da.get("NumberOfComponents", "1"))
            name = da.get("Name")
            if parent.tag == "Coordinates":
                name = {0: "x_faces", 1: "y_faces", 2: "z_faces"}[len([k for k in out if k.endswith("_faces")])]
            out[name] = a.reshape(-1, nc) if nc > 1 else a
    if root.get("type") == "RectilinearGrid":
        nx, ny, nz = len(out["x_faces"]) - 1, len(out["y_faces"]) - 1, len(out["z_faces"]) - 1
        for k in ("velocity", "body_force"):
            out[k] = out[k].reshape(nz, ny, nx, 3)
        for k in ("p", "solid"):
            out[k] = out[k].reshape(nz, ny, nx)
        out["solid"] = out["solid"].astype(bool)
    else:
        out["position"] = out.pop("Points")
    return out


def _load(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".npz":
        d = np.load(path)
        return {k: d[k] for k in d.files}
    return _read_vtk(path)


def render(results: Path, png: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = _load(_last(results / "particles", "particles"))
    g = _load(_last(results / "gas", "gas"))
    xf, yf, zf = g["x_faces"], g["y_faces"], g["z_faces"]
    yc = 0.5 * (yf[1:] + yf[:-1])
    j = int(np.argmin(np.abs(yc)))  # the cell row through the axis
    speed = np.linalg.norm(g["velocity"][:, j, :, :], axis=-1)  # (nz, nx) [m/s]
    solid = g["solid"][:, j, :]
    pos, vel, d = p["position"], p["velocity"], p["diameter"]
    sp = np.linalg.norm(vel, axis=1)

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 5.2), sharey=True)
    m = a.pcolormesh(xf * 1e3, zf * 1e3, np.ma.masked_where(solid, speed), cmap="viridis", shading="flat")
    a.pcolormesh(xf * 1e3, zf * 1e3, np.ma.masked_where(~solid, np.ones_like(speed)), cmap="Greys",
                 vmin=0, vmax=2, shading="flat")
    fig.colorbar(m, ax=a, label="gas speed |u| [m/s]", shrink=0.8)
    near = np.abs(pos[:, 1]) < 0.75e-3
    a.scatter(pos[near, 0] * 1e3, pos[near, 2] * 1e3, s=3, c="w", edgecolors="none")
    a.set_title("gas speed at y = 0, particles |y| < 0.75 mm")
    a.set_xlabel("x [mm]")
    a.set_ylabel("z [mm] (from the tip face)")
    sc = b.scatter(pos[:, 0] * 1e3, pos[:, 2] * 1e3, s=(d / d.max()) * 6, c=sp, cmap="plasma", edgecolors="none")
    fig.colorbar(sc, ax=b, label="particle speed [m/s]", shrink=0.8)
    b.set_title(f"all {len(d)} particles in flight (x-z projection)")
    b.set_xlabel("x [mm]")
    for ax in (a, b):
        ax.set_aspect("equal")
        ax.set_xlim(xf[0] * 1e3, xf[-1] * 1e3)
        ax.set_ylim(zf[-1] * 1e3, zf[0] * 1e3)  # nozzle on top, as on the machine
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    return f"{len(d)} particles, gas field of {g['velocity'].shape[0] * g['velocity'].shape[1] * g['velocity'].shape[2]} cells"


if __name__ == "__main__":
    print(render(Path(sys.argv[1]), Path(sys.argv[2])))
