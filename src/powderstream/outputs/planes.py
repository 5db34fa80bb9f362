# SPDX-License-Identifier: GPL-3.0-or-later
"""Plane-crossing records: one row per particle crossing of a plane z = const (DESIGN section 7).

The simulation's plane recorder (which only reads the particle state) fills a
:class:`PlaneCrossings` from arrays; every stream metric of :mod:`powderstream.post` is computed
from it. Columns are 1-D numpy arrays of equal length (developer contract section 4):

=============  =======  ====================================================================
column         dtype    meaning [unit]
=============  =======  ====================================================================
plane          int32    index into ``planes_z`` of the plane crossed [-]
x, y           float64  crossing point in the nozzle frame [m] (z is the plane's standoff)
vx, vy, vz     float64  particle velocity at the crossing [m/s]
diameter       float64  particle diameter [m]
time           float64  simulated time of the crossing [s]
particle_id    int64    particle identifier (unique over the run) [-]
fraction       int32    outlet-BC size-fraction index of the particle [-]
collided       bool     the particle had >= 1 particle-particle collision before crossing
=============  =======  ====================================================================

Frame (DESIGN section 2): z is the nozzle axis, positive from the tip toward the workpiece, the
tip centre is the origin. A particle that crosses a plane twice (a rebound) gives two rows; the
sign of ``vz`` tells the direction.

Storage: HDF5 via h5py, one dataset per column with its unit as the ``unit`` attribute, the
plane standoffs as dataset ``planes_z``, free metadata (scalars and strings: the recorded time
window, the material density, ...) as attributes of the file's root group. A save/load round
trip is bit-identical.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from powderstream.errors import PowderstreamError

__all__ = ["COLUMNS", "PlaneCrossings", "PlaneDataError"]

#: Column name -> (numpy dtype, unit). The order is the order of the HDF5 datasets.
COLUMNS: dict[str, tuple[np.dtype, str]] = {
    "plane": (np.dtype(np.int32), "1"),
    "x": (np.dtype(np.float64), "m"),
    "y": (np.dtype(np.float64), "m"),
    "vx": (np.dtype(np.float64), "m/s"),
    "vy": (np.dtype(np.float64), "m/s"),
    "vz": (np.dtype(np.float64), "m/s"),
    "diameter": (np.dtype(np.float64), "m"),
    "time": (np.dtype(np.float64), "s"),
    "particle_id": (np.dtype(np.int64), "1"),
    "fraction": (np.dtype(np.int32), "1"),
    "collided": (np.dtype(np.bool_), "1"),
}

_FORMAT = "powderstream.plane_crossings"
_FORMAT_VERSION = 1


class PlaneDataError(PowderstreamError):
    """Plane-crossing data that break a rule (lengths, dtypes, plane indices, file format)."""


def _meta_value(key: str, value: Any) -> Any:
    """Check that a metadata value can be stored as an HDF5 attribute and read back equal."""
    if isinstance(value, (bool, np.bool_, int, np.integer, float, np.floating, str)):
        return value
    arr = np.asarray(value)
    if arr.dtype.kind in "biuf" and arr.ndim == 1:
        return arr
    raise PlaneDataError(
        f"PlaneCrossings.meta[{key!r}] = {value!r}: metadata must be a number, a string or a 1-D "
        "numeric array"
    )


@dataclasses.dataclass(frozen=True, eq=False)
class PlaneCrossings:
    """Particle crossings of the measurement planes z = ``planes_z[plane]``.

    Build it with :meth:`from_arrays` (checks lengths, casts dtypes, checks plane indices) or
    :meth:`empty`; combine with :meth:`concat`; select with :meth:`select`.
    ``meta`` holds run metadata that travel with the data (e.g. ``t_start``, ``t_end`` [s] of the
    recorded window, ``particle_density`` [kg/m^3]).
    """

    planes_z: np.ndarray
    plane: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    diameter: np.ndarray
    time: np.ndarray
    particle_id: np.ndarray
    fraction: np.ndarray
    collided: np.ndarray
    meta: dict = dataclasses.field(default_factory=dict)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(cls, planes_z: Iterable[float], *, meta: dict | None = None, **columns: Any) -> PlaneCrossings:
        """Container from column arrays (any array-like; cast to the contract dtypes).

        All eleven columns of :data:`COLUMNS` are required (a run without collision detection
        passes ``collided`` all False).
        """
        pz = np.ascontiguousarray(planes_z, dtype=np.float64).reshape(-1)
        if pz.size == 0 or not np.all(np.isfinite(pz)):
            raise PlaneDataError(f"planes_z = {pz!r}: need at least one plane, finite standoffs [m]")
        if np.any(np.diff(pz) <= 0):
            raise PlaneDataError(f"planes_z = {pz!r}: plane standoffs must be strictly increasing [m]")
        unknown = set(columns) - set(COLUMNS)
        if unknown:
            raise PlaneDataError(f"PlaneCrossings columns {sorted(unknown)}: unknown; accepted {list(COLUMNS)}")
        missing = [c for c in COLUMNS if c not in columns]
        if missing:
            raise PlaneDataError(f"PlaneCrossings columns {missing}: missing (all of {list(COLUMNS)} are required)")
        cols = {}
        n = None
        for name, (dtype, _unit) in COLUMNS.items():
            raw = np.asarray(columns[name])
            if raw.ndim != 1:
                raise PlaneDataError(f"PlaneCrossings.{name} shape {raw.shape}: must be 1-D")
            if dtype.kind in "iu" and raw.dtype.kind == "f":
                if raw.size and not np.all(raw == np.round(raw)):
                    raise PlaneDataError(f"PlaneCrossings.{name}: integer column given non-integer values")
            arr = np.ascontiguousarray(raw, dtype=dtype)
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise PlaneDataError(
                    f"PlaneCrossings.{name} length {arr.size}: every column must have the same length ({n})"
                )
            cols[name] = arr
        if n and (cols["plane"].min() < 0 or cols["plane"].max() >= pz.size):
            raise PlaneDataError(
                f"PlaneCrossings.plane range [{cols['plane'].min()}, {cols['plane'].max()}]: must index "
                f"planes_z (0..{pz.size - 1})"
            )
        for name in ("x", "y", "vx", "vy", "vz", "diameter", "time"):
            if n and not np.all(np.isfinite(cols[name])):
                raise PlaneDataError(f"PlaneCrossings.{name}: contains NaN or inf")
        if n and np.any(cols["diameter"] <= 0):
            raise PlaneDataError("PlaneCrossings.diameter: diameters must be > 0 [m]")
        meta = {k: _meta_value(k, v) for k, v in (meta or {}).items()}
        return cls(planes_z=pz, meta=meta, **cols)

    @classmethod
    def from_dem_records(cls, planes_z: Iterable[float], rec: dict, *, fraction: Any,
                         meta: dict | None = None) -> PlaneCrossings:
        """Container from the dict of :meth:`powderstream.dem.System.crossings`: ``plane``,
        ``time`` [s], ``position`` (n, 3) [m], ``velocity`` (n, 3) [m/s], ``radius`` [m],
        ``collisions`` (count before the crossing) and ``id``.

        ``fraction``: the size-fraction index per row (array), or a callable mapping diameters [m]
        to indices (e.g. ``OutletBC.fraction_of``). ``collided`` = collisions > 0.
        """
        pos = np.asarray(rec["position"], dtype=np.float64).reshape(-1, 3)
        vel = np.asarray(rec["velocity"], dtype=np.float64).reshape(-1, 3)
        d = 2.0 * np.asarray(rec["radius"], dtype=np.float64)
        fr = fraction(d) if callable(fraction) else fraction
        return cls.from_arrays(
            planes_z, meta=meta, plane=rec["plane"], x=pos[:, 0], y=pos[:, 1], vx=vel[:, 0], vy=vel[:, 1],
            vz=vel[:, 2], diameter=d, time=rec["time"], particle_id=rec["id"], fraction=fr,
            collided=np.asarray(rec["collisions"]) > 0,
        )

    @classmethod
    def empty(cls, planes_z: Iterable[float], *, meta: dict | None = None) -> PlaneCrossings:
        """A container with no crossing yet (for a recorder that concatenates chunks)."""
        return cls.from_arrays(planes_z, meta=meta, **{c: np.empty(0, d) for c, (d, _u) in COLUMNS.items()})

    @staticmethod
    def concat(parts: Iterable[PlaneCrossings]) -> PlaneCrossings:
        """Rows of several containers with identical ``planes_z``, in the order given.

        The metadata of the first part are kept; the others must not contradict them.
        """
        parts = list(parts)
        if not parts:
            raise PlaneDataError("PlaneCrossings.concat([]): need at least one part")
        pz = parts[0].planes_z
        for p in parts[1:]:
            if p.planes_z.shape != pz.shape or not np.array_equal(p.planes_z, pz):
                raise PlaneDataError("PlaneCrossings.concat: every part must have the same planes_z")
        meta = dict(parts[0].meta)
        for p in parts[1:]:
            for k, v in p.meta.items():
                if k in meta and not np.array_equal(np.asarray(meta[k]), np.asarray(v)):
                    raise PlaneDataError(f"PlaneCrossings.concat: meta[{k!r}] differs between parts ({meta[k]!r} vs {v!r})")
                meta.setdefault(k, v)
        cols = {c: np.concatenate([getattr(p, c) for p in parts]) for c in COLUMNS}
        return PlaneCrossings(planes_z=pz.copy(), meta=meta, **cols)

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return int(self.plane.size)

    @property
    def n_planes(self) -> int:
        return int(self.planes_z.size)

    @property
    def z(self) -> np.ndarray:
        """Standoff of each crossing [m] (the z of its plane)."""
        return self.planes_z[self.plane]

    @property
    def speed(self) -> np.ndarray:
        """|v| at the crossing [m/s]."""
        return np.sqrt(self.vx**2 + self.vy**2 + self.vz**2)

    def mass(self, density: float) -> np.ndarray:
        """Particle mass m = rho pi d^3 / 6 [kg] for a material density [kg/m^3]."""
        if not np.isfinite(density) or density <= 0:
            raise PlaneDataError(f"particle density = {density!r}: must be a finite number > 0 [kg/m^3]")
        return density * np.pi / 6.0 * self.diameter**3

    def columns(self) -> dict[str, np.ndarray]:
        return {c: getattr(self, c) for c in COLUMNS}

    def take(self, mask_or_index: np.ndarray | slice) -> PlaneCrossings:
        """Rows selected by a boolean mask, an index array or a slice (planes and metadata kept)."""
        sel = mask_or_index if isinstance(mask_or_index, slice) else np.asarray(mask_or_index)
        return PlaneCrossings(
            planes_z=self.planes_z, meta=dict(self.meta), **{c: getattr(self, c)[sel] for c in COLUMNS}
        )

    def select(
        self,
        *,
        plane: int | Iterable[int] | None = None,
        fraction: int | Iterable[int] | None = None,
        time: tuple[float, float] | None = None,
        collided: bool | None = None,
    ) -> PlaneCrossings:
        """Rows on the given plane index(es), size fraction(s), time window [t0, t1) [s], collided flag."""
        mask = np.ones(len(self), dtype=bool)
        if plane is not None:
            mask &= np.isin(self.plane, np.atleast_1d(np.asarray(plane, dtype=np.int64)))
        if fraction is not None:
            mask &= np.isin(self.fraction, np.atleast_1d(np.asarray(fraction, dtype=np.int64)))
        if time is not None:
            t0, t1 = float(time[0]), float(time[1])
            if not t1 > t0:
                raise PlaneDataError(f"time window = {time!r}: need t_end > t_start [s]")
            mask &= (self.time >= t0) & (self.time < t1)
        if collided is not None:
            mask &= self.collided == bool(collided)
        return self.take(mask)

    def plane_index(self, z: float, *, tol: float = 1e-9) -> int:
        """Index of the plane at standoff z [m] (within tol [m])."""
        i = int(np.argmin(np.abs(self.planes_z - z)))
        if abs(self.planes_z[i] - z) > tol:
            raise PlaneDataError(
                f"plane z = {z!r} m: no recorded plane there (planes_z = {np.round(self.planes_z * 1e3, 6).tolist()} mm)"
            )
        return i

    # ------------------------------------------------------------------ storage
    def save(self, path: str | os.PathLike) -> Path:
        """Write to an HDF5 file (overwritten); returns the path. Bit-identical on :meth:`load`."""
        import h5py

        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = _FORMAT
            f.attrs["format_version"] = _FORMAT_VERSION
            f.attrs["columns"] = ",".join(COLUMNS)
            d = f.create_dataset("planes_z", data=self.planes_z)
            d.attrs["unit"] = "m"
            d.attrs["description"] = "standoff of each plane along the nozzle axis (tip = 0, +z toward the workpiece)"
            for name, (_dtype, unit) in COLUMNS.items():
                d = f.create_dataset(name, data=getattr(self, name))
                d.attrs["unit"] = unit
            g = f.create_group("meta")
            for k, v in self.meta.items():
                g.attrs[k] = v
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> PlaneCrossings:
        """Read a file written by :meth:`save`."""
        import h5py

        path = Path(path)
        if not path.is_file():
            raise PlaneDataError(f"plane data file {str(path)!r}: does not exist")
        try:
            with h5py.File(path, "r") as f:
                if f.attrs.get("format") != _FORMAT:
                    raise PlaneDataError(f"plane data file {str(path)!r}: not a {_FORMAT} file")
                version = int(f.attrs.get("format_version", -1))
                if version != _FORMAT_VERSION:
                    raise PlaneDataError(
                        f"plane data file {str(path)!r}: format_version {version}, this reader accepts {_FORMAT_VERSION}"
                    )
                pz = f["planes_z"][()]
                cols = {}
                for name, (dtype, unit) in COLUMNS.items():
                    ds = f[name]
                    if ds.attrs.get("unit") != unit:
                        raise PlaneDataError(
                            f"plane data file {str(path)!r}: column {name} has unit {ds.attrs.get('unit')!r}, expected {unit!r}"
                        )
                    cols[name] = ds[()].astype(dtype, copy=False)
                meta = {}
                for k, v in f["meta"].attrs.items():
                    if isinstance(v, bytes):
                        v = v.decode()
                    elif isinstance(v, np.generic):
                        v = v.item()
                    meta[k] = v
        except OSError as exc:
            raise PlaneDataError(f"plane data file {str(path)!r}: cannot be read as HDF5 ({exc})") from None
        return cls.from_arrays(pz, meta=meta, **cols)

    def __repr__(self) -> str:
        zmm = ", ".join(f"{z * 1e3:.4g}" for z in self.planes_z[:6]) + (", ..." if self.n_planes > 6 else "")
        return f"PlaneCrossings({len(self)} crossings on {self.n_planes} planes z = [{zmm}] mm)"
