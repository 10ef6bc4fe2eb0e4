"""Compose a vehicle file from a list of sections (thesis 5.1, 5.4; DESIGN.md "Modular
modeling"): `lancelet model compose --sections A1,M1,B2 [--reference REF] --out vehicle.yaml`.

    sections (config/sections/)  -> checked order and diameters
        -> one Myring hull: a, a_offset, n of the nose; b = the mid-body modules' lengths;
           c, c_offset, theta of the tail; x_cb = the centroid of the sections' volumes
        -> mass properties summed and moved to the new CB (parallel axes)
        -> thrusters, fins and sensor ports placed in the new body frame
        -> hull coefficients in the normal-force axes, each section's about its joint, moved
           to the new CB and summed (superposition); fins by component composition (the
           plant's own fin model: the vehicle's terms with the fins minus without them)
        -> with a reference: the standard reference model method (reference.py)
        -> `coefficients:` Z_uw ... X_uu and their horizontal mirrors (thesis 2.6), so the
           plant's linear terms at the trim speed are the composed ones, and its own
           crossflow, added mass (plane sections and fins, 2.4.3) and thrusters the rest.

The section joint (the point each section's parameter list is about): the aft face of the
nose, the forward face of every other section. The method's datum is the first joint.
"""
from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.model.params import Hull, VehicleFileError, vehicle_from_dict
from lancelet_ros.modular.axes import PLANES, TERMS, NormalForceCoefficients
from lancelet_ros.modular.sections import Family, Library, Section, SectionError

HEADER = ('composed by `lancelet model compose` from the section library (docs/modular.md); '
          'the hull coefficients are `coefficients:`, their normal-force-axis values '
          '`modular.coefficients`')


@dataclass(frozen=True)
class Placement:
    """A section in the composed vehicle."""
    section: Section
    xi_face: float        # m from the nose tip to its forward face (the host's, for fins)
    x_face: float         # body x of the forward face, m
    x_joint: float        # body x of its joint (nose: aft face; others: forward face), m
    own: NormalForceCoefficients   # geometry coefficients about its joint

    @property
    def name(self) -> str:
        return self.section.name

    @property
    def kind(self) -> str:
        return self.section.kind


@dataclass
class Composition:
    """A composed vehicle: the document `lancelet model compose` writes and how it was made."""
    names: list[str]
    family: Family
    placements: list[Placement]
    hull: Hull
    m: float
    r_G: np.ndarray
    inertia: np.ndarray
    x_datum: float                                  # body x of the first joint, m
    geometry: NormalForceCoefficients              # hull + fins, geometry only, about the CB
    fins: dict[str, NormalForceCoefficients]       # per plane, fins alone, about the CB
    coefficients: dict[str, NormalForceCoefficients]   # per plane, written, about the CB
    method: str = 'geometry'
    reference: object | None = None               # reference.ReferenceModel
    offsets: list = field(default_factory=list)    # reference.Offset rows
    doc: dict = field(default_factory=dict)

    def hull_coefficients(self, plane: str = 'vertical') -> NormalForceCoefficients:
        return self.coefficients[plane]

    def geometry_hull(self) -> NormalForceCoefficients:
        """Geometry coefficients of the hull sections alone about the CB."""
        return sum((p.own.moved(p.x_joint / self.family.d) for p in self.placements
                    if p.section.is_hull), NormalForceCoefficients())


# ---- checking a section list -------------------------------------------------------------

