"""Vehicles as data: one folder per vehicle under ``models/``, loaded by name.

Each folder holds ``scene.xml`` (MuJoCo options, includes the vehicle MJCF: geometry, mass,
inertia, CG, servo, thruster), ``hydro.toml`` (the hydrodynamics model and its coefficients,
each with ``value``, ``unit`` and ``source``) and ``README.md``.  ``Vehicle.load(name)``
builds the simulated vehicle; this module reads and validates the coefficient file into a
:class:`HydroModel` (what the force assembly, the linearisation reports and the surface /
propulsion / water-inertia modules read: M_A, displaced volume, hull profile, fins,
coefficients).

``hydro.toml`` layout (every physical entry an inline table ``{value, unit, source}``)::

    [model]  kind = "maneuvering" | "ellipsoid"
    [added_mass]   Xudot Yvdot Zwdot Kpdot Mqdot Nrdot Yrdot Nvdot Zqdot Mwdot  (FRD at the CB)
    [damping]      "Xu|u|" = ..., "Zuw" = ..., "Zw|w|" = ... : tau_C += value * factor * factor
    [hull]         profile = "myring" | "spheroid" (+ its dimensions), strips,
                   cross_flow_drag_coefficient
    [[fin]]        name, orientation, hinge (joint name or ""), x, y, z, lift_gain,
                   lift_slope, stall_angle, aspect_ratio, oswald_efficiency, drag_coefficient
    [propulsion]   propeller, motor and speed hold (auvsim.plant.propulsion.PROPULSION_KEYS):
                   diameter, kt_0, kt_1[, kt_2], kq_0, kq_1[, kq_2], wake_fraction,
                   thrust_deduction, rpm_min, rpm_max, motor_timeconst, x, torque_sign,
                   nominal_speed, speed_hold_bandwidth

A damping name is the wrench component (X Y Z K M N) followed by one or two velocity factors
(u v w p q r, or |u| ... |r|), all relative to the water, FRD.  An ``ellipsoid`` file needs
only ``[model]`` and ``[hull]``: MuJoCo's fluid model (the MJCF's fluid geoms) does the rest.
"""

from __future__ import annotations

import enum
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Mapping
from typing import Any, Literal, overload

import numpy as np

from auvsim.plant.hydrodynamics import VELOCITY_FACTORS, WRENCH_COMPONENTS
from auvsim.plant.propulsion import PropellerParams
from auvsim.paths import MODELS_DIR
from mpc.schema import ConfigError, Rule, check_choice, check_integer, check_keys, check_number, check_table, fail

__all__ = ["DEFAULT_VEHICLE", "HydroModelKind", "Coefficient", "FinSpec",
           "HullProfile", "HydroModel", "VehicleFileError", "vehicle_names", "vehicle_dir",
           "load_hydro_model", "ADDED_MASS_NAMES"]

#: The vehicle ``Vehicle()`` loads.
DEFAULT_VEHICLE = "auv"

#: Added-mass derivative names and their (row, column) in Fossen's M_A = -[derivatives], FRD.
ADDED_MASS_NAMES: dict[str, tuple[int, int]] = {
    "Xudot": (0, 0), "Yvdot": (1, 1), "Zwdot": (2, 2), "Kpdot": (3, 3), "Mqdot": (4, 4),
    "Nrdot": (5, 5), "Yrdot": (1, 5), "Nvdot": (5, 1), "Zqdot": (2, 4), "Mwdot": (4, 2),
    "Xwdot": (0, 2), "Zudot": (2, 0), "Xqdot": (0, 4), "Mudot": (4, 0), "Ypdot": (1, 3),
    "Kvdot": (3, 1),
}


class VehicleFileError(ConfigError):
    """A vehicle folder or coefficient file is missing or invalid; the message names the
    file and the key (``FILE: key: expected ..., got ...``, mpc.schema)."""


class HydroModelKind(str, enum.Enum):
    """Which hydrodynamics a vehicle uses (chosen in its ``hydro.toml``)."""

    MANEUVERING = "maneuvering"
    ELLIPSOID = "ellipsoid"


