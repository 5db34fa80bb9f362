# SPDX-License-Identifier: GPL-3.0-or-later
"""The case: pydantic v2 models, one per TOML section.

Every field is declared once, here, with its unit, default, allowed range and help text (see
:mod:`.fields`). Values are SI inside the code; the TOML file may give quantity strings. The field
names are the code contract of ``docs/developer/contract.md`` section 1.

Frame: z is the nozzle axis, positive from the nozzle tip toward the workpiece,
the origin is the centre of the tip face; the nozzle body is at z < 0.
"""

from __future__ import annotations

import functools
import math
import typing
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..errors import CaseError
from ..registry.contact import CONTACT_LAWS
from ..registry.drag import DRAG_LAWS
from .fields import Dimless, Int, Q, QList
from .io import RuleViolation, case_to_toml, read_toml, to_case_error, validate

__all__ = [
    "RuleViolation",
    "Section",
    "RunSpec",
    "GasSpec",
    "HeadSpec",
    "NozzleSpec",
    "PlacementSpec",
    "OutletSpec",
    "MaterialSpec",
    "SizeDistributionSpec",
    "SpeedLaw",
    "PolarAngleLaw",
    "AzimuthLaw",
    "OutletFraction",
    "OutletBCSpec",
    "PowderSpec",
    "SubstrateSpec",
    "GridSpec",
    "DomainSpec",
    "DEMSpec",
    "CFDSpec",
    "CouplingSpec",
    "ProbeSpec",
    "OutputsSpec",
    "Case",
]

MM = 1e-3  # [m]
UM = 1e-6  # [m]


class Section(BaseModel):
    """Common configuration: unknown keys are errors, defaults are validated (quantity strings
    parsed), assignments are validated too (``case.run.end_time = "20 ms"`` works)."""

    model_config = ConfigDict(extra="forbid", validate_default=True, validate_assignment=True)

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any):  # type: ignore[override]
        """pydantic's ``model_validate``, with violations raised as one :class:`CaseError`."""
        return validate(cls, obj, context=kwargs.pop("context", None), **kwargs)

    def __eq__(self, other: object) -> bool:
        """Equal values (SI), whatever the file they came from (provenance is not compared)."""
        if type(self) is not type(other):
            return NotImplemented
        return self.model_dump() == other.model_dump()  # type: ignore[union-attr]

    __hash__ = None  # type: ignore[assignment]  (mutable)

    def __setattr__(self, name: str, value: Any) -> None:
        """Validated assignment; a bad value raises :class:`CaseError` (key: Section.field)."""
        from pydantic import ValidationError

        try:
            super().__setattr__(name, value)
        except ValidationError as exc:
            err = to_case_error(exc, type(self), {name: value})
            prefix = section_key(type(self))
            raise type(err).from_violations(
                [type(err)(f"{prefix}.{v.key}", v.value, v.rule) for v in err.violations]
            ) from None


def section_key(cls: type) -> str:
    """The case key of a section class (``PowderSpec`` -> "powder", ``GridSpec`` ->
    "domain.grid"): where it first sits in :class:`Case`; the class name if it is not a part of it."""
    return _section_keys().get(cls, cls.__name__)


@functools.lru_cache(maxsize=1)
def _section_keys() -> dict[type, str]:
    keys: dict[type, str] = {Case: "case"}

    def walk(model: type, prefix: str) -> None:
        for name, f in model.model_fields.items():
            tp = f.annotation
            for cand in (tp, *typing.get_args(tp)):
                for c in (cand, *typing.get_args(cand)):
                    if isinstance(c, type) and issubclass(c, Section) and c not in keys:
                        keys[c] = f"{prefix}{name}"
                        walk(c, f"{prefix}{name}.")

    walk(Case, "")
    return keys


# ----------------------------------------------------------------------------------------- run
class RunSpec(Section):
    """How the run is executed (not the physics)."""

    end_time: Q("s", display="ms", gt=0, le=3600, help="simulated time of the run") = "10 ms"
    threads: Int(ge=0, le=4096, help="OpenMP threads; 0 = the cores other processes leave free, measured during the run (the results are the same bits on any count)") = 0
    dedicated_cores: bool = Field(
        False,
        description="the run has its cores to itself: the gas solver's multigrid passes are fused across "
        "threads with a barrier per grid plane; the default (false) runs them as one wavefront per slab of "
        "grid planes, which waits only at the slab boundaries and measured as fast (within 1 %) on a quiet "
        "machine and safer on shared cores (a descheduled thread stalls every barrier); the results are the "
        "same bits either way",
    )
    backend: Literal["native", "yade-openfoam"] = Field(
        "native",
        description="engine: 'native' (the C++ core of this package) or 'yade-openfoam' "
        "(the paper's stack)",
    )


# ----------------------------------------------------------------------------------------- gas
class GasSpec(Section):
    """The carrier and shielding gas: incompressible, laminar, constant properties."""

    name: str = Field("argon", description="gas name (for the record; properties below are used)")
    density: Q("kg/m^3", gt=0, le=100, help="gas density rho_f (argon at 293 K, 1 atm: 1.66)") = 1.66
    viscosity: Q("Pa*s", gt=0, le=1, help="dynamic viscosity mu_f (argon at 293 K: 2.23e-5)") = 2.23e-5
    temperature: Q(
        "K", gt=0, le=5000, help="gas temperature: the state at which L/min gas flows are given"
    ) = "293.15 K"
    pressure: Q(
        "Pa", display="Pa", gt=0, le=1e8,
        help="gas pressure: the state at which L/min gas flows are given",
    ) = "101325 Pa"
    composition: bool = Field(
        False,
        description="transport the argon mixture fraction (argon from the nozzle outlets, air from the "
        "free boundaries) and report the oxygen at the melt pool (summary 'shielding'); the density "
        "stays the argon density, the gas model laminar (oxygen: a lower bound)",
    )

    @property
    def kinematic_viscosity(self) -> float:
        """nu_f = mu_f / rho_f [m^2/s]."""
        return self.viscosity / self.density


# ---------------------------------------------------------------------------------------- head
class HeadSpec(Section):
    """Orientation of the deposition head relative to gravity."""

    tilt: Q(
        "rad", display="deg", ge=0, le=math.pi,
        help="angle between the nozzle axis +z and the direction of gravity (0 = head pointing down)",
    ) = "0 deg"
    tilt_azimuth: Q(
        "rad", display="deg", ge=-2 * math.pi, le=2 * math.pi,
        help="azimuth of the tilt in the nozzle x-y plane, from +x",
    ) = "0 deg"
    gravity: Q(
        "m/s^2", ge=0, le=1000, help="magnitude of gravity g; 0 = microgravity (space DED)"
    ) = 9.81

    @property
    def gravity_vector(self) -> np.ndarray:
        """Gravity in the nozzle frame [m/s^2]: g (sin t cos a, sin t sin a, cos t)."""
        t, a, g = self.tilt, self.tilt_azimuth, self.gravity
        return np.array([g * math.sin(t) * math.cos(a), g * math.sin(t) * math.sin(a), g * math.cos(t)])


