"""Vehicle files (config/vehicles/*.yaml): loading, validation, and the parameter records.

Every physical number a candidate unmodelled effect can change lives here, so the gap diagnosis
and `lancelet trial --inject` change a copy of these records and nothing else.
Units are SI; body frame FLU with the origin at the centre of buoyancy (DESIGN.md section 2).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.model import terms


class VehicleFileError(InputError):
    """A vehicle file that is missing a key or holds a bad value; the message names both."""


@dataclass(frozen=True)
class Fluid:
    density: float                   # kg/m^3
    gravity: float                   # m/s^2
    kinematic_viscosity: float       # m^2/s


@dataclass(frozen=True)
class Hull:
    """Myring profile (DESIGN.md appendix A); x_cb is the CB's distance aft of the nose tip."""
    a: float
    a_offset: float
    b: float
    c: float
    c_offset: float
    n: float
    theta: float
    d: float
    x_cb: float
    strips: int

    @property
    def length(self) -> float:
        """Overall length of the trimmed profile, m."""
        return self.a + self.b + self.c - self.a_offset - self.c_offset


@dataclass(frozen=True)
class Lumped:
    """A vehicle without a hull (Fossen's ROV form), values as derivatives (<= 0, SI).

    tau = -M_A nu_r_dot - C_A(nu_r) nu_r - D_L nu_r - D_Q |nu_r| nu_r with M_A, D_L and D_Q the
    diagonal matrices of minus these values (lancelet_ros.model.lumped).
    """
    volume: float                    # m^3 displaced: B = rho g volume unless mass.buoyancy
    height: float                    # m, vertical extent: the submerged fraction at the surface
    added_mass: np.ndarray           # (6,) X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot
    linear_damping: np.ndarray       # (6,) X_u, Y_v, Z_w, K_p, M_q, N_r
    quadratic_damping: np.ndarray    # (6,) X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr


@dataclass(frozen=True)
class Mass:
    m: float                         # kg
    r_G: np.ndarray                  # (3,) CG from CB, body, m
    inertia: np.ndarray              # (3, 3) about the CB, kg m^2
    buoyancy: float | None           # N; None: rho * displaced volume * g
    buoyancy_offset: float = 0.0     # N, added to B - W (`--inject buoyancy_offset=N`)


@dataclass(frozen=True)
class Hydro:
    elongation_correction: str       # 'pabst' | 'lamb' | 'none'
    C_ss: float | None               # skin friction; None: ITTC-57 at the trim speed
    C_dc: float                      # crossflow drag coefficient of a section
    C_ydbeta_per_deg_per_ld: float   # body lift slope per degree per (l/d), Hoerner
    x_cp: float | None               # body-lift centre of pressure, body x, m
    K_pp: float                      # roll damping, N m s^2
    drag_scale: float = 1.0
    added_mass_scale: float = 1.0
    trim_speed: float = 1.0          # m/s: ITTC-57 C_ss and the derivative table's U


@dataclass(frozen=True)
class Appendage:
    """A lifting surface (fin): its centre of pressure, span axis and lift normal, body frame."""
    name: str
    type: str                        # 'fin'
    position: np.ndarray             # (3,) m
    span_axis: np.ndarray            # (3,) unit, root to tip
    normal: np.ndarray               # (3,) unit, the direction a positive angle of attack pushes
    area: float                      # m^2, planform
    span: float                      # m
    effective_aspect_ratio: float    # 2 b^2 / S unless given (fin against a hull)
    C_D0: float                      # zero-lift drag on the planform area
    C_D90: float                     # flat-plate normal-force coefficient at 90 degrees
    actuator: str | None             # deflection input that turns it about span_axis, or None
    deflection_sign: float           # +1 or -1: how the input maps to a rotation about span_axis
    max_deflection: float            # rad
    volume: float = 0.0              # m^3 displaced (adds to the buoyancy when it is not given)