@dataclass(frozen=True)
class Coefficient:
    """One physical number of a coefficient file: name, value (SI), unit, source."""

    name: str
    value: float
    unit: str
    source: str


@dataclass(frozen=True)
class FinSpec:
    """A lifting surface (or a lumped pair on the hull axis) from ``[[fin]]``.

    x_m, y_m, z_m: centre of pressure, FRD at the CB (m); orientation: "horizontal" (lift
    along body z, a stern plane) or "vertical" (lift along y, a rudder); hinge: MuJoCo joint
    that turns it ("" for fixed); lift_gain_kg_per_m: 1/2 rho S C_L_alpha (kg/(m rad)), i.e.
    -Z_uu_delta; lift_slope_per_rad: C_L_alpha; stall_rad; aspect_ratio; oswald_efficiency;
    drag_coefficient: profile C_D0 on S (0 when inside the axial drag).
    """

    name: str
    orientation: str
    hinge: str
    x_m: float
    y_m: float
    z_m: float
    lift_gain_kg_per_m: float
    lift_slope_per_rad: float
    stall_rad: float
    aspect_ratio: float
    oswald_efficiency: float
    drag_coefficient: float

    @property
    def half_rho_S_kg_per_m(self) -> float:
        """1/2 rho S (kg/m) = lift_gain / C_L_alpha."""
        return self.lift_gain_kg_per_m / self.lift_slope_per_rad

    @property
    def induced_drag_factor(self) -> float:
        """k in C_Di = k C_L^2: 1 / (pi e AR)."""
        return 1.0 / (math.pi * self.oswald_efficiency * self.aspect_ratio)


@dataclass(frozen=True)
class HullProfile:
    """Hull radius along the body x axis: ``stations_x_m`` (n,) strip centres (m, FRD x, from
    the CB, nose first), ``radii_m`` (n,), ``widths_m`` (n,) strip lengths (m)."""

    stations_x_m: np.ndarray
    radii_m: np.ndarray
    widths_m: np.ndarray

    @property
    def volume_m3(self) -> float:
        """Volume of revolution of the profile, sum of pi R^2 dx (m^3)."""
        return float(np.sum(math.pi * self.radii_m ** 2 * self.widths_m))

    @property
    def length_m(self) -> float:
        return float(np.sum(self.widths_m))

    @property
    def max_radius_m(self) -> float:
        return float(np.max(self.radii_m))


@dataclass(frozen=True)
class HydroModel:
    """A vehicle's hydrodynamics as read from its ``hydro.toml`` (FRD at the CB, SI).

    kind; added_mass_frd: Fossen's M_A (6, 6) (maneuvering; None for ellipsoid, where MuJoCo's
    virtual masses define it, see ``Vehicle.added_mass_frd``); damping: {name: Coefficient};
    damping_terms: ((component, factor i, factor j, value), ...) for the kernel; hull: profile;
    cross_flow_drag_coefficient: sectional C_Dc of the hull strips (0: off); fins; source:
    the file; coefficients: every Coefficient of the file by its dotted key.
    """

    kind: HydroModelKind
    added_mass_frd: np.ndarray | None
    damping: dict[str, Coefficient]
    damping_terms: tuple[tuple[int, int, int, float], ...]
    hull: HullProfile
    cross_flow_drag_coefficient: float
    fins: tuple[FinSpec, ...]
    source: Path
    coefficients: dict[str, Coefficient]
    #: ``[propulsion]``: propeller, motor and speed-hold settings (auvsim.plant.propulsion); None if
    #: the file has no such table (the vehicle then flies its thrust force directly).
    propulsion: PropellerParams | None = None

    def cross_flow_strips(self, density_kg_m3: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Hull strips for the kernel: x (m) and 1/2 rho C_Dc 2 R dx (kg/m^2) of each."""
        c = 0.5 * density_kg_m3 * self.cross_flow_drag_coefficient * 2.0 * self.hull.radii_m * self.hull.widths_m
        if self.cross_flow_drag_coefficient == 0.0:
            return (), ()
        return tuple(float(x) for x in self.hull.stations_x_m), tuple(float(v) for v in c)


def vehicle_names() -> tuple[str, ...]:
    """Names of the shipped vehicles (folders of ``models/`` with a ``hydro.toml``)."""
    return tuple(sorted(p.parent.name for p in MODELS_DIR.glob("*/hydro.toml")))


def vehicle_dir(name: str) -> Path:
    """The folder of vehicle ``name``; ``VehicleFileError`` naming the known ones if absent."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", name or ""):
        raise VehicleFileError(f"vehicle name must be a folder name under {MODELS_DIR}, got {name!r}")
    d = MODELS_DIR / name
    if not (d / "hydro.toml").is_file() or not (d / "scene.xml").is_file():
        raise VehicleFileError(f"unknown vehicle {name!r}: no {d}/scene.xml + hydro.toml "
                               f"(shipped: {', '.join(vehicle_names())})")
    return d


