"""Result files of a run: plane crossings (HDF5), summary.json, ParaView XML (VTK).

* :mod:`powderstream.outputs.planes`  - the plane-crossing container and its HDF5 form
* :mod:`powderstream.outputs.summary` - summary.json, every figure with its unit
* :mod:`powderstream.outputs.vtk`     - .vtr (gas field), .vtp (particles), .pvd (series)
"""