@dataclass(frozen=True)
class Thruster:
    """A jet drive or propeller: where it pushes, which way, and its measured-style curve."""
    name: str
    type: str                        # 'jet' | 'propeller'
    position: np.ndarray             # (3,) nozzle outlet or propeller hub, body, m
    direction: np.ndarray            # (3,) unit thrust direction for positive duty
    curve_forward: np.ndarray        # (k, 2) duty fraction -> static thrust, N
    curve_reverse: np.ndarray        # (k, 2) |duty| -> |thrust| for negative duty, N
    deadband: float                  # duty fraction
    time_constant: float             # s, first-order motor + pump lag
    gain: float                      # thrust multiplier (1 - thrust_loss)
    nominal_voltage: float           # V; thrust scales with (V / V_nom)^2
    nozzle_area: float               # m^2, outlet area for the momentum inflow correction
    reaction_torque: float           # N m of torque about `direction` per N of thrust
    # propellers only: the axial inflow (m/s) at which the propeller at full duty makes no
    # thrust (K_T(J) linear, zero at J0); None for jets, which follow the momentum law
    zero_thrust_speed: float | None = None

    @property
    def max_thrust(self) -> float:
        return float(self.curve_forward[-1, 1])


@dataclass(frozen=True)
class Environment:
    current: np.ndarray              # (3,) m/s, ENU
    supply_voltage: float            # V
    atmospheric_pressure: float      # Pa
    magnetic_field: np.ndarray       # (3,) T, ENU


@dataclass(frozen=True)
class VehicleParams:
    name: str
    fluid: Fluid
    hull: Hull | None                # None for a lumped vehicle
    mass: Mass
    hydro: Hydro
    appendages: tuple[Appendage, ...]
    thrusters: tuple[Thruster, ...]
    environment: Environment
    sensors: dict[str, Any] = field(default_factory=dict)   # validated by lancelet_ros.sensors
    source: str = '<dict>'
    lumped: Lumped | None = None     # a vehicle without a hull (then hull is None)
    # `coefficients:` overrides {term name (lancelet_ros.model.terms): value, SI}
    coefficients: dict[str, float] = field(default_factory=dict)

    @property
    def extent(self) -> tuple[float, float, float]:
        """(nose x, tail x, radius), m: the body x of the ends of the hull's axis and its
        largest radius; a lumped vehicle, (0, 0, height / 2): its top is h/2 above the CB."""
        if self.hull is None:
            return 0.0, 0.0, 0.5 * self.lumped.height
        h = self.hull
        return h.x_cb, h.x_cb - h.length, h.d / 2.0

    @property
    def kind(self) -> str:
        """'hull' (Myring hull, geometry-derived hydrodynamics) or 'lumped' (no hull)."""
        return 'hull' if self.lumped is None else 'lumped'

    @property
    def actuators(self) -> list[str]:
        """Command inputs in order: each thruster's duty, then each fin deflection input."""
        fins = []
        for a in self.appendages:
            if a.actuator and a.actuator not in fins:
                fins.append(a.actuator)
        return [t.name for t in self.thrusters] + fins

    def replace(self, **changes) -> VehicleParams:
        return dataclasses.replace(self, **changes)


# ---- loading --------------------------------------------------------------------------------

