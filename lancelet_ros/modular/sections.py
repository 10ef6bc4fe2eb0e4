"""The section library (config/sections/): a family file and one file per section, each with
its parameter list (thesis 5.1, table 5.1): geometry, mass, CG and inertia, and its hull
coefficients in the normal-force axes computed from its own geometry.

Section-local coordinate s: metres aft of the section's forward face. A hull section is a
piece of a Myring hull (DESIGN.md appendix A): a nose (length a, exponent n, tip trim
a_offset), a mid-body module (a cylinder of length b) or a tail (length c, half-angle theta,
end trim c_offset); its profile comes from lancelet_ros.model.hull (a HullGeometry of a hull
holding that piece). An appendage section (fins) rides on a host section.

Geometry-only coefficients of a section, per unit U (thesis 5.5, component build-up), from the
section's own profile R(s) alone, so that sections superpose (lancelet_ros.modular.axes):
- potential, slender-body strip theory: the crossflow momentum m'(x) (w - q x) of the strips,
  m' = rho pi R^2, gives a normal force per length U d/dx[m'(w - q x)] (Munk); over a closed
  hull the force sums to zero and the moment to the Munk moment U w integral m' dx. A section
  keeps the end terms m'(x_end): they cancel at each joint of equal diameters.
- viscous body lift (Hoerner, the plant's C_ydbeta on d^2 per unit fineness) spread over the
  planform: -1/2 rho c_r 2R(x) U (w - q x) per length, c_r = C_ydbeta_per_deg_per_ld 180/pi;
- zero-lift drag: skin friction C_f on the section's wetted side area with Myring's form
  factor [1 + 60 (d/l)^3 + 0.0025 (l/d)] at the family's nominal length l (appendix A),
  both fixed per family so that a section's value does not depend on its neighbours.
"""
from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.model.coefficients import skin_friction_ittc57
from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import Hull
from lancelet_ros.modular.axes import NormalForceCoefficients

HULL_KINDS = ('nose', 'mid', 'tail')
KINDS = HULL_KINDS + ('appendage',)
FAMILY_FILE = 'family.yaml'
_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


class SectionError(InputError):
    """A section file, or a list of sections, that cannot make a vehicle; the message names
    the section, the key and why."""


def library_dir(path: str | None = None) -> str:
    """The section library folder: `path`, or config/sections/ of the package."""
    if path is not None:
        return path
    from lancelet_ros.paths import config_path
    return config_path('sections')


def _read(path: str, kind: str) -> dict:
    from lancelet_ros.paths import read_yaml
    doc = read_yaml(path, kind, SectionError)
    if not isinstance(doc, dict):
        raise SectionError(f'{path}: a {kind} is a YAML mapping')
    return doc


def _number(d: dict, key: str, where: str, default: Any = ..., lo: float = -math.inf,
            lo_open: bool = False) -> float:
    if key not in d or d[key] is None:
        if default is ...:
            raise SectionError(f'{where}: `{key}` is missing')
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SectionError(f'{where}: `{key}` must be a finite number in SI units, got {v!r}')
    if v < lo or (lo_open and v == lo):
        raise SectionError(f'{where}: `{key}` must be {">" if lo_open else ">="} {lo}, '
                           f'got {v!r}')
    return float(v)


def _vector(d: dict, key: str, where: str, default: Any = ...) -> np.ndarray:
    if key not in d or d[key] is None:
        if default is ...:
            raise SectionError(f'{where}: `{key}` is missing')
        return np.asarray(default, dtype=float)
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SectionError(f'{where}: `{key}` must be a list of 3 finite numbers, got '
                           f'{d[key]!r}')
    return a


@dataclass(frozen=True)
class Family:
    """What every section of a library shares: the diameter, the reference conditions, the
    fluid, and the vehicle-file blocks a composed vehicle takes as they are."""
    name: str
    d: float                          # m, the one hull diameter of the family
    speed: float                      # m/s, trim speed (C_f, the derivative table)
    length: float                     # m, nominal vehicle length (C_f's Re, form factor)
    rho: float
    doc: dict                         # the family file (fluid, hydrodynamics, thrusters, ...)
    source: str

    @property
    def area(self) -> float:
        """Reference area A_f = pi d^2 / 4, m^2."""
        return math.pi * self.d**2 / 4.0

    @property
    def C_ydbeta_per_rad_per_ld(self) -> float:
        bl = (self.doc.get('hydrodynamics') or {}).get('body_lift') or {}
        return float(bl.get('C_ydbeta_per_deg_per_ld', 0.003)) * 180.0 / math.pi

    @property
    def C_f(self) -> float:
        """Skin friction of every section: hydrodynamics.axial.C_ss, or ITTC-57 at U l / nu."""
        ax = (self.doc.get('hydrodynamics') or {}).get('axial') or {}
        if ax.get('C_ss') is not None:
            return float(ax['C_ss'])
        nu = float((self.doc.get('fluid') or {}).get('kinematic_viscosity', 1.0e-6))
        return skin_friction_ittc57(self.speed * self.length / nu)

    @property
    def form_factor(self) -> float:
        """Myring's form factor at the family's nominal fineness (appendix A)."""
        ld = self.length / self.d
        return 1.0 + 60.0 / ld**3 + 0.0025 * ld


