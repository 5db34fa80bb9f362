# SPDX-License-Identifier: GPL-3.0-or-later
"""OpenFOAM case for ``powderstreamFoam`` (our coupled PISO solver), written with foamlib.

Two layers:
- :class:`FoamCaseSpec`: a box mesh given by its node coordinates per axis (any grading), the
  kind of each box face, an optional solid body (signed distance) cut out of the mesh with
  outlets on its surface, the gas, numerics and decomposition. Writing its dictionaries is pure
  Python (:func:`write_dictionaries`); building the mesh runs OpenFOAM's utilities
  (:func:`build_mesh`: blockMesh, subsetMesh, createPatch, decomposePar).
- :func:`powderstream.backends.yade_openfoam.translation.translate` fills it from a
  :class:`powderstream.case.Case`.

Boundary conditions (paper Fig. 4, DESIGN section 4), by patch kind:
- ``inlet`` (nozzle outlets): U fixedValue along the outlet axis, p zeroGradient;
- ``free``: U pressureInletOutletVelocity (zero gradient for outflow), p totalPressure p0
  (p = p0 for outflow, p0 - |u|^2/2 for inflow; kinematic, p0 = reference_pressure/rho);
- ``wall`` (nozzle body, substrate): U noSlip, p zeroGradient;
- ``slip`` and ``outflow`` (U zeroGradient, p = p0) for verification cases.
Pressure is kinematic [m^2/s^2], as in every incompressible OpenFOAM solver.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import CaseError

BOX_FACES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")
PATCH_KINDS = ("inlet", "free", "wall", "slip", "outflow", "cyclic")


@dataclass
class SurfaceOutlet:
    """An outlet on the surface of the cut-out body: the body faces whose centres project along
    ``axis`` into the disk (``centre``, ``radius``) become patch ``name`` with a fixed velocity
    along ``axis`` whose flux through those faces is exactly ``flow`` [m^3/s]."""

    name: str
    centre: np.ndarray      # [m]
    axis: np.ndarray        # unit, out of the nozzle into the domain
    radius: float           # [m]
    flow: float             # [m^3/s]


@dataclass
class FoamCaseSpec:
    """Everything the OpenFOAM side needs (SI). ``x``, ``y``, ``z``: mesh node coordinates [m]."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    nu: float                               # kinematic viscosity [m^2/s]
    rho: float                              # gas density [kg/m^3]
    dt: float                               # CFD step [s]
    steps: int                              # CFD steps (= exchanges with YADE)
    faces: dict[str, str] = field(default_factory=lambda: {f: "free" for f in BOX_FACES})
    face_velocity: dict[str, Sequence[float]] = field(default_factory=dict)   # inlet faces [m/s]
    initial_velocity: Sequence[float] = (0.0, 0.0, 0.0)                       # [m/s]
    reference_pressure: float = 0.0         # p0 [Pa] (gauge), kinematic p0/rho in the case
    solid_sdf: Callable[[np.ndarray], np.ndarray] | None = None   # < 0 inside the body [m]
    outlets: list[SurfaceOutlet] = field(default_factory=list)
    drag_law: str = "stokes"
    reaction: bool = True
    coupled: bool = True
    piso_correctors: int = 2
    pressure_tolerance: float = 1e-6
    pressure_relative_tolerance: float = 0.05   # relTol of the non-final correctors (p; pFinal 0)
    pressure_max_iterations: int = 500
    write_every: int = 0                    # write fields every N steps; 0 = only at the end
    ranks: int = 1
    decomposition: Sequence[int] | None = None   # (nx, ny, nz) for method simple; None = scotch
    convection: str = "Gauss linear"        # div(phi,U): second order (DESIGN section 4)

    def validate(self) -> None:
        """CaseError for values OpenFOAM would reject later with a less clear message."""
        for name, nodes in (("x", self.x), ("y", self.y), ("z", self.z)):
            a = np.asarray(nodes, dtype=float)
            if a.ndim != 1 or a.size < 2 or np.any(np.diff(a) <= 0):
                raise CaseError(f"mesh.{name}", a.size, "node coordinates must increase, >= 2 nodes")
        for f in BOX_FACES:
            if self.faces.get(f) not in PATCH_KINDS:
                raise CaseError(f"mesh.faces.{f}", self.faces.get(f), f"one of {PATCH_KINDS}")
            if self.faces[f] == "inlet" and f not in self.face_velocity:
                raise CaseError(f"mesh.face_velocity.{f}", None, "an inlet face needs a velocity")
        if not (self.dt > 0 and self.steps >= 1):
            raise CaseError("cfd.dt/steps", (self.dt, self.steps), "dt > 0 [s] and steps >= 1")
        if self.drag_law not in ("stokes", "schiller_naumann"):
            raise CaseError("coupling.drag", self.drag_law, "'stokes' or 'schiller_naumann'")
        if self.ranks < 1:
            raise CaseError("fluid_ranks", self.ranks, "must be >= 1")
        if self.decomposition is not None and int(np.prod(self.decomposition)) != self.ranks:
            raise CaseError("decomposition", tuple(self.decomposition),
                            f"product must equal fluid_ranks = {self.ranks}")

    @property
    def n_cells(self) -> tuple[int, int, int]:
        return (len(self.x) - 1, len(self.y) - 1, len(self.z) - 1)

    @property
    def end_time(self) -> float:
        """Exactly steps * dt [s]; OpenFOAM stops after ``steps`` steps (Time::run uses
        t < endTime - dt/2)."""
        return self.steps * self.dt