def check_sections(names: list[str], lib: Library) -> list[Section]:
    """The sections of `names` in order, or SectionError naming what does not fit: an
    unknown section, a missing or misplaced nose or tail, diameters that do not match the
    family's or each other at a joint, an appendage without its host."""
    if not names:
        raise SectionError('no sections: give a nose, mid-body modules and a tail, e.g. '
                           'A1,M1,B1')
    secs = [lib.get(n) for n in names]
    hull = [s for s in secs if s.is_hull]
    noses = [s.name for s in hull if s.kind == 'nose']
    tails = [s.name for s in hull if s.kind == 'tail']
    if not noses:
        raise SectionError(f'missing nose: {",".join(names)} has none (noses: '
                           f'{", ".join(_of_kind(lib, "nose"))})')
    if not tails:
        raise SectionError(f'missing tail: {",".join(names)} has none (tails: '
                           f'{", ".join(_of_kind(lib, "tail"))})')
    if len(noses) > 1:
        raise SectionError(f'more than one nose: {", ".join(noses)}')
    if len(tails) > 1:
        raise SectionError(f'more than one tail: {", ".join(tails)}')
    if hull[0].kind != 'nose':
        raise SectionError(f'nose {noses[0]} must be the first hull section, not '
                           f'{hull[0].name}')
    if hull[-1].kind != 'tail':
        raise SectionError(f'tail {tails[0]} must be the last hull section, not '
                           f'{hull[-1].name}')
    d = lib.family.d
    for s in hull:
        if not math.isclose(s.d, d, rel_tol=1e-9):
            raise SectionError(f'diameter mismatch: section {s.name} is {s.d:g} m across, the '
                               f'{lib.family.name} family (and its other sections) {d:g} m')
    for a, b in itertools.pairwise(hull):
        ra, rb = a.end_radii()[1], b.end_radii()[0]
        if not math.isclose(ra, rb, rel_tol=1e-6, abs_tol=1e-9):
            raise SectionError(f'diameter mismatch at the joint {a.name}|{b.name}: '
                               f'{2 * ra:g} m against {2 * rb:g} m')
    for s in secs:
        if s.kind == 'appendage' and _host(s, hull) is None:
            raise SectionError(f'appendage {s.name} rides on {s.host!r}, which is not in '
                               f'{",".join(names)}')
    return secs


def _of_kind(lib: Library, kind: str) -> list[str]:
    """The library's sections of one kind, for a message (a broken file is skipped)."""
    from lancelet_ros.modular.sections import section_names
    out = []
    for n in section_names(lib.folder):
        try:
            if lib.get(n).kind == kind:
                out.append(n)
        except SectionError:
            continue
    return out


def _host(app: Section, hull: list[Section]) -> Section | None:
    for s in hull:
        if s.name == app.host or s.kind == app.host:
            return s
    return None


# ---- geometry and mass -------------------------------------------------------------------

def _hull_record(hull: list[Section], family: Family, x_cb: float) -> Hull:
    nose, tail = hull[0], hull[-1]
    strips = int((family.doc.get('hull') or {}).get('strips', 40))
    return Hull(a=nose.length + nose.offset, a_offset=nose.offset,
                b=sum(s.length for s in hull[1:-1]), c=tail.length + tail.offset,
                c_offset=tail.offset, n=nose.n, theta=tail.theta, d=family.d, x_cb=x_cb,
                strips=strips)


def place(secs: list[Section], family: Family) -> tuple[Hull, list[Placement]]:
    """The composed hull (x_cb at the sections' centroid of volume) and the placements."""
    hull = [s for s in secs if s.is_hull]
    xi, faces = 0.0, {}
    for s in hull:
        faces[id(s)] = xi
        xi += s.length
    V = sum(s.volume for s in hull)
    x_cb = sum(s.volume * (faces[id(s)] + s.s_centroid) for s in hull) / V
    rec = _hull_record(hull, family, x_cb)
    out = []
    for s in secs:
        host = s if s.is_hull else _host(s, hull)
        xi_f = faces[id(host)]
        x_f = x_cb - xi_f
        own = s.coefficients(family)
        if s.kind == 'nose':           # about its aft face: the face is L ahead of it
            own = own.moved(s.length / family.d)
            x_j = x_f - s.length
        else:
            x_j = x_f
        out.append(Placement(section=s, xi_face=xi_f, x_face=x_f, x_joint=x_j, own=own))
    return rec, out