@dataclass(frozen=True)
class Section:
    """One section of the library: its kind, geometry, mass properties and what it carries."""
    name: str
    kind: str                         # nose | mid | tail | appendage
    description: str
    d: float | None                   # m (hull sections)
    length: float                     # m along the axis (0 for an appendage)
    n: float = 2.0                    # nose exponent
    theta: float = 0.0                # tail half-angle, rad
    offset: float = 0.0               # nose a_offset or tail c_offset, m
    mass: float = 0.0                 # kg
    cg: np.ndarray | None = None      # (3,) [s, y, z] from the forward face (host's for fins)
    inertia: np.ndarray | None = None  # (3, 3) about its own CG, kg m^2
    host: str | None = None           # appendage: the kind or name of the section it rides on
    thrusters: tuple[dict, ...] = ()  # thruster units, `position` [s, y, z]
    fins: tuple[dict, ...] = ()       # vehicle-file appendages, `position` [s, y, z] on host
    source: str = ''

    @property
    def is_hull(self) -> bool:
        return self.kind in HULL_KINDS

    # ---- profile -------------------------------------------------------------------------

    def _hull_geometry(self) -> tuple[HullGeometry, float]:
        """A HullGeometry holding this section's piece, and the xi of the section's face."""
        d = self.d
        dummy = d                                   # a neighbour piece that is never read
        if self.kind == 'nose':
            h = Hull(a=self.length + self.offset, a_offset=self.offset, b=0.0, c=dummy,
                     c_offset=0.0, n=self.n, theta=0.0, d=d, x_cb=0.5 * self.length,
                     strips=4)
            return HullGeometry(h), self.offset
        if self.kind == 'tail':
            h = Hull(a=dummy, a_offset=0.0, b=0.0, c=self.length + self.offset,
                     c_offset=self.offset, n=2.0, theta=self.theta, d=d, x_cb=0.5 * dummy,
                     strips=4)
            return HullGeometry(h), dummy
        h = Hull(a=dummy, a_offset=0.0, b=self.length, c=dummy, c_offset=0.0, n=2.0,
                 theta=0.0, d=d, x_cb=dummy, strips=4)
        return HullGeometry(h), dummy

    def radius(self, s) -> np.ndarray:
        """Hull radius R(s) at s metres aft of the forward face, m."""
        if not self.is_hull:
            raise SectionError(f'{self.name}: an appendage has no hull profile')
        g, xi0 = self._hull_geometry()
        s = np.asarray(s, dtype=float)
        inside = (s >= 0.0) & (s <= self.length)
        return np.where(inside, g.radius_xi(np.clip(s, 0.0, self.length) + xi0), 0.0)

    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Legendre nodes s (m) and weights over the section."""
        L = self.length
        return 0.5 * L * (_GL_X + 1.0), 0.5 * L * _GL_W

    @property
    def side_area(self) -> float:
        """Wetted side area, m^2 (the surface of revolution; trimmed ends excluded)."""
        g, xi0 = self._hull_geometry()
        return g.side_area(xi0, xi0 + self.length)

    @property
    def volume(self) -> float:
        s, w = self.nodes()
        return float(np.sum(w * math.pi * self.radius(s) ** 2))

    @property
    def s_centroid(self) -> float:
        """s of the centroid of volume, m."""
        s, w = self.nodes()
        return float(np.sum(w * s * math.pi * self.radius(s) ** 2)) / self.volume

    def end_radii(self) -> tuple[float, float]:
        """(forward, aft) face radii, m."""
        R = self.radius(np.array([0.0, self.length]))
        return float(R[0]), float(R[1])

    # ---- mass properties -----------------------------------------------------------------

    def mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(m, cg [s, y, z], inertia about the CG (3, 3)): the file's, or for what it leaves
        out those of a uniform solid of the section's shape with its mass."""
        if self.cg is not None and self.inertia is not None or not self.is_hull:
            cg = self.cg if self.cg is not None else np.zeros(3)
            I = self.inertia if self.inertia is not None else np.zeros((3, 3))
            return self.mass, cg, I
        s, w = self.nodes()
        R = self.radius(s)
        V = float(np.sum(w * math.pi * R**2))
        s_c = float(np.sum(w * s * math.pi * R**2)) / V
        cg = self.cg if self.cg is not None else np.array([s_c, 0.0, 0.0])
        if self.inertia is not None:
            return self.mass, cg, self.inertia
        k = self.mass / V                            # density of the uniform solid
        Ixx = k * float(np.sum(w * 0.5 * math.pi * R**4))
        # a disc of radius R: R^2/4 about a diameter, plus the axial arm about the CG
        Iyy = k * float(np.sum(w * math.pi * R**2 * (R**2 / 4.0 + (s - cg[0]) ** 2)))
        return self.mass, cg, np.diag([Ixx, Iyy, Iyy])

    # ---- hull coefficients (geometry) ------------------------------------------------------

    def coefficients(self, family: Family) -> NormalForceCoefficients:
        """Geometry-only normal-force-axis coefficients about the forward face (module
        docstring); zero for an appendage (its terms come from the plant's fin model)."""
        if not self.is_hull:
            return NormalForceCoefficients()
        s, w = self.nodes()
        x = -s                                       # body-x direction, origin at the face
        R = self.radius(s)
        rho = family.rho
        m_f, m_a = (rho * math.pi * r**2 for r in self.end_radii())
        L = self.length
        return coefficients_from_integrals(
            family, m_front=m_f, m_aft=m_a, x_front=0.0, x_aft=-L,
            m0=float(np.sum(w * rho * math.pi * R**2)),
            m1=float(np.sum(w * x * rho * math.pi * R**2)),
            P=[float(np.sum(w * 2.0 * R * x**k)) for k in range(3)],
            side_area=self.side_area)