# ---------------------------------------------------------------------------- dictionaries
def _header(cls: str, obj: str, location: str | None = None) -> dict:
    h = {"version": 2.0, "format": "ascii", "class": cls, "object": obj}
    if location:
        h["location"] = location
    return h


def _write(path: Path, header: dict, body: dict) -> None:
    from foamlib import FoamFile

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    f = FoamFile(path)
    with f:
        f["FoamFile"] = header
        for k, v in body.items():
            f[k] = v


def _grading(nodes: np.ndarray) -> list:
    """blockMesh multi-grading that reproduces the node coordinates exactly: one section per
    cell, (length fraction, 1 cell, expansion 1)."""
    w = np.diff(np.asarray(nodes, dtype=float))
    return [[float(v / w.sum()), 1, 1] for v in w]


def block_mesh_dict(spec: FoamCaseSpec) -> dict:
    x, y, z = (np.asarray(a, dtype=float) for a in (spec.x, spec.y, spec.z))
    x0, x1, y0, y1, z0, z1 = x[0], x[-1], y[0], y[-1], z[0], z[-1]
    vertices = [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]]
    nx, ny, nz = spec.n_cells
    uniform = all(np.allclose(np.diff(a), np.diff(a)[0], rtol=1e-12, atol=0) for a in (x, y, z))
    grading = [1, 1, 1] if uniform else [_grading(x), _grading(y), _grading(z)]
    quads = {"x_min": [0, 4, 7, 3], "x_max": [1, 2, 6, 5], "y_min": [0, 1, 5, 4],
             "y_max": [3, 7, 6, 2], "z_min": [0, 3, 2, 1], "z_max": [4, 5, 6, 7]}
    boundary = []          # blockMesh (v1912) reads a list of (name, dictionary)
    pairs = {"x_min": "x_max", "x_max": "x_min", "y_min": "y_max", "y_max": "y_min",
             "z_min": "z_max", "z_max": "z_min"}
    for f in BOX_FACES:
        kind = spec.faces[f]
        entry: dict = {"type": {"wall": "wall", "cyclic": "cyclic"}.get(kind, "patch"),
                       "faces": [quads[f]]}
        if kind == "cyclic":
            entry["neighbourPatch"] = pairs[f]
        boundary.append((f, entry))
    if spec.solid_sdf is not None:
        # Empty now; subsetMesh moves the faces exposed by the body cut into it (a wall).
        boundary.append(("nozzle", {"type": "wall", "faces": []}))
    return {
        "scale": 1,
        "vertices": vertices,
        "blocks": ["hex", list(range(8)), [nx, ny, nz], "simpleGrading", grading],
        "edges": [],
        "boundary": boundary,
        "mergePatchPairs": [],
    }


def control_dict(spec: FoamCaseSpec) -> dict:
    every = spec.write_every if spec.write_every > 0 else spec.steps
    return {
        "application": "powderstreamFoam",
        "startFrom": "startTime",
        "startTime": 0,
        "stopAt": "endTime",
        "endTime": spec.end_time,
        "deltaT": spec.dt,                 # repr() of the double: the same value YADE gets
        "writeControl": "timeStep",
        "writeInterval": every,
        "purgeWrite": 0,
        "writeFormat": "ascii",
        "writePrecision": 10,
        "writeCompression": False,
        "timeFormat": "general",
        "timePrecision": 12,
        "runTimeModifiable": False,
        "adjustTimeStep": False,
    }


def _words(s: str) -> tuple | str:
    """A multi-word OpenFOAM entry ("Gauss linear") as the token tuple foamlib writes."""
    t = tuple(s.split())
    return t if len(t) > 1 else s


