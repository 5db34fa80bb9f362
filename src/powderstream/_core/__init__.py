"""The compiled C++ core of powderstream (built by scikit-build-core + nanobind).

One extension module per solver layer, mirroring ``cpp/``:

* ``_common``   - build information and OpenMP thread control
* ``_dem``      - discrete elements for the powder (``cpp/dem``)
* ``_cfd``      - incompressible PISO finite-volume solver (``cpp/cfd``)
* ``_coupling`` - gas <-> particle exchange (``cpp/coupling``)
"""

from . import _common

__all__ = ["_common"]