# --------------------------------------------------------------------------- parsing
@overload
def _coef(tab: Mapping[str, Any], key: str, src: Path, prefix: str, unit: str | None = None,
          required: bool = True, *, default: float) -> Coefficient: ...
@overload
def _coef(tab: Mapping[str, Any], key: str, src: Path, prefix: str, unit: str | None = None,
          required: Literal[True] = True, default: None = None) -> Coefficient: ...
@overload
def _coef(tab: Mapping[str, Any], key: str, src: Path, prefix: str, unit: str | None = None,
          required: bool = True, default: None = None) -> Coefficient | None: ...
def _coef(tab: Mapping[str, Any], key: str, src: Path, prefix: str, unit: str | None = None,
          required: bool = True, default: float | None = None) -> Coefficient | None:
    """One ``{value, unit, source}`` entry; None only for an absent optional key without a default."""
    full = f"{prefix}.{key}" if prefix else key
    if key not in tab:
        if required:
            raise fail(VehicleFileError, str(src), full, "expected a value, got none (the key is required)")
        if default is None:
            return None
        return Coefficient(full, float(default), unit or "", "default")
    ent = tab[key]
    if not isinstance(ent, dict) or set(ent) - {"value", "unit", "source"} or "value" not in ent:
        raise fail(VehicleFileError, str(src), full, "expected an inline table {value = ..., unit = \"...\", "
                                                     f"source = \"...\"}}, got {ent!r}")
    for k in ("unit", "source"):
        if not isinstance(ent.get(k), str) or not ent[k].strip():
            raise fail(VehicleFileError, str(src), f"{full}.{k}", f"expected a non-empty string, got {ent.get(k)!r}")
    val = check_number(ent["value"], f"{full}.value", str(src), error=VehicleFileError)
    if unit is not None and ent["unit"] != unit:
        raise fail(VehicleFileError, str(src), f"{full}.unit", f"expected {unit!r}, got {ent['unit']!r}")
    return Coefficient(full, val, ent["unit"], ent["source"])


_TERM = re.compile(r"^([XYZKMN])((?:\|?[uvwpqr]\|?){1,2})$")


def _parse_term(name: str, src: Path) -> tuple[int, int, int]:
    m = _TERM.match(name)
    facs = re.findall(r"\|[uvwpqr]\||[uvwpqr]", m.group(2)) if m else []
    if not m or "".join(facs) != m.group(2) or not 1 <= len(facs) <= 2:
        raise fail(VehicleFileError, str(src), f"damping.{name}", "expected a name: a component X/Y/Z/K/M/N "
                   f"followed by one or two factors u v w p q r or |u| ... |r|, got {name!r}")
    idx = [VELOCITY_FACTORS.index(f) for f in facs]
    if len(idx) == 1:
        idx.append(0)
    return WRENCH_COMPONENTS.index(m.group(1)), idx[0], idx[1]