def fv_schemes(spec: FoamCaseSpec) -> dict:
    return {
        "ddtSchemes": {"default": "Euler"},
        "gradSchemes": {"default": _words("Gauss linear")},
        "divSchemes": {"default": "none", "div(phi,U)": _words(spec.convection)},
        "laplacianSchemes": {"default": _words("Gauss linear corrected")},
        "interpolationSchemes": {"default": "linear"},
        "snGradSchemes": {"default": "corrected"},
    }


def fv_solution(spec: FoamCaseSpec) -> dict:
    # Pressure: conjugate gradients preconditioned by algebraic multigrid (DESIGN section 4).
    p = {"solver": "PCG", "preconditioner": {"preconditioner": "GAMG", "smoother": "GaussSeidel",
                                             "nCellsInCoarsestLevel": 10, "agglomerator":
                                             "faceAreaPair", "mergeLevels": 1,
                                             "cacheAgglomeration": True},
         # OpenFOAM's residual is normalised (scale-free), so the case's tolerance applies as is;
         # the intermediate correctors also stop at relTol of the initial residual (the case's
         # cfd.pressure_relative_tolerance, as the native solver), the final one at tol.
         "tolerance": spec.pressure_tolerance, "relTol": spec.pressure_relative_tolerance,
         "maxIter": spec.pressure_max_iterations}
    p_final = dict(p, relTol=0.0)
    return {
        "solvers": {
            "p": p,
            "pFinal": p_final,
            "U": {"solver": "smoothSolver", "smoother": "symGaussSeidel", "tolerance": 1e-9,
                  "relTol": 0},
        },
        "PISO": {"nCorrectors": spec.piso_correctors, "nNonOrthogonalCorrectors": 0,
                 "momentumPredictor": True, "pRefCell": 0, "pRefValue": 0},
    }


def decompose_par_dict(spec: FoamCaseSpec) -> dict:
    if spec.decomposition is not None:
        n = [int(v) for v in spec.decomposition]
        return {"numberOfSubdomains": spec.ranks, "method": "simple",
                "coeffs": {"n": n, "order": "xyz"}}
    return {"numberOfSubdomains": spec.ranks, "method": "scotch"}


def _patch_bc(kind: str, field_name: str, spec: FoamCaseSpec, velocity=None) -> dict:
    p0 = spec.reference_pressure / spec.rho         # kinematic [m^2/s^2]
    if field_name == "U":
        if kind == "inlet":
            return {"type": "fixedValue", "value": velocity}
        if kind == "free":
            return {"type": "pressureInletOutletVelocity", "value": np.zeros(3)}
        if kind == "wall":
            return {"type": "noSlip"}
        if kind == "slip":
            return {"type": "slip"}
        if kind == "outflow":
            return {"type": "zeroGradient"}
        return {"type": "cyclic"}
    if kind == "free":
        return {"type": "totalPressure", "p0": float(p0), "value": float(p0)}
    if kind == "outflow":
        return {"type": "fixedValue", "value": float(p0)}
    if kind == "cyclic":
        return {"type": "cyclic"}
    return {"type": "zeroGradient"}


def patch_kinds(spec: FoamCaseSpec) -> dict[str, str]:
    """Final patch name -> kind, after the body cut (nozzle wall + one patch per outlet)."""
    kinds = {f: spec.faces[f] for f in BOX_FACES}
    if spec.solid_sdf is not None:
        kinds["nozzle"] = "wall"
        for o in spec.outlets:
            kinds[o.name] = "inlet"
    return kinds


def write_fields(spec: FoamCaseSpec, case_dir: Path,
                 outlet_velocity: dict[str, np.ndarray] | None = None) -> None:
    """0/U and 0/p for the final patches (``outlet_velocity``: fixed velocity of each outlet)."""
    outlet_velocity = outlet_velocity or {}
    kinds = patch_kinds(spec)
    u_bf, p_bf = {}, {}
    for name, kind in kinds.items():
        vel = None
        if kind == "inlet":
            vel = np.asarray(spec.face_velocity.get(name, outlet_velocity.get(name)), dtype=float)
        u_bf[name] = _patch_bc(kind, "U", spec, vel)
        p_bf[name] = _patch_bc(kind, "p", spec)
    _write(case_dir / "0" / "U", _header("volVectorField", "U", '"0"'),
           {"dimensions": [0, 1, -1, 0, 0, 0, 0],
            "internalField": np.asarray(spec.initial_velocity, dtype=float),
            "boundaryField": u_bf})
    p0 = spec.reference_pressure / spec.rho
    _write(case_dir / "0" / "p", _header("volScalarField", "p", '"0"'),
           {"dimensions": [0, 2, -2, 0, 0, 0, 0], "internalField": float(p0),
            "boundaryField": p_bf})


