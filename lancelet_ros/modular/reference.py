"""The standard reference model method (thesis 5.4, tables 5.2 to 5.6).

A reference configuration's hull coefficients are known from identification (its vehicle file,
as `lancelet identify` writes it from a composed vehicle: `coefficients:` and the `modular:`
block naming its sections). A reconfigured vehicle is predicted, in the normal-force axes where
the sections superpose, as

    C_new = [C_ref + sum_k (C_k,new - C_k,replaced)]  at the datum, then moved to the new CB

with every section's geometry coefficients about its joint placed at its position from the
datum (the first joint, the nose's aft face), so the sections that stay cancel exactly and the
identified part the geometry misses (C_ref - geometry of the reference) is carried over at the
datum. Each plane (Z/M and Y/N) is predicted from its own identified values, so composing the
reference's own sections gives back the reference's coefficients.

Sections are paired by role: the nose with the nose, the tail with the tail, a mid-body
module with the same module, the others in order; a module the reference does not have is added (its own coefficients), one it has and
the new vehicle does not is taken away. What the method cannot know: a correction of the
identified reference that belongs to a section which moves relative to the datum (the tail of a
longer mid-body) is carried at the datum's distance, and a section whose own correction differs
from that of the section it replaces (a blunter tail separating more) is off by the difference.
"""
from __future__ import annotations

from dataclasses import dataclass

from lancelet_ros.model.params import VehicleFileError, vehicle_from_dict
from lancelet_ros.modular.axes import PLANES, TERMS, NormalForceCoefficients
from lancelet_ros.modular.sections import Library, SectionError


@dataclass(frozen=True)
class ReferenceModel:
    """The reference configuration: its sections and identified coefficients per plane."""
    source: str
    sections: list[str]
    coefficients: dict[str, NormalForceCoefficients]   # about its CB
    from_file: list[str]                               # terms read from `coefficients:`
    from_model: list[str]                              # terms the file leaves to the model


@dataclass(frozen=True)
class Offset:
    """One row of tables 5.2 to 5.6: a section against the one it replaces, about its
    joint (replaced None: added; section None: taken away)."""
    role: str
    section: str | None
    replaced: str | None
    offset: NormalForceCoefficients


def load_reference(path: str) -> ReferenceModel:
    """Read a reference vehicle file: its `modular.sections` and its nine terms (those the
    file's `coefficients:` lacks from its model's own derivative table)."""
    from lancelet_ros.modular.compose import plant_terms
    from lancelet_ros.paths import read_yaml, vehicle_path
    path = vehicle_path(path)
    doc = read_yaml(path, 'reference vehicle file', VehicleFileError)
    if not isinstance(doc, dict):
        raise SectionError(f'{path}: a vehicle file is a YAML mapping')
    mod = doc.get('modular')
    if not isinstance(mod, dict) or not isinstance(mod.get('sections'), list):
        raise SectionError(f'{path}: a reference needs the `modular.sections` list that '
                           '`lancelet model compose` writes (compose the reference '
                           'configuration, identify it, and give that vehicle.yaml)')
    params = vehicle_from_dict(doc, path)
    if params.hull is None:
        raise SectionError(f'{path}: a reference needs a hull')
    given = {k: float(v) for k, v in (doc.get('coefficients') or {}).items() if k in TERMS}
    missing = [t for t in TERMS if t not in given]
    terms = dict(given)
    if missing:
        own = plant_terms(doc, path)
        terms.update({t: own[t] for t in missing})
    rho, d = params.fluid.density, params.hull.d
    coefs = {p: NormalForceCoefficients.from_derivatives(terms, rho, d, p) for p in PLANES}
    return ReferenceModel(source=path, sections=[str(s) for s in mod['sections']],
                          coefficients=coefs, from_file=sorted(given), from_model=missing)


def _pairs(new: list, ref: list) -> list[tuple[str, object, object]]:
    """(role, new placement or None, reference placement or None) by role."""
    out = []
    for role in ('nose', 'tail'):
        a = [p for p in new if p.kind == role]
        b = [p for p in ref if p.kind == role]
        out.append((role, a[0], b[0]))
    # mid-body modules: the same module with itself first, then the others in order
    a = [p for p in new if p.kind == 'mid']
    b = [p for p in ref if p.kind == 'mid']
    same = []
    for p in a:
        match = next((q for q in b if q.name == p.name and q not in [s for _, s in same]),
                     None)
        if match is not None:
            same.append((p, match))
    rest_a = [p for p in a if p not in [s for s, _ in same]]
    rest_b = [q for q in b if q not in [s for _, s in same]]
    pairs = same + [(rest_a[i] if i < len(rest_a) else None,
                     rest_b[i] if i < len(rest_b) else None)
                    for i in range(max(len(rest_a), len(rest_b)))]
    order = {id(p): i for i, p in enumerate(a)}
    pairs.sort(key=lambda ab: order.get(id(ab[0]), len(a)))
    out += [('mid', p, q) for p, q in pairs]
    return out


def predict(comp, reference: str, lib: Library) -> None:
    """Set comp.coefficients (per plane), comp.method, comp.reference and comp.offsets by
    the standard reference model method (module docstring)."""
    from lancelet_ros.modular.compose import (
        _document,
        check_sections,
        fin_coefficients,
        mass_properties,
        place,
    )
    ref = load_reference(reference)
    fam = lib.family
    d = fam.d
    ref_secs = check_sections(ref.sections, lib)
    ref_hull, ref_pl = place(ref_secs, fam)
    new_pl = comp.placements
    # the reference's geometry about its CB, fins by the same component composition
    m, r_G, I = mass_properties(ref_pl)
    if any(p.section.fins for p in ref_pl):
        with_f = _document('ref', ref.sections, fam, ref_hull, ref_pl, m, r_G, I)
        bare = _document('ref', ref.sections, fam, ref_hull, ref_pl, m, r_G, I, fins=False)
        ref_fins = fin_coefficients(with_f, bare, fam)
    else:
        ref_fins = {p: NormalForceCoefficients() for p in PLANES}
    ref_datum = next(p.x_joint for p in ref_pl if p.kind == 'nose')
    offsets, total = [], NormalForceCoefficients()        # about the datum
    for role, a, b in _pairs([p for p in new_pl if p.section.is_hull],
                             [p for p in ref_pl if p.section.is_hull]):
        own_a = a.own if a is not None else NormalForceCoefficients()
        own_b = b.own if b is not None else NormalForceCoefficients()
        offsets.append(Offset(role, a.name if a else None, b.name if b else None,
                              own_a - own_b))
        if a is not None:
            total = total + a.own.moved((a.x_joint - comp.x_datum) / d)
        if b is not None:
            total = total - b.own.moved((b.x_joint - ref_datum) / d)
    coefs = {}
    for plane in PLANES:
        fins_new = comp.fins[plane].moved(-comp.x_datum / d)
        fins_ref = ref_fins[plane].moved(-ref_datum / d)
        at_datum = (ref.coefficients[plane].moved(-ref_datum / d) + total
                    + fins_new - fins_ref)
        coefs[plane] = at_datum.moved(comp.x_datum / d)
    if any(p.section.fins for p in new_pl) or any(p.section.fins for p in ref_pl):
        offsets.append(Offset('fins', None, None, comp.fins['vertical'].moved(
            -comp.x_datum / d) - ref_fins['vertical'].moved(-ref_datum / d)))
    comp.coefficients = coefs
    comp.method = 'reference'
    comp.reference = ref
    comp.offsets = offsets