def _myring(tab: Mapping[str, Any], src: Path, n_strips: int, coefs: dict[str, Coefficient]) -> HullProfile:
    """Myring (1976) profile as Prestero (2001) ch. 2 writes it; x of the nose tip given."""
    keys = ("nose_length", "nose_offset", "midbody_length", "tail_length", "tail_offset",
            "nose_exponent", "tail_angle", "diameter", "nose_x")
    units = ("m", "m", "m", "m", "m", "1", "rad", "m", "m")
    v = {}
    for k, u in zip(keys, units, strict=False):
        c = _coef(tab, k, src, "hull", u)
        coefs[c.name] = c
        v[k] = c.value
    a, a_off, b, c_, c_off = (v[k] for k in keys[:5])
    n, th, d, x_nose = v["nose_exponent"], v["tail_angle"], v["diameter"], v["nose_x"]
    l_f = a + b - a_off
    length = l_f + c_ - c_off
    edges = np.linspace(0.0, length, n_strips + 1)
    xi = 0.5 * (edges[1:] + edges[:-1])  # distance aft of the nose tip
    r = np.empty_like(xi)
    for i, s in enumerate(xi):
        if s < a - a_off:
            r[i] = 0.5 * d * max(0.0, 1.0 - ((s + a_off - a) / a) ** 2) ** (1.0 / n)
        elif s <= l_f:
            r[i] = 0.5 * d
        else:
            e = s - l_f
            r[i] = (0.5 * d - (3.0 * d / (2.0 * c_ ** 2) - math.tan(th) / c_) * e ** 2
                    + (d / c_ ** 3 - math.tan(th) / c_ ** 2) * e ** 3)
    return HullProfile(stations_x_m=x_nose - xi, radii_m=r, widths_m=np.diff(edges))


def _spheroid(tab: Mapping[str, Any], src: Path, n_strips: int, coefs: dict[str, Coefficient]) -> HullProfile:
    vals = {}
    for k in ("length", "diameter", "centre_x"):
        c = _coef(tab, k, src, "hull", "m")
        coefs[c.name] = c
        vals[k] = c.value
    a, b, x0 = 0.5 * vals["length"], 0.5 * vals["diameter"], vals["centre_x"]
    # strips of equal width; each radius chosen so the strip holds the spheroid's exact
    # volume (profile volume = 4/3 pi a b^2 for any strip count)
    edges = np.linspace(-a, a, n_strips + 1)
    vol = math.pi * b * b * (edges[1:] - edges[:-1] - (edges[1:] ** 3 - edges[:-1] ** 3) / (3.0 * a * a))
    w = np.diff(edges)
    r = np.sqrt(vol / (math.pi * w))
    xc = 0.5 * (edges[1:] + edges[:-1])
    return HullProfile(stations_x_m=x0 + xc[::-1], radii_m=r[::-1], widths_m=w[::-1])


def _apply_overrides(data: dict, overrides: dict[str, float], src: Path) -> None:
    """Replace values by dotted key: ``table.key`` or ``fin.<name>.key``; the entry must exist."""
    for key, val in overrides.items():
        parts = key.split(".")
        ent = None
        if len(parts) == 3 and parts[0] == "fin":
            fin = next((f for f in data.get("fin") or [] if f.get("name") == parts[1]), None)
            ent = None if fin is None else fin.get(parts[2])
        elif len(parts) == 2 and isinstance(data.get(parts[0]), dict):
            ent = data[parts[0]].get(parts[1])
        if not isinstance(ent, dict) or "value" not in ent:
            raise fail(VehicleFileError, str(src), key, "expected a value of the file to override "
                       "(VehicleVariant.coefficients: 'table.key' or 'fin.<name>.key'), got none there")
        ent["source"] = f"VehicleVariant override (file: {ent['value']!r}, {ent.get('source', '')})"
        ent["value"] = float(val)