def mass_properties(placements: list[Placement]) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, r_G from the CB, inertia about the CB (3, 3)) of the placed sections."""
    m, first, I = 0.0, np.zeros(3), np.zeros((3, 3))
    parts = []
    for p in placements:
        mi, cg, Ii = p.section.mass_properties()
        r = np.array([p.x_face - cg[0], cg[1], cg[2]])
        parts.append((mi, r, Ii))
        m += mi
        first += mi * r
    if not m > 0:
        raise SectionError('the sections have no mass')
    for mi, r, Ii in parts:          # parallel axes to the CB (the body origin)
        I += Ii + mi * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return m, first / m, I


# ---- the vehicle document ----------------------------------------------------------------

def _body(pos, x_face: float) -> list[float]:
    s, y, z = (float(v) for v in pos)
    return [x_face - s, y, z]


def _sensors(family: Family, x_cb: float) -> dict:
    out = {}
    for name, spec in (family.doc.get('sensors') or {}).items():
        if isinstance(spec, dict) and 'position_from_nose' in spec:
            spec = dict(spec)
            xi, y, z = (float(v) for v in spec.pop('position_from_nose'))
            spec['position'] = [x_cb - xi, y, z]
        out[name] = spec
    return out


def _document(name: str, comp_names: list[str], family: Family, hull: Hull,
              placements: list[Placement], m: float, r_G: np.ndarray, I: np.ndarray,
              fins: bool = True) -> dict:
    """The vehicle document without `coefficients:` (the plant's own terms)."""
    units, apps = [], []
    for p in placements:
        for t in p.section.thrusters:
            units.append({**t, 'position': _body(t['position'], p.x_face)})
        if fins:
            for f in p.section.fins:
                apps.append({**f, 'position': _body(f['position'], p.x_face)})
    if not units:
        raise SectionError(f'{",".join(comp_names)}: no section carries a thruster')
    inertia = (np.diag(I).tolist() if np.allclose(I, np.diag(np.diag(I)), rtol=0, atol=1e-15)
               else I.tolist())
    hydro = dict(family.doc.get('hydrodynamics') or {})
    hydro.setdefault('trim_speed', family.speed)
    doc = {
        'name': name,
        'description': f'{family.name} composed from sections {", ".join(comp_names)}',
        'fluid': dict(family.doc['fluid']),
        'hull': {'a': hull.a, 'a_offset': hull.a_offset, 'b': hull.b, 'c': hull.c,
                 'c_offset': hull.c_offset, 'n': hull.n, 'theta': hull.theta, 'd': hull.d,
                 'x_cb': hull.x_cb, 'strips': hull.strips},
        'mass': {'m': m, 'r_G': [float(v) for v in r_G], 'inertia': inertia},
        'hydrodynamics': hydro,
        'appendages': apps,
        'thrusters': {'defaults': dict((family.doc.get('thrusters') or {}).get('defaults')
                                       or {}), 'units': units},
    }
    for key in ('environment',):
        if family.doc.get(key) is not None:
            doc[key] = dict(family.doc[key])
    doc['sensors'] = _sensors(family, hull.x_cb)
    return doc


def plant_terms(doc: dict, source: str = '<composed>') -> dict[str, float]:
    """The plant's own linear terms (TERMS, total: C_A included) of a vehicle document at
    its trim speed (model.derivatives.term_values of HydroModel.wrench)."""
    from lancelet_ros.model.derivatives import term_values
    from lancelet_ros.model.hydrodynamics import HydroModel
    params = vehicle_from_dict(doc, source)
    model = HydroModel(params)
    return term_values(model.wrench, TERMS, model.trim_speed, model.length)


def fin_coefficients(doc_with: dict, doc_without: dict, family: Family
                     ) -> dict[str, NormalForceCoefficients]:
    """Fins by component composition (2.4.3, method 2): the plant's terms with the fins
    minus those without them, per plane, about the CB."""
    a, b = plant_terms(doc_with), plant_terms(doc_without)
    diff = {k: a[k] - b[k] for k in TERMS}
    return {p: NormalForceCoefficients.from_derivatives(diff, family.rho, family.d, p)
            for p in PLANES}


def coefficient_terms(coefs: dict[str, NormalForceCoefficients], family: Family
                      ) -> dict[str, float]:
    """`coefficients:` of both planes; the planes' X_uu must agree (one axial force)."""
    v = coefs['vertical'].derivatives(family.rho, family.d, 'vertical')
    h = coefs['horizontal'].derivatives(family.rho, family.d, 'horizontal')
    out = {k: float(v[k]) for k in ('Z_uw', 'Z_uq', 'M_uw', 'M_uq')}
    out.update({k: float(h[k]) for k in ('Y_uv', 'Y_ur', 'N_uv', 'N_ur')})
    out['X_uu'] = float(0.5 * (v['X_uu'] + h['X_uu']))
    return out


def _check_physical(coefs: dict[str, NormalForceCoefficients], names: list[str]) -> None:
    for plane, c in coefs.items():
        if c.C_N_alpha < 0.0:
            raise SectionError(f'{",".join(names)}: the {plane}-plane C_N_alpha comes out '
                               f'{c.C_N_alpha:.4g} < 0 (a normal force that pushes with the '
                               'crossflow): check the sections and the reference')
        if c.C_A0 < 0.0:
            raise SectionError(f'{",".join(names)}: C_A0 comes out {c.C_A0:.4g} < 0')


# ---- compose -----------------------------------------------------------------------------

def compose(names: list[str] | str, reference: str | None = None,
            library: str | None = None, name: str | None = None) -> Composition:
    """Compose the sections `names` (a list or 'A1,M1,B1'); with `reference` (a vehicle file
    of an identified reference configuration, see reference.py) by the standard reference
    model method, else from the sections' geometry alone. Raises SectionError naming the
    problem (unknown section, missing nose or tail, diameter mismatch, ...)."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(',') if n.strip()]
    lib = Library.open(library)
    secs = check_sections(list(names), lib)
    family = lib.family
    hull, placements = place(secs, family)
    m, r_G, I = mass_properties(placements)
    vname = name or f'{family.name}_{"".join(names)}'
    doc = _document(vname, names, family, hull, placements, m, r_G, I)
    has_fins = any(p.section.fins for p in placements)
    if has_fins:
        bare = _document(vname, names, family, hull, placements, m, r_G, I, fins=False)
        fins = fin_coefficients(doc, bare, family)
    else:
        fins = {p: NormalForceCoefficients() for p in PLANES}
    x_datum = placements[0].x_joint if placements[0].kind == 'nose' else \
        next(p.x_joint for p in placements if p.kind == 'nose')
    hull_geo = sum((p.own.moved(p.x_joint / family.d) for p in placements
                    if p.section.is_hull), NormalForceCoefficients())
    comp = Composition(names=list(names), family=family, placements=placements, hull=hull,
                       m=m, r_G=r_G, inertia=I, x_datum=x_datum,
                       geometry=hull_geo + fins['vertical'], fins=fins,
                       coefficients={p: hull_geo + fins[p] for p in PLANES})
    if reference is not None:
        from lancelet_ros.modular.reference import predict
        predict(comp, reference, lib)
    _check_physical(comp.coefficients, names)
    doc['coefficients'] = coefficient_terms(comp.coefficients, family)
    doc['identify'] = [f'coefficients.{t}' for t in TERMS]
    doc['modular'] = _modular_block(comp, library, reference)
    _check_vehicle(doc, names)
    comp.doc = doc
    return comp


def _check_vehicle(doc: dict, names: list[str]) -> None:
    """The composed document as the loader and Vehicle would refuse it: a bad key or value,
    or M_RB + M_A not positive definite (model.vehicle's condition, without importing the
    numba kernels: composing stays well under a second)."""
    from lancelet_ros.model.added_mass import added_mass
    from lancelet_ros.model.rigid_body import mass_matrix
    try:
        params = vehicle_from_dict(doc, f'<composed {doc["name"]}>')
    except VehicleFileError as e:
        raise SectionError(f'{",".join(names)}: the composed vehicle is refused: {e}') from None
    ma = params.mass
    M = mass_matrix(ma.m, np.asarray(ma.r_G), np.asarray(ma.inertia)) + added_mass(params).M_A
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if eig[0] <= 0.0:
        raise SectionError(f'{",".join(names)}: M_RB + M_A of the composed vehicle is not '
                           f'positive definite (eigenvalues {eig}): check the sections\' mass')


def _modular_block(comp: Composition, library: str | None, reference: str | None) -> dict:
    fam = comp.family
    return {
        'family': fam.name,
        'library': library if library is not None else 'config/sections',
        'sections': list(comp.names),
        'method': comp.method,
        'reference': reference,
        'reference_area': fam.area, 'reference_length': fam.d,
        'datum_x': comp.x_datum,
        'joints_x': {p.name: p.x_joint for p in comp.placements if p.section.is_hull},
        'coefficients': {p: c.as_dict() for p, c in comp.coefficients.items()},
        'geometry': comp.geometry.as_dict(),
    }


def write_vehicle(comp: Composition, path: str) -> str:
    """Write the composed vehicle file (YAML, full float precision); returns the path."""
    import yaml
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    order = ['name', 'description', 'fluid', 'hull', 'mass', 'hydrodynamics', 'appendages',
             'thrusters', 'environment', 'sensors', 'coefficients', 'identify', 'modular']
    doc = {k: comp.doc[k] for k in order if k in comp.doc}
    text = yaml.safe_dump(_plain(doc), sort_keys=False, default_flow_style=None, width=99)
    with open(path, 'w') as f:
        f.write(f'# {comp.doc["name"]}: {HEADER}\n')
        f.write(text)
    return path


def _plain(v):
    """numpy scalars and arrays as YAML-safe Python values."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, np.generic):
        return v.item()
    return v