class _Section:
    """A mapping read from the file, which knows its dotted key path for error messages."""

    def __init__(self, data: Any, path: str, source: str):
        if not isinstance(data, dict):
            raise VehicleFileError(f'{source}: `{path}` must be a mapping, got {data!r}')
        self.data, self.path, self.source = data, path, source

    def key(self, name: str) -> str:
        return f'{self.path}.{name}' if self.path else name

    def fail(self, name: str, why: str) -> VehicleFileError:
        return VehicleFileError(f'{self.source}: `{self.key(name)}` {why}')

    def raw(self, name: str, default: Any = ...) -> Any:
        if name not in self.data or self.data[name] is None and default is not ...:
            if default is ...:
                raise self.fail(name, 'is missing')
            return default
        return self.data[name]

    def section(self, name: str, default: Any = ...) -> _Section:
        return _Section(self.raw(name, default), self.key(name), self.source)

    def number(self, name: str, default: Any = ..., *, lo: float = -math.inf,
               hi: float = math.inf, lo_open: bool = False, optional: bool = False) -> Any:
        if optional and self.data.get(name) is None:
            return None
        v = self.raw(name, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(name, f'must be a number in SI units, got {v!r}')
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(name, f'must be finite, got {v!r}')
        if v < lo or (lo_open and v == lo) or v > hi:
            lo_b = '(' if lo_open else '['
            raise self.fail(name, f'must be in {lo_b}{lo}, {hi}], got {v!r}')
        return v

    def vector(self, name: str, size: int = 3, default: Any = ..., *, unit: bool = False
               ) -> np.ndarray:
        v = self.raw(name, default)
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(name, f'must be a list of {size} numbers, got {v!r}') from None
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise self.fail(name, f'must be a list of {size} finite numbers, got {v!r}')
        if unit:
            norm = float(np.linalg.norm(arr))
            if abs(norm - 1.0) > 1e-6:
                raise self.fail(name, f'must be a unit vector, got {v!r} (norm {norm:.6g})')
        return arr

    def text(self, name: str, default: Any = ..., choices: tuple[str, ...] | None = None):
        v = self.raw(name, default)
        if v is not None and not isinstance(v, str):
            raise self.fail(name, f'must be a string, got {v!r}')
        if choices is not None and v not in choices:
            raise self.fail(name, f'must be one of {", ".join(choices)}, got {v!r}')
        return v


def _curve(sec: _Section, name: str) -> np.ndarray:
    v = sec.raw(name)
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise sec.fail(name, f'must be a list of [duty, thrust_N] pairs, got {v!r}') from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2 or not np.all(np.isfinite(arr)):
        raise sec.fail(name, 'must be a list of at least two [duty, thrust_N] pairs')
    # a handful of points, checked as Python floats (numpy's per-call cost is most of a
    # vehicle's loading, which identification repeats per parameter set)
    duty, thrust = arr[:, 0].tolist(), arr[:, 1].tolist()
    if duty[0] < 0 or duty[-1] > 1 or any(b <= a for a, b in pairwise(duty)):
        raise sec.fail(name, 'duty values must rise strictly within [0, 1]')
    if thrust[0] < 0 or any(b < a for a, b in pairwise(thrust)):
        raise sec.fail(name, 'thrust must be non-negative and never fall as duty rises')
    return arr


def _thruster(sec: _Section, defaults: dict) -> Thruster:
    merged = _Section({**defaults, **sec.data}, sec.path, sec.source)
    curve = merged.section('curve')
    t = Thruster(
        name=merged.text('name'),
        type=merged.text('type', 'jet', choices=('jet', 'propeller')),
        position=merged.vector('position'),
        direction=merged.vector('direction', unit=True),
        curve_forward=_curve(curve, 'forward'),
        curve_reverse=_curve(curve, 'reverse'),
        deadband=merged.number('deadband', 0.0, lo=0.0, hi=0.95),
        time_constant=merged.number('time_constant', lo=0.0, hi=10.0),
        gain=merged.number('gain', 1.0, lo=0.0, hi=2.0),
        nominal_voltage=merged.number('nominal_voltage', lo=0.0, lo_open=True),
        nozzle_area=merged.number('nozzle_area', lo=0.0, lo_open=True),
        reaction_torque=merged.number('reaction_torque', 0.0),
        zero_thrust_speed=merged.number('zero_thrust_speed', lo=0.0, lo_open=True,
                                        optional=True),
    )
    if t.type == 'propeller' and t.zero_thrust_speed is None:
        raise merged.fail('zero_thrust_speed', 'is missing: a propeller needs the inflow speed '
                          '(m/s) at which it makes no thrust at full duty')
    if t.type == 'jet' and t.zero_thrust_speed is not None:
        raise merged.fail('zero_thrust_speed', 'is for propellers only (a jet follows the '
                          'momentum law through nozzle_area)')
    return t


def _appendage(sec: _Section) -> Appendage:
    area = sec.number('area', lo=0.0, lo_open=True)
    span = sec.number('span', lo=0.0, lo_open=True)
    span_axis = sec.vector('span_axis', unit=True)
    normal = sec.vector('normal', unit=True)
    if abs(float(span_axis @ normal)) > 1e-6:
        raise sec.fail('normal', 'must be perpendicular to span_axis')
    return Appendage(
        name=sec.text('name'),
        type=sec.text('type', 'fin', choices=('fin',)),
        position=sec.vector('position'),
        span_axis=span_axis,
        normal=normal,
        area=area,
        span=span,
        effective_aspect_ratio=sec.number('effective_aspect_ratio', 2.0 * span**2 / area,
                                          lo=0.0, lo_open=True),
        C_D0=sec.number('C_D0', 0.01, lo=0.0),
        C_D90=sec.number('C_D90', 1.2, lo=0.0),
        actuator=sec.text('actuator', None),
        deflection_sign=sec.number('deflection_sign', 1.0, lo=-1.0, hi=1.0),
        max_deflection=sec.number('max_deflection', 0.0, lo=0.0, hi=math.pi / 2),
        volume=sec.number('volume', 0.0, lo=0.0),
    )


def _inertia(sec: _Section, name: str) -> np.ndarray:
    v = sec.raw(name)
    arr = np.asarray(v, dtype=float) if isinstance(v, (list, tuple)) else None
    if arr is not None and arr.shape == (3,):
        arr = np.diag(arr)
    if arr is None or arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise sec.fail(name, f'must be [Ixx, Iyy, Izz] or a 3x3 matrix in kg m^2, got {v!r}')
    if not np.allclose(arr, arr.T) or np.any(np.linalg.eigvalsh(arr) <= 0):
        raise sec.fail(name, 'must be symmetric positive definite')
    return arr


def _hull(hu: _Section) -> Hull:
    hull = Hull(a=hu.number('a', lo=0.0, lo_open=True),
                a_offset=hu.number('a_offset', 0.0, lo=0.0),
                b=hu.number('b', lo=0.0),
                c=hu.number('c', lo=0.0, lo_open=True),
                c_offset=hu.number('c_offset', 0.0, lo=0.0),
                n=hu.number('n', lo=0.0, lo_open=True),
                theta=hu.number('theta', lo=0.0, hi=math.pi / 2),
                d=hu.number('d', lo=0.0, lo_open=True),
                x_cb=hu.number('x_cb'),
                strips=int(hu.number('strips', 40, lo=4, hi=10000)))
    if hull.a_offset >= hull.a or hull.c_offset >= hull.c:
        raise hu.fail('a_offset', 'and c_offset must be shorter than a and c')
    if not 0.0 < hull.x_cb < hull.length:
        raise hu.fail('x_cb', f'must lie on the hull (0, {hull.length:.4g}) m, got {hull.x_cb}')
    return hull


def _known_keys(sec: _Section, known: tuple[str, ...], why: str = '') -> None:
    for k in sec.data:
        if k not in known:
            raise sec.fail(str(k), f'is not a key of `{sec.path}` (known: {", ".join(known)})'
                           + why)


LUMPED_KEYS = ('volume', 'height', 'added_mass', 'linear_damping', 'quadratic_damping')


def _lumped(sec: _Section) -> Lumped:
    _known_keys(sec, LUMPED_KEYS)
    names = {'added_mass': terms.DIAGONAL_ADDED_MASS,
             'linear_damping': [n for n, *_ in terms.DAMPING[terms.LINEAR_DIAGONAL]],
             'quadratic_damping': [n for n, *_ in terms.DAMPING[terms.QUADRATIC_DIAGONAL]]}
    vec = {}
    for key, term_names in names.items():
        v = sec.vector(key, 6)
        for k, (x, term) in enumerate(zip(v, term_names)):
            if x > 0.0:
                what = ('M_A would be negative: the water would pull the vehicle along'
                        if key == 'added_mass' else 'positive damping adds energy')
                raise sec.fail(key, f'[{k}] ({term}) must be <= 0 in derivative notation '
                                    f'({what}), got {x!r}')
        vec[key] = v
    return Lumped(volume=sec.number('volume', lo=0.0, lo_open=True),
                  height=sec.number('height', lo=0.0, lo_open=True), **vec)


def _coefficients(sec: _Section) -> dict[str, float]:
    """`coefficients:` {term: value}; names from lancelet_ros.model.terms, SI, signs as the
    derivative table prints them."""
    out = {}
    for name in sec.data:
        if name not in terms.NAMES:
            raise sec.fail(str(name), 'is not a coefficient name; known (as `lancelet model '
                           f'coefficients` prints them): {", ".join(terms.NAMES)}')
        v = sec.number(name)
        if v > 0.0 and name in terms.DISSIPATIVE:
            raise sec.fail(name, f'must be <= 0 (a positive damping derivative adds energy), '
                           f'got {v!r}')
        if v > 0.0 and name in terms.DIAGONAL_ADDED_MASS:
            raise sec.fail(name, f'must be <= 0 (added mass is -{name} >= 0), got {v!r}')
        out[name] = v
    for a, b in terms.ADDED_MASS_PAIRS:
        if a in out and b in out and out[a] != out[b]:
            raise sec.fail(b, f'= {out[b]!r} and `{sec.key(a)}` = {out[a]!r} are the same '
                           'entry of the symmetric M_A: give one, or both equal')
    return out


def _hydro(hy: _Section, lumped: bool) -> Hydro:
    if lumped:
        _known_keys(hy, ('scales', 'trim_speed'), ' (a lumped vehicle gives its added mass '
                    'and damping in `lumped` and `coefficients`)')
    am, ax, cf, bl, ro = (hy.section(k, {}) for k in
                          ('added_mass', 'axial', 'crossflow', 'body_lift', 'roll'))
    sc = hy.section('scales', {})
    return Hydro(
        elongation_correction=am.text('elongation_correction', 'pabst',
                                      choices=('pabst', 'lamb', 'none')),
        C_ss=ax.number('C_ss', lo=0.0, optional=True),
        C_dc=cf.number('C_dc', 1.1, lo=0.0),
        C_ydbeta_per_deg_per_ld=bl.number('C_ydbeta_per_deg_per_ld', 0.003, lo=0.0),
        x_cp=bl.number('x_cp', optional=True),
        K_pp=ro.number('K_pp', 0.0, hi=0.0),
        drag_scale=sc.number('drag', 1.0, lo=0.0),
        added_mass_scale=sc.number('added_mass', 1.0, lo=0.0),
        trim_speed=hy.number('trim_speed', 1.0, lo=0.0, lo_open=True),
    )


def vehicle_from_dict(doc: dict, source: str = '<dict>',
                      like: tuple[dict, VehicleParams] | None = None) -> VehicleParams:
    """Validate a parsed vehicle file; every error names the key and `source`.

    A vehicle has either a `hull:` (geometry-derived hydrodynamics) or a `lumped:` section
    (no hull: docs/model.md, "Vehicles without a hull"); `coefficients:` overrides terms of
    either by name.

    like: (another document, its VehicleParams from here): a section of `doc` (a thruster
    unit) that is the very object that document has is not read again, its part of those
    params stands (ident.parameters.ValueSetter's documents share every section none of
    their values is in; an identification loads one per parameter set).
    """
    old_doc, old = like if like is not None else ({}, None)

    def kept(key: str) -> bool:
        return old is not None and doc.get(key) is not None and doc.get(key) is old_doc.get(key)

    top = _Section(doc, '', source)
    has_hull, has_lumped = doc.get('hull') is not None, doc.get('lumped') is not None
    if has_hull and has_lumped:
        raise top.fail('lumped', 'and `hull` exclude each other: a vehicle has a Myring hull or '
                       'lumped hydrodynamics, not both')
    if not has_hull and not has_lumped:
        raise top.fail('hull', 'is missing (a vehicle without a hull gives `lumped` instead)')
    if old is not None and (old.lumped is not None) != has_lumped:
        old_doc, old = {}, None           # another kind of vehicle: nothing carries over
    if kept('fluid'):
        fluid = old.fluid
    else:
        fl = top.section('fluid')
        fluid = Fluid(density=fl.number('density', lo=1.0, hi=2000.0),
                      gravity=fl.number('gravity', 9.81, lo=0.0, lo_open=True),
                      kinematic_viscosity=fl.number('kinematic_viscosity', 1.0e-6, lo=0.0,
                                                    lo_open=True))
    hull = lumped = None
    if has_hull:
        hull = old.hull if kept('hull') else _hull(top.section('hull'))
    else:
        lumped = old.lumped if kept('lumped') else _lumped(top.section('lumped'))
    if kept('mass'):
        mass = old.mass
    else:
        ma = top.section('mass')
        mass = Mass(m=ma.number('m', lo=0.0, lo_open=True),
                    r_G=ma.vector('r_G'),
                    inertia=_inertia(ma, 'inertia'),
                    buoyancy=ma.number('buoyancy', lo=0.0, optional=True),
                    buoyancy_offset=ma.number('buoyancy_offset', 0.0))
    hydro = old.hydro if kept('hydrodynamics') else _hydro(
        top.section('hydrodynamics', {} if has_lumped else ...), has_lumped)
    coefficients = old.coefficients if kept('coefficients') else _coefficients(
        top.section('coefficients', {}))
    apps = top.raw('appendages', [])
    if not isinstance(apps, list):
        raise top.fail('appendages', 'must be a list')
    appendages = old.appendages if kept('appendages') else tuple(
        _appendage(_Section(a, f'appendages[{i}]', source)) for i, a in enumerate(apps))
    if appendages and has_lumped:
        raise top.fail('appendages', 'need a hull (their added mass sits on its sections): a '
                       'lumped vehicle puts their effect into `lumped` and `coefficients`')
    th = top.section('thrusters')
    defaults = th.raw('defaults', {})
    units = th.raw('units')
    if not isinstance(units, list) or not units:
        raise th.fail('units', 'must be a non-empty list of thrusters')
    old_th = old_doc.get('thrusters') if isinstance(old_doc.get('thrusters'), dict) else {}
    old_units = old_th.get('units') if old is not None and \
        th.data.get('defaults') is old_th.get('defaults') else None
    thrusters = tuple(
        old.thrusters[i] if old_units is not None and i < len(old_units) and u is old_units[i]
        else _thruster(_Section(u, f'thrusters.units[{i}]', source), defaults)
        for i, u in enumerate(units))
    names = [t.name for t in thrusters] + [a.name for a in appendages]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise th.fail('units', f'names must be unique, repeated: {dup}')
    en = top.section('environment', {})
    if kept('environment') and ('supply_voltage' in en.data
                                or thrusters[0] is old.thrusters[0]):
        environment = old.environment
    else:
        environment = Environment(
            current=en.vector('current', default=[0.0, 0.0, 0.0]),
            supply_voltage=en.number('supply_voltage', thrusters[0].nominal_voltage, lo=0.0,
                                     lo_open=True),
            atmospheric_pressure=en.number('atmospheric_pressure', 101325.0, lo=0.0),
            magnetic_field=en.vector('magnetic_field', default=[0.0, 2.0e-5, -4.0e-5]),
        )
    sensors = top.raw('sensors', {})
    if not isinstance(sensors, dict):
        raise top.fail('sensors', 'must be a mapping')
    return VehicleParams(name=top.text('name'), fluid=fluid, hull=hull, mass=mass, hydro=hydro,
                         appendages=appendages, thrusters=thrusters, environment=environment,
                         sensors=sensors, source=source, lumped=lumped,
                         coefficients=coefficients)


def load_vehicle(path: str) -> VehicleParams:
    """Read and validate a vehicle file (a path, or a bare name in config/vehicles/)."""
    from lancelet_ros.paths import read_yaml, vehicle_path
    path = vehicle_path(path)
    doc = read_yaml(path, 'vehicle file', VehicleFileError)
    if not isinstance(doc, dict):
        raise VehicleFileError(f'{path}: a vehicle file is a YAML mapping')
    return vehicle_from_dict(doc, source=path)
