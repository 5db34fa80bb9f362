# SPDX-License-Identifier: GPL-3.0-or-later
"""VTK XML writers (parsed back with xml.etree and numpy) and the PNG slice."""

import xml.etree.ElementTree as ET

import numpy as np

from powderstream.cfd import FlowSolver, Grid
from powderstream.cfd.output import save_slice_png, write_field
from powderstream.outputs.vtk import decode_array, write_pvd, write_vtp, write_vtr


def _arrays(root):
    return {a.get("Name"): a for a in root.iter("DataArray")}


def test_vtr_roundtrip(tmp_path):
    x, y, z = np.linspace(0, 1, 4), np.linspace(0, 2, 3), np.linspace(-1, 0, 6)
    rng = np.random.default_rng(0)
    s = rng.standard_normal((5, 2, 3))
    v = rng.standard_normal((5, 2, 3, 3))
    m = rng.integers(0, 2, (5, 2, 3)).astype(bool)
    p = write_vtr(tmp_path / "f.vtr", x, y, z, cell_data={"s": s, "v": v, "m": m})
    root = ET.parse(p).getroot()
    assert root.get("type") == "RectilinearGrid" and root.get("header_type") == "UInt64"
    assert root.find("RectilinearGrid").get("WholeExtent") == "0 3 0 2 0 5"
    arr = _arrays(root)
    np.testing.assert_array_equal(decode_array(arr["s"].text, "Float64"), s.ravel())
    assert arr["v"].get("NumberOfComponents") == "3"
    np.testing.assert_array_equal(decode_array(arr["v"].text, "Float64").reshape(-1, 3), v.reshape(-1, 3))
    np.testing.assert_array_equal(decode_array(arr["m"].text, "UInt8"), m.ravel().astype(np.uint8))
    np.testing.assert_array_equal(decode_array(arr["z"].text, "Float64"), z)


def test_vtp_and_pvd(tmp_path):
    pts = np.arange(12.0).reshape(4, 3)
    d = np.array([1.0, 2.0, 3.0, 4.0])
    p = write_vtp(tmp_path / "p.vtp", pts, {"d": d, "vel": pts * 2})
    root = ET.parse(p).getroot()
    arr = _arrays(root)
    np.testing.assert_array_equal(decode_array(arr["Points"].text, "Float64").reshape(-1, 3), pts)
    np.testing.assert_array_equal(decode_array(arr["d"].text, "Float64"), d)
    np.testing.assert_array_equal(decode_array(arr["offsets"].text, "Int64"), [1, 2, 3, 4])
    q = write_pvd(tmp_path / "s.pvd", [(0.0, "p.vtp"), (1e-3, "p.vtp")])
    ds = ET.parse(q).getroot().find("Collection").findall("DataSet")
    assert [float(e.get("timestep")) for e in ds] == [0.0, 1e-3] and ds[1].get("file") == "p.vtp"


def test_field_vtr_and_png(tmp_path):
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (6, 4, 5))
    s = FlowSolver(g, 0.01, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=1.0)
    for _ in range(3):
        s.step()
    p = write_field(s, tmp_path / "gas.vtr", density=1.66)
    arr = _arrays(ET.parse(p).getroot())
    np.testing.assert_allclose(decode_array(arr["U"].text, "Float64").reshape(-1, 3),
                               s.cell_velocity().reshape(-1, 3))
    np.testing.assert_allclose(decode_array(arr["p_Pa"].text, "Float64"), 1.66 * np.array(s.p).ravel())
    png = save_slice_png(s, tmp_path / "slice.png", normal="z", position=0.5)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