def write_dictionaries(spec: FoamCaseSpec, case_dir: str | Path) -> Path:
    """system/, constant/ and 0/ of the case (pure Python, no OpenFOAM needed)."""
    spec.validate()
    d = Path(case_dir)
    _write(d / "system" / "blockMeshDict", _header("dictionary", "blockMeshDict", '"system"'),
           block_mesh_dict(spec))
    _write(d / "system" / "controlDict", _header("dictionary", "controlDict", '"system"'),
           control_dict(spec))
    _write(d / "system" / "fvSchemes", _header("dictionary", "fvSchemes", '"system"'),
           fv_schemes(spec))
    _write(d / "system" / "fvSolution", _header("dictionary", "fvSolution", '"system"'),
           fv_solution(spec))
    _write(d / "system" / "decomposeParDict",
           _header("dictionary", "decomposeParDict", '"system"'), decompose_par_dict(spec))
    _write(d / "constant" / "transportProperties",
           _header("dictionary", "transportProperties", '"constant"'),
           {"transportModel": "Newtonian", "nu": float(spec.nu)})
    _write(d / "constant" / "couplingProperties",
           _header("dictionary", "couplingProperties", '"constant"'),
           {"rhoFluid": float(spec.rho), "dragLaw": spec.drag_law,
            "coupled": bool(spec.coupled), "reaction": bool(spec.reaction)})
    if spec.outlets:
        # The outlet speeds depend on the mesh faces (flux-exact): 0/ is written by build_mesh.
        (d / "0").mkdir(parents=True, exist_ok=True)
    else:
        write_fields(spec, d)
    return d


# ---------------------------------------------------------------------------- mesh (OpenFOAM)
def _foam(cmd: list[str], case_dir: Path, env: dict | None, log: Path) -> None:
    with open(log, "a") as fh:
        fh.write(f"$ {' '.join(cmd)}\n")
        fh.flush()
        env = dict(env if env is not None else os.environ, PWD=str(Path(case_dir).resolve()))
        r = subprocess.run(cmd, cwd=case_dir, env=env, stdout=fh, stderr=subprocess.STDOUT)
    if r.returncode != 0:
        from ...errors import SimulationError

        raise SimulationError(f"OpenFOAM utility {cmd[0]} failed (status {r.returncode}); see {log}")


def _write_set(path: Path, cls: str, name: str, labels: np.ndarray) -> None:
    """An OpenFOAM cellSet/faceSet file: a labelHashSet written as a list of labels."""
    path.parent.mkdir(parents=True, exist_ok=True)
    body = "\n".join(str(int(v)) for v in labels)
    path.write_text(
        "FoamFile\n{\n    version 2.0;\n    format ascii;\n    class " + cls + ";\n"
        '    location "constant/polyMesh/sets";\n    object ' + name + ";\n}\n\n"
        f"{len(labels)}\n(\n{body}\n)\n"
    )