# -------------------------------------------------------------------------------------- nozzle
class PlacementSpec(Section):
    """Where the nozzle frame lies in the mesh file (kind 'stl'): the tip-face centre and the
    stream axis, in the file's coordinates and unit, or a 4x4 transform from file to nozzle frame."""

    tip_centre: list[float] = Field(
        [0.0, 0.0, 0.0], min_length=3, max_length=3,
        description="centre of the tip face in the file's coordinates [nozzle.body_unit]",
    )
    axis: list[float] = Field(
        [0.0, 0.0, 1.0], min_length=3, max_length=3,
        description="direction of the stream (out of the tip, toward the workpiece) in the file's coordinates",
    )
    x_axis: list[float] = Field(
        [1.0, 0.0, 0.0], min_length=3, max_length=3,
        description="file direction that becomes the nozzle frame's +x (projected normal to the axis)",
    )
    transform: list[list[float]] | None = Field(
        None,
        description="instead of the above: the 4x4 rigid transform (rows) from file to nozzle coordinates, "
        "translation in the file unit",
    )

    @model_validator(mode="after")
    def _frame(self) -> PlacementSpec:
        for key in ("tip_centre", "axis", "x_axis"):
            if not all(math.isfinite(v) for v in getattr(self, key)):
                raise RuleViolation(key, getattr(self, key), "must be finite numbers")
        a = np.asarray(self.axis, float)
        if np.linalg.norm(a) == 0.0:
            raise RuleViolation("axis", self.axis, "must be a non-zero direction")
        xa = np.asarray(self.x_axis, float)
        if np.linalg.norm(np.cross(a, xa)) <= 1e-6 * np.linalg.norm(a) * max(np.linalg.norm(xa), 1e-300):
            raise RuleViolation("x_axis", self.x_axis, "must not be parallel to placement.axis")
        if self.transform is not None:
            t = np.asarray(self.transform, float)
            if t.shape != (4, 4) or not np.all(np.isfinite(t)):
                raise RuleViolation("transform", self.transform, "must be 4 rows of 4 finite numbers")
            r = t[:3, :3]
            if (np.abs(r @ r.T - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0
                    or np.abs(t[3] - [0, 0, 0, 1]).max() > 0):
                raise RuleViolation("transform", self.transform,
                                    "must be a rigid transform: an orthonormal rotation (det +1) and a "
                                    "translation, last row 0 0 0 1 (the unit is nozzle.body_unit)")
        return self

    def matrix(self) -> np.ndarray:
        """(4, 4) from file to nozzle coordinates, in the file unit: the axis to +z, the
        projected x_axis to +x, the tip centre to the origin (or ``transform`` as given)."""
        if self.transform is not None:
            return np.asarray(self.transform, float)
        ez = np.asarray(self.axis, float)
        ez = ez / np.linalg.norm(ez)
        ex = np.asarray(self.x_axis, float)
        ex = ex - (ex @ ez) * ez
        ex /= np.linalg.norm(ex)
        ey = np.cross(ez, ex)
        m = np.eye(4)
        m[:3, :3] = np.stack([ex, ey, ez])
        m[:3, 3] = -m[:3, :3] @ np.asarray(self.tip_centre, float)
        return m


class OutletSpec(Section):
    """One gas outlet on a mesh body (kind 'stl'), in the nozzle frame (tip-face centre at the
    origin, +z the stream): a disk, or an annulus about its axis."""

    name: str | None = Field(None, description="outlet name (default: the role and the index in the list, e.g. carrier0)")
    role: Literal["carrier", "shielding"] = Field(
        ..., description="'carrier': carrier gas and powder; 'shielding': gas only",
    )
    shape: Literal["disk", "annulus"] = Field("disk", description="'disk' (diameter) or 'annulus' (inner, outer diameter)")
    centre: QList("m", display="mm", ge=-1.0, le=1.0, min_length=3, max_length=3,
                  help="centre of the outlet disk in the nozzle frame: the bore cross-section whose rim lies on the bore wall")
    axis: list[float] = Field(
        ..., min_length=3, max_length=3,
        description="direction of the gas out of the outlet, in the nozzle frame (normalised here)",
    )
    diameter: Q("m", display="mm", gt=0, le=0.2, help="disk: bore diameter", optional=True) = None
    inner_diameter: Q("m", display="mm", gt=0, le=0.5, help="annulus: inner diameter of the slit band", optional=True) = None
    outer_diameter: Q("m", display="mm", gt=0, le=0.5, help="annulus: outer diameter of the slit band", optional=True) = None
    angle: Q("rad", display="deg", ge=0, lt=math.pi / 2,
             help="annulus: inclination of the slit toward its axis (0 = parallel to it)") = "0 deg"
    gas_flow: Q("m^3/s", display="L/min", gt=0, le=1.0, help="gas volumetric flow through the outlet at the gas state")
    powder_share: Dimless(gt=0, le=1, help="carrier: share of the powder mass flow (default: equal shares)",
                          optional=True) = None

    @model_validator(mode="after")
    def _shape(self) -> OutletSpec:
        if not all(math.isfinite(v) for v in self.axis) or np.linalg.norm(self.axis) == 0.0:
            raise RuleViolation("axis", self.axis, "must be a non-zero direction of finite numbers")
        if self.shape == "disk":
            if self.diameter is None:
                raise RuleViolation("diameter", None, "a disk outlet needs its diameter")
            if self.inner_diameter is not None or self.outer_diameter is not None:
                raise RuleViolation("shape", self.shape, "inner/outer_diameter belong to an annulus")
        else:
            if self.inner_diameter is None or self.outer_diameter is None:
                raise RuleViolation("shape", self.shape, "an annulus needs inner_diameter and outer_diameter")
            if not self.inner_diameter < self.outer_diameter:
                raise RuleViolation("inner_diameter", self.inner_diameter, "must be < outer_diameter")
            if self.diameter is not None:
                raise RuleViolation("diameter", self.diameter, "an annulus has inner/outer_diameter, not diameter")
            u = self.unit_axis
            if abs(self.centre[0]) > 1e-9 or abs(self.centre[1]) > 1e-9 or u[2] < 1.0 - 1e-9:
                raise RuleViolation("centre", self.centre,
                                    "an annulus is centred on the nozzle axis with axis (0, 0, 1)")
        return self

    @property
    def unit_axis(self) -> np.ndarray:
        a = np.asarray(self.axis, float)
        return a / np.linalg.norm(a)

    @property
    def centre_point(self) -> np.ndarray:
        return np.asarray(self.centre, float)

    def label(self, index: int) -> str:
        """The outlet's name, or its role and index among the outlets."""
        return self.name if self.name else f"{self.role}{index}"


class NozzleSpec(Section):
    """Coaxial nozzle. The default three-jet nozzle with H_f = 12 mm is a
    generic nozzle, NOT the Fraunhofer COAX12 V5 of the paper (whose geometry is not public)."""

    kind: Literal["discrete", "annular", "stl"] = Field(
        "discrete",
        description="'discrete': N round jets on a ring; 'annular': one continuous annular slit; "
        "'stl': the body from a triangle-mesh file (nozzle.body) with declared [[nozzle.outlets]]. "
        "The default (3 jets, H_f = 12 mm) is a generic nozzle, not the COAX12 V5 of the paper",
    )
    jets: Int(ge=1, le=64, help="number of jets (discrete nozzle)") = 3
    focus_distance: Q(
        "m", display="mm", gt=0, le=1.0,
        help="focus distance H_f from the tip face to where the jet axes meet on the nozzle axis",
    ) = "12 mm"
    jet_angle: Q(
        "rad", display="deg", gt=0, lt=math.pi / 2,
        help="inclination alpha of each jet axis to the nozzle axis; 0 < alpha < 90 deg",
    ) = "25 deg"
    outlet_diameter: Q("m", display="mm", gt=0, le=0.1, help="bore of each discrete jet") = "1.5 mm"
    annular_gap: Q("m", display="mm", gt=0, le=0.1, help="width of the annular slit (annular nozzle)") = "0.6 mm"
    carrier_gas_flow: Q(
        "m^3/s", display="L/min", gt=0, le=1.0,
        help="carrier gas volumetric flow, total over all jets / the annulus, at the gas state",
    ) = "4 L/min"
    shielding_gas_flow: Q(
        "m^3/s", display="L/min", ge=0, le=1.0,
        help="central shielding gas volumetric flow at the gas state; 0 = no central outlet",
    ) = "8 L/min"
    shielding_diameter: Q("m", display="mm", gt=0, le=0.2, help="diameter of the central shielding-gas outlet") = "5 mm"
    tip_diameter: Q("m", display="mm", gt=0, le=0.5, help="diameter of the flat tip face of the nozzle body") = "16 mm"
    cone_half_angle: Q(
        "rad", display="deg", gt=0, lt=math.pi / 2,
        help="half angle of the conical body side above the tip face",
    ) = "30 deg"
    body_height: Q("m", display="mm", gt=0, le=1.0, help="modelled height of the nozzle body above the tip face") = "10 mm"
    # ---- kind = "stl": the body from a mesh file (the parametric fields above then describe nothing)
    body: str | None = Field(
        None,
        description="kind 'stl': the nozzle body, a closed triangle mesh (STL ASCII or binary, OBJ, PLY), "
        "relative to the case file",
    )
    body_unit: Literal["um", "mm", "cm", "m", "in"] = Field(
        "mm", description="kind 'stl': the length unit of the mesh file's coordinates (a mesh file carries none)",
    )
    placement: PlacementSpec = Field(
        default_factory=PlacementSpec,
        description="kind 'stl': where the tip face and the stream axis lie in the mesh file",
    )
    outlets: list[OutletSpec] = Field(
        default_factory=list,
        description="kind 'stl': the gas outlets on the body (carrier outlets carry the powder)",
    )
    detect: bool = Field(
        False,
        description="kind 'stl': measure each declared bore by ray casting along its axis and report the "
        "opening found (centre, diameter) beside the declared one",
    )
    repair: bool = Field(
        False,
        description="kind 'stl': repair an open or inverted mesh with trimesh (merge vertices, fill holes, "
        "fix the winding) instead of refusing it (CLI --repair)",
    )

    @property
    def ring_radius(self) -> float:
        """R_o = H_f tan(alpha) [m]: radius of the ring of outlet centres on the tip face."""
        return self.focus_distance * math.tan(self.jet_angle)

    @property
    def outlet_area(self) -> float:
        """Total powder-carrying outlet area [m^2]: N pi d_o^2/4 (discrete) or 2 pi R_o w (annular)."""
        if self.kind == "discrete":
            return self.jets * math.pi * self.outlet_diameter**2 / 4.0
        return 2.0 * math.pi * self.ring_radius * self.annular_gap

    @property
    def carrier_outlet_speed(self) -> float:
        """Mean carrier-gas speed at the powder outlets [m/s] = flow / area."""
        return self.carrier_gas_flow / self.outlet_area

    @property
    def shielding_outlet_speed(self) -> float:
        """Mean shielding-gas speed at the central outlet [m/s] (0 without shielding gas)."""
        return self.shielding_gas_flow / (math.pi * self.shielding_diameter**2 / 4.0)

    @property
    def top_radius(self) -> float:
        """Radius of the body at ``body_height`` [m]."""
        return 0.5 * self.tip_diameter + self.body_height * math.tan(self.cone_half_angle)

    @field_validator("body", mode="before")
    @classmethod
    def _body_file(cls, value: Any, info: ValidationInfo) -> Any:
        # Relative to the case file; stored absolute so that a case written elsewhere still finds it.
        if value is None or not isinstance(value, (str, Path)):
            return value
        path = Path(value).expanduser()
        full = path if path.is_absolute() else Path((info.context or {}).get("source_dir") or ".") / path
        if not full.is_file():
            raise ValueError(f"mesh file not found ({full.resolve()})" if not full.exists()
                             else f"not a file ({full.resolve()})")
        return str(full.resolve())

    @model_validator(mode="after")
    def _geometry(self) -> NozzleSpec:
        # The channels must be holes inside the body, apart from each other and from the central
        # bore: otherwise the nozzle geometry (SDF, outlet disks) is not what the user believes.
        # In the meridian plane a bore (or the slit) of half width h along a line inclined by
        # alpha spans rho = R_o + t tan(alpha) +- h / cos(alpha) at the height t above the tip
        # face; both bounds are linear in t, as is the body radius, so t = 0 and t = body_height
        # cover the whole body.
        if self.kind == "stl":
            return self._stl_rules()
        if self.outlets:
            raise RuleViolation("outlets", len(self.outlets), "declared outlets need kind = 'stl' "
                                "(the parametric kinds build their own)")
        discrete = self.kind == "discrete"
        h = self.outlet_diameter / 2 if discrete else self.annular_gap / 2
        width_key = "outlet_diameter" if discrete else "annular_gap"
        ta, ca = math.tan(self.jet_angle), math.cos(self.jet_angle)
        r_o, r_tip = self.ring_radius, 0.5 * self.tip_diameter
        for t, r_body in ((0.0, r_tip), (self.body_height, self.top_radius)):
            outer = r_o + t * ta + h / ca
            if outer >= r_body:
                raise RuleViolation(
                    "tip_diameter" if t == 0.0 else "cone_half_angle",
                    self.tip_diameter if t == 0.0 else self.cone_half_angle,
                    f"the {'jet bore' if discrete else 'annular slit'} (ring radius R_o = H_f tan(alpha) "
                    f"= {r_o * 1e3:.4g} mm, {width_key}) reaches rho = {outer * 1e3:.4g} mm at "
                    f"{t * 1e3:.4g} mm above the tip, outside the body radius {r_body * 1e3:.4g} mm "
                    f"there: the channel must stay inside the body",
                )
        shielding = self.shielding_gas_flow > 0
        inner = r_o - h / ca
        r_c = 0.5 * self.shielding_diameter if shielding else 0.0
        if inner <= r_c:
            raise RuleViolation(
                "shielding_diameter" if shielding else width_key,
                self.shielding_diameter if shielding else 2 * h,
                f"the powder channel's inner edge on the tip face (rho = R_o - {width_key}/(2 cos alpha) "
                f"= {inner * 1e3:.4g} mm) must lie outside the central bore (radius {r_c * 1e3:.4g} mm)",
            )
        if discrete and self.jets > 1:
            # The exit holes are ellipses of semi-major axis h / cos(alpha) (radial); bounding them
            # by circles, neighbouring holes are apart if the chord exceeds twice that.
            chord = 2 * r_o * math.sin(math.pi / self.jets)
            if chord <= 2 * h / ca:
                raise RuleViolation(
                    "jets", self.jets,
                    f"neighbouring jet bores overlap on the tip face: chord 2 R_o sin(pi/N) = "
                    f"{chord * 1e3:.4g} mm <= outlet_diameter / cos(alpha) = {2 * h / ca * 1e3:.4g} mm",
                )
        return self


    def _stl_rules(self) -> NozzleSpec:
        # The rules a mesh is not needed for; those on the body (file, watertight, outlets on its
        # surface, ...) are the geometry provider's (powderstream.nozzle.stl), run by check too.
        if self.body is None:
            raise RuleViolation("body", None, "kind = 'stl' needs the mesh file of the body")
        carriers = [o for o in self.outlets if o.role == "carrier"]
        if not carriers:
            raise RuleViolation("outlets", len(self.outlets),
                                "kind = 'stl' needs at least one [[nozzle.outlets]] with role = 'carrier'")
        names = [o.label(i) for i, o in enumerate(self.outlets)]
        for i, n in enumerate(names):
            if names.count(n) > 1:
                raise RuleViolation(f"outlets[{i}].name", n, "outlet names must be unique")
        for i, o in enumerate(self.outlets):
            if o.role == "shielding" and o.powder_share is not None:
                raise RuleViolation(f"outlets[{i}].powder_share", o.powder_share,
                                    "only carrier outlets carry powder")
        shares = [o.powder_share for o in carriers]
        if any(v is not None for v in shares):
            if any(v is None for v in shares):
                raise RuleViolation("outlets", [o.label(i) for i, o in enumerate(self.outlets) if o.role == "carrier"],
                                    "give powder_share on every carrier outlet or on none (equal shares)")
            total = sum(shares)
            # exact-sum rule up to round-off of decimal shares (1/3 written as 0.333333)
            if abs(total - 1.0) > 1e-6:
                raise RuleViolation("outlets", f"powder shares sum to {total:.9g}",
                                    "the carrier outlets' powder_share must sum to 1")
        # The totals are the outlets' sums; a total stated in the file must agree with them.
        sums = {"carrier_gas_flow": sum(o.gas_flow for o in carriers),
                "shielding_gas_flow": sum(o.gas_flow for o in self.outlets if o.role == "shielding")}
        for key, total in sums.items():
            stated = getattr(self, key)
            if key in self.model_fields_set and abs(stated - total) > 1e-9 * max(total, 1e-12):
                raise RuleViolation(key, stated,
                                    f"the {key.split('_')[0]} outlets' gas_flow sum to {total * 6e4:.6g} L/min; "
                                    f"state that total or leave {key} out (it is derived from the outlets)")
            self.__dict__[key] = total
        # The focus: where the carrier axes meet (the point nearest to all of them, least squares).
        fz = stl_focus(carriers)
        if not fz > 0:
            raise RuleViolation("outlets", [o.label(i) for i, o in enumerate(self.outlets) if o.role == "carrier"],
                                f"the carrier outlet axes must converge in front of the tip (they meet at "
                                f"z = {fz * 1e3:.4g} mm)")
        if "focus_distance" in self.model_fields_set and abs(self.focus_distance - fz) > 1e-3 * fz:
            raise RuleViolation("focus_distance", self.focus_distance,
                                f"the carrier outlet axes meet at z = {fz * 1e3:.6g} mm; state that or leave "
                                f"focus_distance out (it is derived from the outlets)")
        self.__dict__["focus_distance"] = fz
        # The mean inclination of the carrier axes (the graded grid and the analytical model read it).
        self.__dict__["jet_angle"] = float(np.mean([math.acos(min(1.0, o.unit_axis[2])) for o in carriers])) or 1e-9
        return self


def stl_focus(carriers: list) -> float:
    """[m] z of the point nearest (least squares) to the carrier outlet axes; an outlet on the
    nozzle axis pointing along it (an annulus, or one central jet) counts as its own centre line,
    which leaves the focus to the others (a lone such outlet: its centre + 1 m, no focus)."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for o in carriers:
        u, c = o.unit_axis, np.asarray(o.centre_point)
        if o.shape == "annulus":
            # the slit's local axes (inclined by its angle) meet on the nozzle axis at z_c + r/tan
            ang = o.angle
            if ang > 0:
                r = 0.25 * (o.inner_diameter + o.outer_diameter)
                return float(c[2] + r / math.tan(ang))
            return float(c[2] + 1.0)
        m = np.eye(3) - np.outer(u, u)
        a += m
        b += m @ c
    if np.linalg.matrix_rank(a) < 3:
        return float(np.mean([o.centre_point[2] for o in carriers]) + 1.0)
    return float(np.linalg.solve(a, b)[2])


# -------------------------------------------------------------------------------------- powder
class MaterialSpec(Section):
    """Powder material, in measurable terms; contact stiffness is derived."""

    name: str = Field("316L", description="material name (for the record)")
    density: Q("kg/m^3", gt=0, le=25000, help="particle density rho_p (316L: 7980)") = 7980.0
    youngs_modulus: Q("Pa", display="GPa", gt=0, le=2e12, help="Young's modulus E (316L: 193 GPa)") = "193 GPa"
    poisson_ratio: Dimless(gt=-1, lt=0.5, help="Poisson ratio nu (316L: 0.3)") = 0.3
    friction: Dimless(ge=0, le=10, help="Coulomb friction coefficient tan(phi)") = 0.3
    restitution: Dimless(
        gt=0, le=1, help="normal restitution coefficient (1 = perfectly elastic, the paper's)"
    ) = 1.0


class SizeDistributionSpec(Section):
    """Particle size distribution: a sieve table or a truncated log-normal law.

    Default: 316L sieve fractions 45-53-63-75-90-106 um with generic mass fractions (not a
    measured powder)."""

    kind: Literal["table", "lognormal"] = Field(
        "table", description="'table': sieve fractions; 'lognormal': by d10/d50/d90 (truncated)"
    )
    basis: Literal["mass", "number"] = Field(
        "mass",
        description="whether the table fractions, or the lognormal d10/d50/d90, are by mass "
        "(sieve and laser-diffraction data) or by number",
    )
    edges: QList(
        "m", display="um", gt=0, le=0.01, min_length=2,
        help="table: sieve edges, increasing (len = len(fractions) + 1)",
    ) = ["45 um", "53 um", "63 um", "75 um", "90 um", "106 um"]
    fractions: QList(
        "", ge=0, le=1, min_length=1, help="table: fraction of each sieve interval (sum 1)"
    ) = [0.10, 0.20, 0.30, 0.25, 0.15]
    d10: Q("m", display="um", gt=0, le=0.01, help="lognormal: 10 % diameter (on the basis)") = "52 um"
    d50: Q("m", display="um", gt=0, le=0.01, help="lognormal: median diameter") = "70 um"
    d90: Q("m", display="um", gt=0, le=0.01, help="lognormal: 90 % diameter") = "95 um"
    d_min: Q("m", display="um", gt=0, le=0.01, help="lognormal: lower truncation diameter") = "45 um"
    d_max: Q("m", display="um", gt=0, le=0.01, help="lognormal: upper truncation diameter") = "106 um"

    @property
    def support(self) -> tuple[float, float]:
        """Smallest and largest diameter that can occur [m]."""
        if self.kind == "table":
            return self.edges[0], self.edges[-1]
        return self.d_min, self.d_max

    @model_validator(mode="after")
    def _rules(self) -> SizeDistributionSpec:
        if self.kind == "table":
            e, f = self.edges, self.fractions
            if any(b <= a for a, b in zip(e, e[1:])):
                raise RuleViolation("edges", e, "sieve edges must be strictly increasing")
            if len(f) != len(e) - 1:
                raise RuleViolation(
                    "fractions", f,
                    f"need one fraction per sieve interval: {len(e) - 1} for {len(e)} edges, got {len(f)}",
                )
            total = math.fsum(f)
            if abs(total - 1.0) > 1e-9:
                raise RuleViolation(
                    "fractions", f, f"fractions must sum to 1 (within 1e-9); they sum to {total:.12g}"
                )
        else:
            if not self.d10 < self.d50 < self.d90:
                raise RuleViolation(
                    "d50", self.d50,
                    f"need d10 < d50 < d90; got {self.d10 / UM:g}, {self.d50 / UM:g}, {self.d90 / UM:g} um",
                )
            if not self.d_min < self.d50 < self.d_max:
                raise RuleViolation(
                    "d_min", self.d_min,
                    f"need d_min < d50 < d_max; got {self.d_min / UM:g}, {self.d50 / UM:g}, {self.d_max / UM:g} um",
                )
        return self



class SpeedLaw(Section):
    """Distribution of the particle speed at the outlet, for one size fraction."""

    toml_inline: ClassVar[bool] = True  # written as an inline table in a case file

    law: Literal["normal", "lognormal"] = Field(
        "normal", description="'normal' (truncated at 0) or 'lognormal' with the given mean and std"
    )
    mean: Q("m/s", gt=0, le=1000, help="mean speed") = 8.0
    std: Q("m/s", ge=0, le=1000, help="standard deviation of the speed") = 0.8


class PolarAngleLaw(Section):
    """Distribution of the angle between the particle velocity and the outlet axis."""

    toml_inline: ClassVar[bool] = True  # written as an inline table in a case file

    law: Literal["folded_normal", "uniform_cone"] = Field(
        "folded_normal",
        description="'folded_normal': |N(0, sigma)|; 'uniform_cone': directions uniform over the "
        "solid angle of a cone of half angle max",
    )
    sigma: Q(
        "rad", display="deg", gt=0, lt=math.pi / 2, help="folded_normal: standard deviation",
        optional=True,
    ) = None
    max: Q("rad", display="deg", gt=0, lt=math.pi / 2, help="uniform_cone: cone half angle", optional=True) = None

    @model_validator(mode="after")
    def _params(self) -> PolarAngleLaw:
        need = "sigma" if self.law == "folded_normal" else "max"
        other = "max" if need == "sigma" else "sigma"
        if getattr(self, need) is None:
            raise RuleViolation(need, None, f"law '{self.law}' needs '{need}' (an angle, e.g. '1.5 deg')")
        if getattr(self, other) is not None:
            raise RuleViolation(
                other, getattr(self, other), f"law '{self.law}' takes '{need}', not '{other}'"
            )
        return self


class AzimuthLaw(Section):
    """Distribution of the azimuth of the velocity around the outlet axis."""

    toml_inline: ClassVar[bool] = True  # written as an inline table in a case file

    law: Literal["uniform", "von_mises"] = Field(
        "uniform", description="'uniform' on [0, 2 pi) or 'von_mises'(mean, kappa)"
    )
    mean: Q("rad", display="deg", ge=-2 * math.pi, le=2 * math.pi, help="von_mises: mean azimuth", optional=True) = None
    kappa: Dimless(ge=0, le=1e6, help="von_mises: concentration (0 = uniform)", optional=True) = None

    @model_validator(mode="after")
    def _params(self) -> AzimuthLaw:
        if self.law == "von_mises":
            for k in ("mean", "kappa"):
                if getattr(self, k) is None:
                    raise RuleViolation(k, None, f"law 'von_mises' needs '{k}'")
        else:
            for k in ("mean", "kappa"):
                if getattr(self, k) is not None:
                    raise RuleViolation(k, getattr(self, k), "law 'uniform' takes no parameters")
        return self


class OutletFraction(Section):
    """Outlet boundary condition of the particles with d_min <= d < d_max."""

    d_min: Q("m", display="um", ge=0, le=0.01, help="smallest diameter of the fraction") = "45 um"
    d_max: Q("m", display="um", gt=0, le=0.01, help="largest diameter of the fraction") = "53 um"
    speed: SpeedLaw = Field(default_factory=SpeedLaw, description="speed distribution")
    polar_angle: PolarAngleLaw = Field(
        default_factory=lambda: PolarAngleLaw(law="folded_normal", sigma="1.5 deg"),
        description="polar angle to the outlet axis (default folded normal, sigma 1.5 deg)",
    )
    azimuth: AzimuthLaw = Field(default_factory=AzimuthLaw, description="azimuth around the axis")

    @model_validator(mode="after")
    def _order(self) -> OutletFraction:
        if not self.d_min < self.d_max:
            raise RuleViolation("d_max", self.d_max, f"need d_min < d_max (d_min = {self.d_min / UM:g} um)")
        return self


def _generic_fraction(lo_um: float, hi_um: float, mean: float, std: float) -> OutletFraction:
    return OutletFraction(
        d_min=f"{lo_um:g} um", d_max=f"{hi_um:g} um", speed=SpeedLaw(law="normal", mean=mean, std=std)
    )


def _default_fractions() -> list[OutletFraction]:
    # Generic, NOT measured: plausible DED values (particles slower than the ~12.6 m/s carrier gas
    # of the default jets, small particles faster than large ones); polar angle |N(0, 1.5 deg)|,
    # azimuth uniform. Replace with `powderstream bc` output from camera images.
    return [
        _generic_fraction(45, 53, 8.0, 0.8),
        _generic_fraction(53, 63, 7.7, 0.8),
        _generic_fraction(63, 75, 7.3, 0.7),
        _generic_fraction(75, 90, 6.9, 0.7),
        _generic_fraction(90, 106, 6.5, 0.7),
    ]


class OutletBCSpec(Section):
    """Outlet boundary condition: one entry per size fraction. In a case file it is either an
    inline table (``[[powder.outlet_bc.fractions]]``) or a file name (relative to the case file)
    of a TOML file with ``[[fractions]]`` tables of the same form. The default values are generic
    (plausible for DED), not measured."""

    toml_as_file: ClassVar[bool] = True  # written as its file's name when loaded from one, unchanged

    fractions: list[OutletFraction] = Field(
        default_factory=_default_fractions,
        min_length=1,
        description="per size fraction: d_min, d_max, speed, polar_angle, azimuth (default: "
        "generic, not measured: 45-53 um 8.0+-0.8 m/s ... 90-106 um 6.5+-0.7 m/s, polar angle "
        "folded normal sigma 1.5 deg, azimuth uniform)",
    )
    _source: str | None = PrivateAttr(None)
    _loaded: dict | None = PrivateAttr(None)  # the values read from the file, to detect edits

    @property
    def source(self) -> str | None:
        """The file name this BC was read from, as written in the case (None if inline)."""
        return self._source

    def unchanged_since_load(self) -> bool:
        """True if the values still are those read from ``source`` (a written case then refers
        to the file; after an in-code edit it writes the BC inline instead)."""
        return self._loaded is not None and self.model_dump() == self._loaded

    @model_validator(mode="after")
    def _contiguous(self) -> OutletBCSpec:
        f = sorted(self.fractions, key=lambda x: x.d_min)
        for i, (a, b) in enumerate(zip(f, f[1:])):
            tol = 1e-9 * b.d_min
            if b.d_min < a.d_max - tol:
                raise RuleViolation(
                    f"fractions[{i + 1}].d_min", b.d_min,
                    f"size fractions overlap ({a.d_min / UM:g}-{a.d_max / UM:g} um and "
                    f"{b.d_min / UM:g}-{b.d_max / UM:g} um): a diameter must belong to one fraction",
                )
            if b.d_min > a.d_max + tol:
                raise RuleViolation(
                    f"fractions[{i + 1}].d_min", b.d_min,
                    f"gap between size fractions: {a.d_max / UM:g} to {b.d_min / UM:g} um has no "
                    "boundary condition",
                )
        return self

    def fraction_of(self, diameter: float) -> int:
        """Index (in ``fractions``) of the fraction holding ``diameter`` [m]; -1 if none."""
        for i, fr in enumerate(self.fractions):
            if fr.d_min <= diameter < fr.d_max:
                return i
        # The largest diameter of the support belongs to the top fraction.
        top = max(range(len(self.fractions)), key=lambda i: self.fractions[i].d_max)
        if diameter == self.fractions[top].d_max:
            return top
        return -1


def load_outlet_bc(path: str | Path, *, key: str = "outlet_bc") -> OutletBCSpec:
    """Read an outlet-BC TOML file (``[[fractions]]`` tables); errors are :class:`CaseError`
    naming the file and the key inside it."""
    path = Path(path)
    raw = read_toml(path, key=key)
    bc = validate(OutletBCSpec, raw, source=str(path))
    bc._source = str(path)
    bc._loaded = bc.model_dump()
    return bc


class PowderSpec(Section):
    """The powder: feed rate, material, size distribution and outlet boundary condition."""

    mass_flow: Q(
        "kg/s", display="g/min", gt=0, le=1.0, help="powder mass flow, total over all outlets"
    ) = "20 g/min"
    material: MaterialSpec = Field(default_factory=MaterialSpec, description="powder material")
    size_distribution: SizeDistributionSpec = Field(
        default_factory=SizeDistributionSpec, description="particle size distribution"
    )
    outlet_bc: OutletBCSpec = Field(
        default_factory=OutletBCSpec,
        description="outlet boundary condition per size fraction: an inline table, or a file name "
        "(relative to the case file) of a TOML file with [[fractions]]",
    )

    @field_validator("outlet_bc", mode="before")
    @classmethod
    def _bc_file(cls, value: Any, info: ValidationInfo) -> Any:
        if not isinstance(value, (str, Path)):
            return value
        base = Path((info.context or {}).get("source_dir") or ".")
        path = Path(value)
        full = path if path.is_absolute() else base / path
        from ..errors import CaseError

        try:
            bc = load_outlet_bc(full, key="powder.outlet_bc")
        except CaseError as exc:
            inner = "; ".join(
                (v.rule if v.key == "powder.outlet_bc" else f"{v.key} = {v.value!r}: {v.rule}")
                for v in exc.violations
            )
            raise RuleViolation("", str(value), f"outlet BC file {str(full)!r}: {inner}") from None
        bc._source = str(value)
        return bc


# -------------------------------------------------------------------------------------- domain
class SubstrateSpec(Section):
    """Optional flat substrate (workpiece): normal to the nozzle axis, or inclined about the y axis."""

    toml_inline: ClassVar[bool] = True  # written as an inline table in a case file

    enabled: bool = Field(False, description="whether a substrate plane closes the domain")
    standoff: Q(
        "m", display="mm", gt=0, le=1.0, help="distance of the substrate from the tip face (0 < s <= z_max)"
    ) = "16 mm"
    particles: Literal["absorb", "rebound", "capture"] = Field(
        "absorb",
        description="what the substrate does to a particle that reaches it: 'absorb' (removed and counted as "
        "deposited), 'rebound' (the contact law with the powder's restitution; it may leave), 'capture' (with the "
        "laser on: a particle arriving molten inside the melt pool sticks and is counted as deposited, the rest "
        "rebound)",
    )
    tilt: Q("rad", display="deg", ge=0, le=math.radians(60.0),
            help="inclination of the substrate about the y axis: the plane z = standoff + x tan(tilt) "
                 "through the nozzle axis (0 = normal to the axis)") = "0 deg"

    @property
    def wall_tilt(self) -> float:
        """[rad] the inclination of the substrate wall: ``tilt`` when the substrate is enabled, else 0
        (without the wall the laser's substrate plane is normal to the axis)."""
        return float(self.tilt) if self.enabled else 0.0

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of the plane pointing into the substrate (away from the nozzle) [-]."""
        return np.array([-math.sin(self.tilt), 0.0, math.cos(self.tilt)])

    def z_at(self, x):
        """[m] z of the plane above the points of abscissa ``x`` [m]."""
        return self.standoff + np.asarray(x, dtype=float) * math.tan(self.tilt)


class GridSpec(Section):
    """CFD grid: Cartesian, uniform or graded per axis."""

    spacing: Q("m", display="mm", gt=0, le=0.1, help="finest cell size (at the jets and the axis)") = "0.25 mm"
    grading: Literal["uniform", "graded"] = Field(
        "uniform",
        description="'uniform': spacing everywhere; 'graded': spacing in the jet/axis region, "
        "growing by at most 'growth' per cell up to coarse_spacing outside",
    )
    coarse_spacing: Q("m", display="mm", gt=0, le=0.1, help="graded: largest cell size") = "0.75 mm"
    growth: Dimless(ge=1, le=2, help="graded: largest ratio of neighbouring cell sizes") = 1.1

    @model_validator(mode="after")
    def _sizes(self) -> GridSpec:
        if self.coarse_spacing < self.spacing:
            raise RuleViolation(
                "coarse_spacing", self.coarse_spacing,
                f"must be >= spacing = {self.spacing / MM:g} mm",
            )
        return self


class DomainSpec(Section):
    """The box simulated: |x|, |y| <= half_width, z_min <= z <= z_max (z from the tip face)."""

    half_width: Q("m", display="mm", gt=0, le=1.0, help="half width of the box in x and y") = "9 mm"
    z_min: Q("m", display="mm", ge=-1.0, le=0, help="lower z of the box (<= 0: above the tip face)") = "-6 mm"
    z_max: Q("m", display="mm", gt=0, le=1.0, help="upper z of the box (toward the workpiece)") = "20 mm"
    substrate: SubstrateSpec = Field(default_factory=SubstrateSpec, description="optional substrate")
    grid: GridSpec = Field(default_factory=GridSpec, description="CFD grid")

    @property
    def gas_z_end(self) -> float:
        """[m] upper z of the gas grid: z_max, or the substrate's farthest point in the box (its
        standoff when it is normal to the axis)."""
        s = self.substrate
        if not s.enabled:
            return self.z_max
        return min(self.z_max, float(s.z_at(self.half_width))) if s.tilt else min(self.z_max, s.standoff)

    @model_validator(mode="after")
    def _grid_fits(self) -> DomainSpec:
        if self.grid.spacing * 2 > self.half_width:
            raise RuleViolation(
                "grid.spacing", self.grid.spacing,
                f"need at least 4 cells across the box: spacing <= half_width/2 = {self.half_width / 2 / MM:g} mm",
            )
        return self


# ------------------------------------------------------------------------------------ numerics
class DEMSpec(Section):
    """DEM numerics."""

    contact_law: CONTACT_LAWS.literal() = Field(  # type: ignore[valid-type]
        "linear", description=CONTACT_LAWS.description(),
    )
    shear_stiffness_ratio: Dimless(gt=0, le=1, help="linear law: k_s / k_n (YADE's 'poisson')") = 0.25
    timestep_fraction: Dimless(
        gt=0, le=1, help="DEM step as a fraction of the P-wave critical step min r sqrt(rho/E)"
    ) = 0.3
    multirate: bool = Field(
        True, description="large flight step for particles far from any contact"
    )
    flight_step: Q("s", display="us", gt=0, le=1.0, help="upper bound of the large (flight) step (5 us: fastest measured for 20-50 g/min)") = "5 us"
    reduced_youngs_modulus: Q(
        "Pa", display="GPa", gt=0, le=2e12,
        help="explicit opt-in to a softer E for the contact stiffness (logged as a warning); "
        "unset = the material's E",
        optional=True,
    ) = None


class CFDSpec(Section):
    """Gas solver numerics."""

    courant: Dimless(gt=0, le=1, help="Courant number of the gas time step") = 0.5
    max_timestep: Q("s", gt=0, le=1.0, help="upper bound of the gas time step") = 1e-5
    piso_correctors: Int(ge=1, le=10, help="PISO pressure corrector steps") = 2
    pressure_tolerance: Dimless(gt=0, lt=1, help="relative tolerance of the pressure solve") = 1e-6
    pressure_relative_tolerance: Dimless(
        ge=0, lt=1,
        help="OpenFOAM's relTol for the non-final PISO correctors: their pressure solve also stops once its "
        "residual fell by this factor (as icoFoam's tutorials, 0.05); the last corrector always solves to "
        "pressure_tolerance; 0 = every corrector to pressure_tolerance",
    ) = 0.05
    pressure_max_iterations: Int(ge=1, le=100000, help="iteration limit of the pressure solve") = 500
    steady_tolerance: Dimless(gt=0, lt=1, help="steady gas state: relative change per step to stop") = 1e-5
    steady_max_steps: Int(ge=0, le=10_000_000, help="steady gas state: step limit (0 = no steady start)") = 20000
    steady_start_coarsening: Dimless(
        ge=1, le=4,
        help="steady gas state: grid sequencing, the first two of the three flow-through times on a grid "
        "this many times coarser (at most: reduced to keep 4 cells across each outlet), the last on the "
        "case grid; 1 = all on the case grid",
    ) = 1.5
    convection: Literal["limited", "linear"] = Field(
        "limited",
        description="gas convection scheme: 'limited' (van Leer TVD, bounded, courant <= 0.5; nozzle "
        "flows) or 'linear' (central, unbounded at high cell Reynolds numbers; verification cases)",
    )
    reference_pressure: Q(
        "Pa", ge=-1e7, le=1e7,
        help="p0 of the total-pressure free boundary (gauge; kinematic p0/rho inside the solver)",
    ) = 0.0

    @model_validator(mode="after")
    def _tolerances(self) -> CFDSpec:
        if self.steady_max_steps > 0 and self.steady_tolerance <= self.pressure_tolerance:
            raise RuleViolation(
                "steady_tolerance", self.steady_tolerance,
                f"must exceed cfd.pressure_tolerance = {self.pressure_tolerance:g}: the pressure solve "
                "leaves a change of about its tolerance in every step",
            )
        return self


class CouplingSpec(Section):
    """Gas-particle coupling."""

    mode: Literal["four_way", "two_way", "one_way", "ballistic"] = Field(
        "four_way",
        description="'four_way': drag, reaction, collisions; 'two_way': no collisions; "
        "'one_way': no reaction on the gas; 'ballistic': no gas",
    )
    drag: DRAG_LAWS.literal() = Field(  # type: ignore[valid-type]
        "schiller_naumann", description=DRAG_LAWS.description(),
    )
    deposit: Literal["cell", "trilinear"] = Field(
        "cell",
        description="reaction force deposit: 'cell' holding the particle (the paper's) or 'trilinear' to 8 cells",
    )


_Positions = QList("m", display="mm", gt=0, le=1.0, min_length=1, help="standoffs from the tip face")


class ProbeSpec(Section):
    """A gas probe: the gas velocity and pressure at a point, sampled over the run (coupled modes)."""

    name: str = Field(..., min_length=1, description="name of the probe (its key in summary.json)")
    position: QList(
        "m", display="mm", ge=-1.0, le=1.0, min_length=3, max_length=3,
        help="(x, y, z) of the point in the nozzle frame",
    )


class CameraSpec(Section):
    """A virtual camera of the stream: the particle positions recorded at its
    frame rate (``camera.h5``), rendered as a lab's camera would image them and analysed as
    measured frames are (``camera/stream.json``, the "as imaged" diameters in summary.json).

    Image frame: rows along z (the first row's centre at ``top`` + half a pixel), columns along the
    lateral axis normal to the view (x for ``view = "y"``, y for ``view = "x"``), the image centre
    column on the nozzle axis. Orthographic projection along the view axis."""

    kind: Literal["backlit", "light_sheet"] = Field(
        "backlit", description="back-lit: every particle an opaque disk of its diameter on a bright background; "
        "light_sheet: only the particles within the sheet, bright by their projected area")
    view: Literal["y", "x"] = Field("y", description="the axis the camera looks along (the depth axis)")
    frame_rate: Q("1/s", display="Hz", gt=0, le=1e7, help="frames per second") = "14400 Hz"
    exposure: Q("s", display="us", gt=0, le=0.01, help="exposure of a frame (motion blur)") = "2 us"
    pixel_size: Q("m", display="um", gt=0, le=1e-3, help="pixel size in the object plane") = "20 um"
    width: Int(ge=16, le=8192, help="image columns [px]") = 512
    height: Int(ge=16, le=8192, help="image rows [px]") = 1100
    top: Q("m", display="mm", ge=-0.05, le=1.0, help="standoff of the top edge of the image") = "0 mm"
    depth_of_field: Q("m", display="mm", gt=0, le=1.0, optional=True,
                      help="back-lit: only particles within +- half of it from the focal plane (through the axis) "
                      "are sharp enough to be detected; unset = all in focus") = None
    sheet_thickness: Q("m", display="mm", gt=0, le=0.1, help="light sheet: thickness, centred on the axis") = "0.2 mm"
    start: Q("s", display="ms", ge=0, le=3600, help="time of the first frame (after the filling transient)") = "2 ms"
    threshold: float = Field(100.0, gt=0, lt=255, allow_inf_nan=False,
                             description="binarisation level of the rendered 8-bit frames [grey] (200 = full contrast)")
    band: Q("m", display="mm", gt=0, le=0.01, help="height of the row band of each lateral profile") = "0.2 mm"
    render: bool = Field(True, description="render and analyse the frames at the end of the run (else: "
                         "powderstream stream render RUN_OUT)")

    @model_validator(mode="after")
    def _sheet(self) -> CameraSpec:
        if self.kind == "light_sheet" and self.depth_of_field is not None:
            raise ValueError("depth_of_field: a light-sheet image has the sheet thickness as its depth; "
                             "leave depth_of_field unset with kind = 'light_sheet'")
        if self.exposure >= 1.0 / self.frame_rate:
            raise ValueError(f"exposure: {self.exposure:g} s is not shorter than the frame interval "
                             f"{1.0 / self.frame_rate:g} s (frame_rate)")
        return self

    def band_limits(self) -> tuple[float, float]:
        """[m] the first and last standoff whose row band lies inside the image."""
        nb = max(1, int(round(self.band / self.pixel_size)))
        return self.top + nb / 2 * self.pixel_size, self.top + (self.height - nb / 2) * self.pixel_size

    def field_planes(self, planes: Any) -> list[float]:
        """The plane standoffs [m] inside the field: where the imaged diameters are reported."""
        z0, z1 = self.band_limits()
        return [float(z) for z in planes if z0 <= z <= z1]


class OutputsSpec(Section):
    """What is recorded."""

    planes: Literal["auto"] | _Positions = Field(
        "auto",
        description="plane standoffs [m] where crossings are recorded; 'auto' = every 1 mm from "
        "1 mm to H_f + 6 mm (inside the domain)",
    )
    map_planes: Literal["auto"] | _Positions = Field(
        "auto",
        description="standoffs [m] of the concentration maps; 'auto' = H_f - 4 mm, H_f, H_f + 4 mm",
    )
    melt_pool_radii: QList(
        "m", display="mm", gt=0, le=0.1, min_length=1, help="radii for the catchment efficiency"
    ) = ["0.5 mm", "1 mm", "1.5 mm"]
    snapshot_interval: Q("s", display="ms", gt=0, le=3600, help="particle snapshot (VTK) interval") = "0.5 ms"
    field_interval: Q("s", display="ms", gt=0, le=3600, help="gas field (VTK) interval") = "2 ms"
    checkpoint_interval: Q("s", display="ms", gt=0, le=3600, help="checkpoint interval") = "2 ms"
    probes: list[ProbeSpec] = Field(
        default_factory=list,
        description="gas probes (coupled modes): velocity and pressure time series at named points, "
        "into probes.h5, their mean in summary.json",
    )
    probe_interval: Q("s", display="ms", gt=0, le=3600, help="gas probe sampling interval") = "0.01 ms"
    camera: CameraSpec | None = Field(
        None, description="a virtual camera of the stream (particle positions at its frame rate into camera.h5, "
        "its images analysed as measured ones); unset = none")
    figures: bool = Field(True, description="write PNG figures at the end of the run")

    @field_validator("planes", "map_planes", mode="before")
    @classmethod
    def _auto_or_list(cls, value: Any) -> Any:
        if isinstance(value, str) and value != "auto":
            raise ValueError("must be 'auto' or a list of standoffs, e.g. ['4 mm', '12 mm']")
        return value


# --------------------------------------------------------------------------------------- laser
from .laser import LaserMaterialSpec, LaserSpec, laser_cross_rules  # noqa: E402 (needs Section above)

__all__ += ["LaserMaterialSpec", "LaserSpec"]


# ---------------------------------------------------------------------------------------- case
class Case(Section):
    """A powderstream case: everything a run needs, SI inside.

    ``Case.load(path)`` reads a TOML file, ``case.dump(path)`` / ``case.to_toml()`` write one with
    every value visible in a readable unit, ``Case.default()`` is the built-in generic case.
    """

    seed: Int(ge=0, le=2**63 - 1, help="root seed of every random stream") = 12345
    run: RunSpec = Field(default_factory=RunSpec, description="run control")
    gas: GasSpec = Field(default_factory=GasSpec, description="carrier and shielding gas")
    head: HeadSpec = Field(default_factory=HeadSpec, description="head orientation and gravity")
    nozzle: NozzleSpec = Field(default_factory=NozzleSpec, description="coaxial nozzle geometry and gas flows")
    powder: PowderSpec = Field(default_factory=PowderSpec, description="powder feed")
    domain: DomainSpec = Field(default_factory=DomainSpec, description="simulated box and CFD grid")
    dem: DEMSpec = Field(default_factory=DEMSpec, description="DEM numerics")
    cfd: CFDSpec = Field(default_factory=CFDSpec, description="gas solver numerics")
    coupling: CouplingSpec = Field(default_factory=CouplingSpec, description="gas-particle coupling")
    outputs: OutputsSpec = Field(default_factory=OutputsSpec, description="recorded outputs")
    laser: LaserSpec = Field(default_factory=LaserSpec, description="laser beam through the stream (off at power 0)")

    _source_dir: Path | None = PrivateAttr(None)
    _source_file: Path | None = PrivateAttr(None)
    _raw: dict | None = PrivateAttr(None)  # what the user wrote (the file's tables), for messages

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any):  # type: ignore[override]
        case = super().model_validate(obj, **kwargs)
        if isinstance(obj, dict):
            import copy

            case._raw = copy.deepcopy(obj)
        return case

    def user_value(self, key: str, value: Any = None) -> Any:
        """The value of the dotted ``key`` as the user wrote it (``"0.5 mm"``), else the case's
        value written in the case file's unit (``"0.5 mm"`` for the SI 0.0005); for messages."""
        cur: Any = self._raw
        for part in key.split("."):
            cur = cur.get(part) if isinstance(cur, dict) else None
        if cur is not None and not isinstance(cur, (dict, list)):
            return cur
        obj: Any = self
        parts = key.split(".")
        try:
            for part in parts[:-1]:
                obj = getattr(obj, part)
            v = getattr(obj, parts[-1])
        except AttributeError:
            return value
        from .io import format_value

        return format_value(v, type(obj), parts[-1])

    # ---- I/O (the TOML text in .io; here so that the API reads Case.load / case.dump)
    @classmethod
    def load(cls, path: str | Path) -> Case:
        """Read and validate a TOML case file (relative paths from the file's folder); any
        problem is a :class:`CaseError`."""
        path = Path(path)
        raw = read_toml(path)
        case = validate(cls, raw, source=str(path), context={"source_dir": str(path.parent)})
        case._raw = raw
        case._source_dir = path.parent.resolve()
        case._source_file = path.resolve()
        return case

    @classmethod
    def default(cls) -> Case:
        """The built-in generic case (three-jet nozzle, H_f = 12 mm, 316L, 20 g/min)."""
        return cls()

    def to_toml(self) -> str:
        """The case as TOML text, every value shown with its unit and help text."""
        return case_to_toml(self)

    def dump(self, path: str | Path) -> None:
        """Write the case to ``path`` as TOML (see :meth:`to_toml`)."""
        path = Path(path)
        path.write_text(case_to_toml(self, target_dir=path.parent), encoding="utf-8")

    def revalidate(self) -> Case:
        """A checked copy: runs every rule again, including the cross-section ones that an
        in-code assignment to one section (``case.domain.z_max = ...``) does not re-run."""
        new = validate(Case, self.model_dump(), context={"source_dir": str(self.source_dir)})
        new._source_dir, new._source_file = self._source_dir, self._source_file
        new.powder.outlet_bc._source = self.powder.outlet_bc._source
        new.powder.outlet_bc._loaded = self.powder.outlet_bc._loaded
        return new

    @property
    def source_dir(self) -> Path:
        """Folder of the case file (for relative paths); the working directory if none."""
        return self._source_dir if self._source_dir is not None else Path.cwd()

    @property
    def source_file(self) -> Path | None:
        """The case file this case was loaded from (None if built in code)."""
        return self._source_file

    # ---- derived values
    @property
    def youngs_modulus_contact(self) -> float:
        """E used for contact stiffness [Pa]: the reduced one if opted in, else the material's."""
        e = self.dem.reduced_youngs_modulus
        return e if e is not None else self.powder.material.youngs_modulus

    @property
    def plane_positions(self) -> np.ndarray:
        """Resolved ``outputs.planes`` [m], increasing, inside the domain (and before the substrate)."""
        if self.outputs.planes == "auto":
            n = int(math.floor((self.nozzle.focus_distance + 6 * MM) / MM + 1e-9))
            z = np.arange(1, n + 1) * MM
        else:
            z = np.array(sorted(self.outputs.planes), dtype=float)
        return z[z < self._z_end]

    @property
    def map_plane_positions(self) -> np.ndarray:
        """Resolved ``outputs.map_planes`` [m]."""
        if self.outputs.map_planes == "auto":
            h = self.nozzle.focus_distance
            z = np.array([h - 4 * MM, h, h + 4 * MM])
            z = z[z > 0]
        else:
            z = np.array(sorted(self.outputs.map_planes), dtype=float)
        return z[z < self._z_end]

    @property
    def _z_end(self) -> float:
        """[m] the recording planes end at the substrate on the axis (an inclined substrate cuts
        the planes beyond its nearest point on one side: no particle crosses them there)."""
        s = self.domain.substrate
        return min(self.domain.z_max, s.standoff) if s.enabled else self.domain.z_max

    @model_validator(mode="after")
    def _cross_rules(self) -> Case:
        n, d = self.nozzle, self.domain
        if not n.focus_distance < d.z_max:
            raise RuleViolation(
                "nozzle.focus_distance", n.focus_distance,
                f"the focus must lie inside the domain: 0 < focus_distance < domain.z_max = {d.z_max / MM:g} mm",
            )
        half = n.outlet_diameter / 2 if n.kind == "discrete" else n.annular_gap / 2
        # (a mesh body's extent is checked against the box by its geometry provider)
        if n.kind != "stl" and (n.ring_radius + half >= d.half_width or n.tip_diameter / 2 >= d.half_width):
            raise RuleViolation(
                "domain.half_width", d.half_width,
                f"the tip face (radius {n.tip_diameter / 2 / MM:g} mm) and the outlets (out to "
                f"{(n.ring_radius + half) / MM:.4g} mm) must lie inside the box",
            )
        if n.kind == "stl" and self.run.backend == "yade-openfoam":
            raise RuleViolation(
                "run.backend", self.run.backend,
                "the yade-openfoam backend builds its body from the parametric nozzle (a revolved body "
                "minus the bores); a mesh body (nozzle.kind = 'stl') would need the STL meshed into its "
                "OpenFOAM grid and YADE facets, which it lacks in this version: use backend = 'native'",
            )
        if d.substrate.standoff > d.z_max:
            raise RuleViolation(
                "domain.substrate.standoff", d.substrate.standoff,
                f"must be inside the domain: 0 < standoff <= domain.z_max = {d.z_max / MM:g} mm",
            )
        if d.substrate.enabled and d.substrate.tilt:
            rise = d.half_width * math.tan(d.substrate.tilt)
            if d.substrate.standoff + rise > d.z_max or d.substrate.standoff - rise <= 0.0:
                raise RuleViolation(
                    "domain.substrate.tilt", f"{math.degrees(d.substrate.tilt):.4g} deg",
                    f"the inclined plane runs from {(d.substrate.standoff - rise) / MM:.4g} to "
                    f"{(d.substrate.standoff + rise) / MM:.4g} mm across the box (half_width "
                    f"{d.half_width / MM:g} mm); it must stay inside 0 < z <= domain.z_max = {d.z_max / MM:g} mm: "
                    "a smaller tilt, a larger z_max or a smaller half_width",
                )
            if self.run.backend == "yade-openfoam":
                raise RuleViolation(
                    "domain.substrate.tilt", f"{math.degrees(d.substrate.tilt):.4g} deg",
                    "the yade-openfoam backend closes its mesh with a flat substrate patch only: use "
                    "tilt = 0 or backend = 'native'",
                )
        lo, hi = self.powder.size_distribution.support
        fr = self.powder.outlet_bc.fractions
        bc_lo, bc_hi = min(f.d_min for f in fr), max(f.d_max for f in fr)
        tol = 1e-9 * hi
        if bc_lo > lo + tol or bc_hi < hi - tol:
            raise RuleViolation(
                "powder.outlet_bc", f"{bc_lo / UM:g}-{bc_hi / UM:g} um",
                f"the outlet BC fractions must cover the size distribution's support "
                f"{lo / UM:g}-{hi / UM:g} um",
            )
        e = self.dem.reduced_youngs_modulus
        if e is not None and e > self.powder.material.youngs_modulus:
            raise RuleViolation(
                "dem.reduced_youngs_modulus", e,
                f"a reduced E must not exceed the material's E = {self.powder.material.youngs_modulus / 1e9:g} GPa",
            )
        if self.gas.composition and (self.coupling.mode == "ballistic" or self.run.backend != "native"):
            # the argon fraction is carried by the native gas solver: no gas, no composition
            raise RuleViolation(
                "gas.composition", True,
                f"needs the gas solver of the native backend (coupling.mode = '{self.coupling.mode}', "
                f"run.backend = '{self.run.backend}'): accepted with coupling.mode one of four_way, "
                f"two_way, one_way and run.backend = 'native'",
            )
        for registry, name in ((DRAG_LAWS, self.coupling.drag), (CONTACT_LAWS, self.dem.contact_law)):
            try:
                registry.require_backend(name, self.run.backend)
            except CaseError as exc:
                raise RuleViolation(exc.key, name, exc.rule) from None
        names = [p.name for p in self.outputs.probes]
        for i, p in enumerate(self.outputs.probes):
            x, y, z = p.position
            if not (abs(x) < d.half_width and abs(y) < d.half_width and d.z_min < z < self._z_end):
                raise RuleViolation(f"outputs.probes.{i}.position", p.position,
                                    "a probe must lie inside the domain box")
            if names.count(p.name) > 1:
                raise RuleViolation(f"outputs.probes.{i}.name", p.name, "probe names must be unique")
        if self.outputs.probes and self.coupling.mode == "ballistic":
            raise RuleViolation("outputs.probes", names,
                                "gas probes have no use in coupling.mode = 'ballistic' (no gas)")
        for key in ("planes", "map_planes"):
            v = getattr(self.outputs, key)
            if v != "auto":
                bad = [z for z in v if z > d.z_max]
                if bad:
                    raise RuleViolation(
                        f"outputs.{key}", bad[0],
                        f"planes must lie inside the domain: 0 < z <= domain.z_max = {d.z_max / MM:g} mm",
                    )
        laser_cross_rules(self)
        cam = self.outputs.camera
        if cam is not None and self.run.backend != "native":
            raise RuleViolation("outputs.camera", "(set)", f"the virtual camera records on the native backend only "
                                f"(run.backend = {self.run.backend!r})")
        if cam is not None:
            # the imaged diameters are reported at the planes inside the field (the exact
            # reference needs their crossings): a field without a plane has nothing to report
            z0, z1 = cam.band_limits()
            if not cam.field_planes(self.plane_positions):
                raise RuleViolation(
                    "outputs.camera.top", cam.top,
                    f"the field ({z0 / MM:.4g} to {z1 / MM:.4g} mm with its band) holds no plane of outputs.planes "
                    f"({', '.join(f'{z / MM:g}' for z in self.plane_positions)} mm)")
        return self