def coefficients_from_integrals(family: Family, *, m_front: float, m_aft: float,
                                x_front: float, x_aft: float, m0: float, m1: float,
                                P: list[float], side_area: float) -> NormalForceCoefficients:
    """The geometry coefficients of a piece of hull from its integrals about a point x = 0:
    end strip masses m' (kg/m) at body x_front and x_aft, m0 = int m' dx, m1 = int x m' dx,
    P[k] = int 2R x^k dx, its wetted side area. Per unit U (derivatives Z_uw, ..., SI):

        potential  Z_uw = m'_f - m'_a          Z_uq = -(x_f m'_f - x_a m'_a)
                   M_uw = -(x_f m'_f - x_a m'_a) + m0
                   M_uq = (x_f^2 m'_f - x_a^2 m'_a) - m1
        viscous    Z_uw = -k P0, Z_uq = k P1, M_uw = k P1, M_uq = -k P2, k = 1/2 rho c_r

    (from Z' = U d/dx[m'(w - q x)] - k 2R U (w - q x) and M = -int x Z' dx by parts).
    """
    k = 0.5 * family.rho * family.C_ydbeta_per_rad_per_ld
    a = m_front * x_front - m_aft * x_aft
    Z_w = (m_front - m_aft) - k * P[0]
    Z_q = -a + k * P[1]
    M_w = -a + m0 + k * P[1]
    M_q = (m_front * x_front**2 - m_aft * x_aft**2) - m1 - k * P[2]
    X_uu = -0.5 * family.rho * family.C_f * family.form_factor * side_area
    return NormalForceCoefficients.from_derivatives(
        {'Z_uw': Z_w, 'Z_uq': Z_q, 'M_uw': M_w, 'M_uq': M_q, 'X_uu': X_uu},
        family.rho, family.d)


def hull_coefficients(geom: HullGeometry, family: Family) -> NormalForceCoefficients:
    """Geometry coefficients of a whole (one-piece) Myring hull about its CB, integrated over
    the hull at once: what the sections of the same hull must add up to."""
    rho = family.rho
    h = geom.hull
    xi = [h.a_offset, h.a, h.a + h.b, h.a + h.b + h.c - h.c_offset]
    m_n, m_t = (rho * math.pi * float(r) ** 2 for r in geom.radius_xi(np.array([xi[0], xi[3]])))
    side = sum(geom.side_area(lo, hi) for lo, hi in itertools.pairwise(xi))
    return coefficients_from_integrals(
        family, m_front=m_n, m_aft=m_t, x_front=geom.x_nose, x_aft=geom.x_tail,
        m0=geom.integrate(lambda x, R: rho * math.pi * R**2),
        m1=geom.integrate(lambda x, R: x * rho * math.pi * R**2),
        P=[geom.integrate(lambda x, R, k=k: 2.0 * R * x**k) for k in range(3)],
        side_area=side)


# ---- reading the library ---------------------------------------------------------------------

def load_family(library: str | None = None) -> Family:
    """The family file of a library folder."""
    folder = library_dir(library)
    path = os.path.join(folder, FAMILY_FILE)
    doc = _read(path, 'section family file')
    where = path
    ref = doc.get('reference') or {}
    if not isinstance(ref, dict):
        raise SectionError(f'{where}: `reference` must be a mapping (speed, length)')
    fluid = doc.get('fluid') or {}
    return Family(name=str(doc.get('family', os.path.basename(folder))),
                  d=_number(doc, 'diameter', where, lo=0.0, lo_open=True),
                  speed=_number(ref, 'speed', f'{where}: reference', lo=0.0, lo_open=True),
                  length=_number(ref, 'length', f'{where}: reference', lo=0.0, lo_open=True),
                  rho=_number(fluid, 'density', f'{where}: fluid', lo=1.0),
                  doc=doc, source=path)