def _centres(case_dir: Path, env, log) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Cell centres and boundary face centres (writeCellCentres), [m]."""
    from foamlib import FoamFieldFile

    _foam(["postProcess", "-func", "writeCellCentres", "-time", "0"], case_dir, env, log)
    f = FoamFieldFile(case_dir / "0" / "C")
    cells = np.asarray(f.internal_field, dtype=float).reshape(-1, 3)
    faces = {}
    for name, bf in f.boundary_field.items():
        try:
            faces[name] = np.asarray(bf["value"], dtype=float).reshape(-1, 3)
        except (KeyError, ValueError, TypeError):
            continue        # a patch without faces or without a value entry
    for extra in ("C", "Cx", "Cy", "Cz", "V"):
        (case_dir / "0" / extra).unlink(missing_ok=True)
    return cells, faces


def _boundary_starts(case_dir: Path) -> dict[str, tuple[int, int]]:
    """Patch name -> (startFace, nFaces) from constant/polyMesh/boundary."""
    from foamlib import FoamFile

    entries = FoamFile(case_dir / "constant" / "polyMesh" / "boundary")[None]
    items = entries.items() if isinstance(entries, dict) else entries
    return {str(name): (int(e["startFace"]), int(e["nFaces"])) for name, e in items}


def build_mesh(spec: FoamCaseSpec, case_dir: str | Path, env: dict | None = None) -> dict:
    """Mesh the case with OpenFOAM: blockMesh; cut the body (cells with centre SDF < 0) with
    subsetMesh, its surface becoming patch ``nozzle``; outlets split off the nozzle patch with
    createPatch; fields rewritten for the final patches; decomposePar for ranks > 1.
    Returns a report (cells, outlet faces, outlet velocity [m/s])."""
    d = Path(case_dir)
    log = d / "log.mesh"
    log.unlink(missing_ok=True)
    _foam(["blockMesh"], d, env, log)
    report: dict = {"cells_block": int(np.prod(spec.n_cells))}
    outlet_velocity: dict[str, np.ndarray] = {}
    if spec.solid_sdf is not None:
        cells, _ = _centres(d, env, log)
        fluid = np.nonzero(np.asarray(spec.solid_sdf(cells)) >= 0.0)[0]
        _write_set(d / "constant" / "polyMesh" / "sets" / "fluid", "cellSet", "fluid", fluid)
        # blockMesh cell index (x fastest) of every kept cell, in the subset mesh's order:
        # the map of the fields back onto the block grid (results.py)
        np.save(d / "fluid_cells.npy", fluid.astype(np.int64))
        _foam(["subsetMesh", "fluid", "-patch", "nozzle", "-overwrite"], d, env, log)
        report["cells"] = int(len(fluid))
        if spec.outlets:
            _, faces = _centres(d, env, log)
            starts = _boundary_starts(d)
            start, n = starts["nozzle"]
            fc = faces["nozzle"]
            taken = np.zeros(len(fc), dtype=bool)
            patches = []
            report["outlet_faces"] = {}
            for o in spec.outlets:
                rel = fc - np.asarray(o.centre, dtype=float)
                ax = np.asarray(o.axis, dtype=float)
                # distance from the outlet axis line, after projection along the axis
                perp = rel - np.outer(rel @ ax, ax)
                near = (np.linalg.norm(perp, axis=1) <= o.radius) & (np.abs(rel @ ax) <= 2 * o.radius)
                near &= ~taken
                taken |= near
                idx = np.nonzero(near)[0]
                if idx.size == 0:
                    raise CaseError(f"nozzle.outlets.{o.name}", o.radius,
                                    "no mesh face on the outlet: refine domain.grid.spacing")
                _write_set(d / "constant" / "polyMesh" / "sets" / (o.name + "Faces"), "faceSet",
                           o.name + "Faces", start + idx)
                patches.append({"name": o.name, "patchInfo": {"type": "patch"},
                                "constructFrom": "set", "set": o.name + "Faces"})
                report["outlet_faces"][o.name] = int(idx.size)
            _write(d / "system" / "createPatchDict",
                   _header("dictionary", "createPatchDict", '"system"'),
                   {"pointSync": False, "patches": patches})
            _foam(["createPatch", "-overwrite"], d, env, log)
            # Flux-exact outlet speed: U = axis Q / sum_f (axis . S_f) over the outlet faces.
            areas = _patch_face_areas(d, env, log)
            for o in spec.outlets:
                s = areas[o.name]                       # outward (out of the fluid) area vectors
                proj = -(s @ np.asarray(o.axis, float)).sum()   # [m^2] inflow area along axis
                if proj <= 0:
                    raise CaseError(f"nozzle.outlets.{o.name}", proj, "outlet faces face away")
                outlet_velocity[o.name] = np.asarray(o.axis, float) * (o.flow / proj)
            report["outlet_velocity"] = {k: v.tolist() for k, v in outlet_velocity.items()}
    else:
        report["cells"] = report["cells_block"]
    for k in ("C", "Cx", "Cy", "Cz"):
        (d / "0" / k).unlink(missing_ok=True)
    write_fields(spec, d, outlet_velocity)
    if spec.ranks > 1:
        _foam(["decomposePar", "-force"], d, env, log)
    return report


def _patch_face_areas(d: Path, env, log) -> dict[str, np.ndarray]:
    """Outward face area vectors [m^2] of every patch (from the mesh's points and faces)."""
    from foamlib import FoamFile

    pm = d / "constant" / "polyMesh"
    points = np.asarray(FoamFile(pm / "points")[None], dtype=float)
    faces = FoamFile(pm / "faces")[None]
    out = {}
    for name, (start, n) in _boundary_starts(d).items():
        s = np.zeros((n, 3))
        for i in range(n):
            f = np.asarray(faces[start + i], dtype=int)
            p = points[f]
            c = p.mean(axis=0)
            # sum of triangle area vectors about the centroid: exact for planar polygons
            s[i] = 0.5 * np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(axis=0)
        out[name] = s
    return out
