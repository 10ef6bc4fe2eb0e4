"""The empirical (geometry) estimate as a prior of the identification (thesis 4.2.2).

Chapter 4's conclusion: coefficients coupled in the data drift unless the fit is anchored to
the estimate from geometry. Each hull term gets its geometry value as a Gaussian
pseudo-measurement (value - mean) / std added to the fit, with a stated relative uncertainty:

    added mass (X_udot ... N_vdot, hydrodynamics.scales.added_mass)   10%  (strip theory
        with the elongation correction predicts it well)
    damping and lift (X_uu ... N_ur, hydrodynamics.scales.drag, C_dc, body-lift slope) 30%
        (empirical formulas for drag coefficients, and the crossflow law itself)

`fix` fixes the named kinds at their geometry value instead (std 0: they leave the fit and
only the rest is identified, as 4.2.2 identifies only the hull terms). Parameters that are
not hull terms (mass, thrusters, sensors, lumped terms) get no prior.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

from lancelet_ros.ident.parameters import parse_path

RELATIVE_STD = {'added_mass': 0.10, 'damping': 0.30}

# loader defaults, which are also the empirical values of these knobs
_EMPIRICAL_KNOBS = {
    'hydrodynamics.scales.added_mass': ('added_mass', 1.0),
    'hydrodynamics.scales.drag': ('damping', 1.0),
    'hydrodynamics.crossflow.C_dc': ('damping', 1.1),
    'hydrodynamics.body_lift.C_ydbeta_per_deg_per_ld': ('damping', 0.003),
}


def _geometry_table(doc: dict, source: str) -> dict[str, float]:
    """The model's own terms with no `coefficients:` overrides (the geometry estimate)."""
    from lancelet_ros.model.derivatives import derivative_table
    from lancelet_ros.model.params import vehicle_from_dict
    from lancelet_ros.model.vehicle import Vehicle
    plain = {k: v for k, v in doc.items() if k != 'coefficients'}
    return derivative_table(Vehicle(vehicle_from_dict(plain, source)).hydro)['total']


def empirical_prior(doc: dict, names: Iterable[str], source: str = '<dict>',
                    fix: Iterable[str] = ()) -> dict[str, tuple[float, float]]:
    """{path: (mean, std)} for the hull terms among `names`; `fix`: kinds ('added_mass',
    'damping') given std 0 (fixed at the geometry value)."""
    from lancelet_ros.model.terms import ADDED_MASS
    fix = set(fix)
    bad = fix - set(RELATIVE_STD)
    if bad:
        raise ValueError(f'fix: unknown kind(s) {sorted(bad)} (known: added_mass, damping)')
    lumped = doc.get('lumped') is not None
    out: dict[str, tuple[float, float]] = {}
    table = None
    for name in names:
        keys = parse_path(name)
        path = '.'.join(keys)
        if path in _EMPIRICAL_KNOBS and not lumped:
            kind, mean = _EMPIRICAL_KNOBS[path]
        elif len(keys) == 2 and keys[0] == 'coefficients' and not lumped:
            if table is None:
                table = _geometry_table(doc, source)
            if keys[1] not in table:
                continue
            kind = 'added_mass' if keys[1] in ADDED_MASS else 'damping'
            mean = float(table[keys[1]])
        else:
            continue
        std = 0.0 if kind in fix else RELATIVE_STD[kind] * abs(mean)
        if not math.isfinite(mean) or (std == 0.0 and kind not in fix):
            continue             # a zero geometry value has no relative uncertainty
        out[path] = (mean, std)
    return out