def _read_toml(src: Path) -> dict:
    where = str(src)
    try:
        return tomllib.loads(src.read_text())
    except FileNotFoundError as exc:
        raise fail(VehicleFileError, where, "", "file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise fail(VehicleFileError, where, "", f"not valid TOML ({exc})") from exc


def _hull(data: Mapping[str, Any], src: Path, kind: HydroModelKind,
          coefs: dict[str, Coefficient]) -> tuple[HullProfile, Coefficient]:
    """The ``[hull]`` table: its profile (Myring or spheroid, in ``strips`` sections) and the
    cross-flow drag coefficient C_Dc (required for a manoeuvring model, >= 0)."""
    where = str(src)
    hull_tab = check_table(data.get("hull"), "hull", where, VehicleFileError)
    n_strips = check_integer(hull_tab.get("strips", 60), "hull.strips", where, 4, 400, VehicleFileError)
    profile = check_choice(hull_tab.get("profile"), ("myring", "spheroid"), "hull.profile", where, VehicleFileError)
    hull = (_myring if profile == "myring" else _spheroid)(hull_tab, src, n_strips, coefs)
    cdc = _coef(hull_tab, "cross_flow_drag_coefficient", src, "hull", "1",
                required=kind is HydroModelKind.MANEUVERING, default=0.0)
    if cdc.source != "default":
        coefs[cdc.name] = cdc
    check_number(cdc.value, "hull.cross_flow_drag_coefficient.value", where, Rule(0.0), VehicleFileError)
    return hull, cdc


def _added_mass(data: Mapping[str, Any], src: Path, coefs: dict[str, Coefficient]) -> np.ndarray:
    """Fossen's M_A (6, 6), FRD at o, from the ``[added_mass]`` derivatives (each entry minus its
    derivative, e.g. M_A[2, 2] = -Z_wdot; the diagonal required): symmetric, positive definite."""
    where = str(src)
    am = check_table(data.get("added_mass"), "added_mass", where, VehicleFileError)
    check_keys(am, tuple(ADDED_MASS_NAMES), where, "added_mass", VehicleFileError, what="added-mass derivative")
    M_A = np.zeros((6, 6))
    for k, (i, j) in ADDED_MASS_NAMES.items():
        c = _coef(am, k, src, "added_mass", required=i == j)
        if c is not None:
            coefs[c.name] = c
            M_A[i, j] = -c.value
    if not np.allclose(M_A, M_A.T, rtol=0, atol=1e-12):
        raise fail(VehicleFileError, where, "added_mass", "expected a symmetric M_A (e.g. Zqdot = Mwdot, "
                   "Yrdot = Nvdot: an ideal fluid's added mass is), got an asymmetric one")
    if np.min(np.linalg.eigvalsh(M_A)) <= 0.0:
        raise fail(VehicleFileError, where, "added_mass", "expected a positive definite M_A, got one that is not")
    return M_A


def _damping(data: Mapping[str, Any], src: Path, coefs: dict[str, Coefficient],
             ) -> tuple[dict[str, Coefficient], list[tuple[int, int, int, float]]]:
    """The ``[damping]`` derivatives by name, and as terms (component, factor i, factor j,
    coefficient) of the wrench (auvsim.plant.hydrodynamics.ManeuveringParams)."""
    damping: dict[str, Coefficient] = {}
    terms: list[tuple[int, int, int, float]] = []
    for k, ent in (data.get("damping") or {}).items():
        comp, i, j = _parse_term(k, src)
        c = _coef({k: ent}, k, src, "damping")
        coefs[c.name] = c
        damping[k] = c
        terms.append((comp, i, j, c.value))
    return damping, terms


#: Every fin's coefficients and their units.
_FIN_KEYS: tuple[tuple[str, str], ...] = (
    ("x", "m"), ("y", "m"), ("z", "m"), ("lift_gain", "kg/(m rad)"), ("lift_slope", "1/rad"),
    ("stall_angle", "rad"), ("aspect_ratio", "1"), ("oswald_efficiency", "1"), ("drag_coefficient", "1"))
#: The fin coefficients that must be positive (True: > 0; False: >= 0).
_FIN_POSITIVE: tuple[tuple[str, bool], ...] = (
    ("lift_slope", True), ("stall_angle", True), ("aspect_ratio", True), ("oswald_efficiency", True),
    ("lift_gain", False), ("drag_coefficient", False))


def _fin(ft: Mapping[str, Any], n: int, src: Path, coefs: dict[str, Coefficient]) -> FinSpec:
    """The ``n``-th ``[[fin]]`` table: name, orientation, hinge and coefficients."""
    where, pre = str(src), f"fin[{n}]"
    name = ft.get("name")
    if not isinstance(name, str) or not name:
        raise fail(VehicleFileError, where, f"{pre}.name", f"expected a non-empty string, got {name!r}")
    orient = check_choice(ft.get("orientation"), ("horizontal", "vertical"), f"{pre}.orientation", where,
                          VehicleFileError)
    hinge = ft.get("hinge", "")
    if not isinstance(hinge, str):
        raise fail(VehicleFileError, where, f"{pre}.hinge", f"expected a joint name or \"\", got {hinge!r}")
    vals = {}
    for key, unit in _FIN_KEYS:
        c = _coef(ft, key, src, pre, unit)
        coefs[c.name] = c
        vals[key] = c.value
    for key, lo_open in _FIN_POSITIVE:
        check_number(vals[key], f"{pre}.{key}.value", where, Rule(0.0, lo_open=lo_open), VehicleFileError)
    return FinSpec(name=name, orientation=orient, hinge=hinge, x_m=vals["x"], y_m=vals["y"],
                   z_m=vals["z"], lift_gain_kg_per_m=vals["lift_gain"],
                   lift_slope_per_rad=vals["lift_slope"], stall_rad=vals["stall_angle"],
                   aspect_ratio=vals["aspect_ratio"],
                   oswald_efficiency=vals["oswald_efficiency"],
                   drag_coefficient=vals["drag_coefficient"])


def _fins(data: Mapping[str, Any], src: Path, coefs: dict[str, Coefficient]) -> list[FinSpec]:
    fin_list = data.get("fin") or []
    if not isinstance(fin_list, list):
        raise fail(VehicleFileError, str(src), "fin", f"expected an array of tables [[fin]], got {fin_list!r}")
    return [_fin(ft, n, src, coefs) for n, ft in enumerate(fin_list)]


def _no_maneuvering_tables(data: Mapping[str, Any], src: Path) -> None:
    """An 'ellipsoid' vehicle has no [added_mass], [damping] or [[fin]]."""
    if any(k in data for k in ("added_mass", "damping", "fin")):
        extra = next(k for k in ("added_mass", "damping", "fin") if k in data)
        raise fail(VehicleFileError, str(src), extra, "expected no such table for an 'ellipsoid' vehicle (its "
                   "hydrodynamics come from the MJCF's fluid geoms; [added_mass], [damping] and [[fin]] are for "
                   "'maneuvering'), got one")


def _propulsion(data: Mapping[str, Any], src: Path) -> PropellerParams | None:
    if "propulsion" not in data:
        return None
    try:
        return PropellerParams.from_table(data["propulsion"], str(src))
    except ValueError as exc:
        raise VehicleFileError(str(exc)) from None


def load_hydro_model(path: Path | str, overrides: dict[str, float] | None = None) -> HydroModel:
    """Read and validate a vehicle's ``hydro.toml``, with ``overrides`` ({dotted key: value},
    e.g. ``{"damping.Zuw": -20.0, "fin.stern_plane.x": -0.6}``) applied first; errors name the
    file and the key."""
    src = Path(path)
    where = str(src)
    data = _read_toml(src)
    if overrides:
        _apply_overrides(data, overrides, src)
    check_keys(data, ("model", "added_mass", "damping", "hull", "fin", "propulsion"), where, "",
               VehicleFileError, what="table")
    model = check_table(data.get("model"), "model", where, VehicleFileError)
    kind = HydroModelKind(check_choice(model.get("kind"), [k.value for k in HydroModelKind], "model.kind", where,
                                       VehicleFileError))
    coefs: dict[str, Coefficient] = {}
    hull, cdc = _hull(data, src, kind, coefs)
    M_A = None
    damping: dict[str, Coefficient] = {}
    terms: list[tuple[int, int, int, float]] = []
    fins: list[FinSpec] = []
    if kind is HydroModelKind.MANEUVERING:
        M_A = _added_mass(data, src, coefs)
        damping, terms = _damping(data, src, coefs)
        fins = _fins(data, src, coefs)
    else:
        _no_maneuvering_tables(data, src)
    return HydroModel(kind=kind, added_mass_frd=M_A, damping=damping, damping_terms=tuple(terms),
                      hull=hull, cross_flow_drag_coefficient=cdc.value, fins=tuple(fins), source=src,
                      coefficients=coefs, propulsion=_propulsion(data, src))