def section_names(library: str | None = None) -> list[str]:
    """Every section of the library, by name (its file name without .yaml)."""
    folder = library_dir(library)
    return sorted(f[:-5] for f in os.listdir(folder)
                  if f.endswith('.yaml') and f != FAMILY_FILE)


def load_section(name: str, library: str | None = None) -> Section:
    """One section by name; an unknown name is refused with the known ones."""
    folder = library_dir(library)
    path = os.path.join(folder, f'{name}.yaml')
    if not os.path.isfile(path):
        known = section_names(library)
        raise SectionError(f'unknown section {name!r}: the library {folder} has '
                           f'{", ".join(known) or "no sections"}')
    doc = _read(path, 'section file')
    where = path
    kind = doc.get('kind')
    if kind not in KINDS:
        raise SectionError(f'{where}: `kind` must be one of {", ".join(KINDS)}, got {kind!r}')
    if doc.get('name', name) != name:
        raise SectionError(f'{where}: `name` {doc.get("name")!r} differs from the file name '
                           f'{name!r}')
    ms = doc.get('mass') or {}
    if not isinstance(ms, dict):
        raise SectionError(f'{where}: `mass` must be a mapping (m, cg, inertia)')
    inertia = None
    if ms.get('inertia') is not None:
        I = np.asarray(ms['inertia'], dtype=float)
        I = np.diag(I) if I.shape == (3,) else I
        if I.shape != (3, 3) or not np.allclose(I, I.T) or np.any(np.linalg.eigvalsh(I) < 0):
            raise SectionError(f'{where}: `mass.inertia` must be [Ixx, Iyy, Izz] or a '
                               f'symmetric 3x3 matrix >= 0 in kg m^2, got {ms["inertia"]!r}')
        inertia = I
    cg = _vector(ms, 'cg', f'{where}: mass') if ms.get('cg') is not None else None
    common = {'name': name, 'kind': kind, 'description': str(doc.get('description', '')),
              'mass': _number(ms, 'm', f'{where}: mass', lo=0.0), 'cg': cg,
              'inertia': inertia, 'source': path,
              'thrusters': tuple(_positioned(doc, 'thrusters', where))}
    if kind == 'appendage':
        host = doc.get('host')
        if not isinstance(host, str):
            raise SectionError(f'{where}: `host` must name the section kind (nose, mid, '
                               f'tail) or the section it rides on, got {host!r}')
        return Section(d=None, length=0.0, host=host,
                       fins=tuple(_positioned(doc, 'fins', where)), **common)
    d = _number(doc, 'diameter', where, lo=0.0, lo_open=True)
    g = doc.get('geometry') or {}
    if not isinstance(g, dict):
        raise SectionError(f'{where}: `geometry` must be a mapping')
    gw = f'{where}: geometry'
    length = _number(g, 'length', gw, lo=0.0, lo_open=True)
    if kind == 'nose':
        sec = Section(d=d, length=length, n=_number(g, 'n', gw, lo=0.0, lo_open=True),
                      offset=_number(g, 'offset', gw, 0.0, lo=0.0), **common)
    elif kind == 'tail':
        theta = _number(g, 'theta', gw, lo=0.0)
        if not theta < math.pi / 2:
            raise SectionError(f'{gw}: `theta` must be below pi/2 rad, got {theta!r}')
        sec = Section(d=d, length=length, theta=theta,
                      offset=_number(g, 'offset', gw, 0.0, lo=0.0), **common)
    else:
        sec = Section(d=d, length=length, **common)
    try:
        sec._hull_geometry()
    except ValueError as e:
        raise SectionError(f'{where}: {e}') from None
    return sec


def _positioned(doc: dict, key: str, where: str) -> list[dict]:
    items = doc.get(key) or []
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise SectionError(f'{where}: `{key}` must be a list of mappings')
    for i, item in enumerate(items):
        _vector(item, 'position', f'{where}: {key}[{i}]')
    return [dict(i) for i in items]


@dataclass
class Library:
    """A family and the sections asked for, loaded once."""
    family: Family
    sections: dict[str, Section] = field(default_factory=dict)
    folder: str = ''

    @classmethod
    def open(cls, library: str | None = None) -> Library:
        return cls(family=load_family(library), folder=library_dir(library))

    def get(self, name: str) -> Section:
        if name not in self.sections:
            self.sections[name] = load_section(name, self.folder)
        return self.sections[name]
