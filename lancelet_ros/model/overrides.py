"""`coefficients:` overrides: a vehicle file's values replace the model's own terms by name.

- Added mass (X_udot ... N_vdot): the entry of the nominal M_A (before
  `hydrodynamics.scales.added_mass`) is set to minus the value, and its mirror with it, so M_A
  stays symmetric; C_A follows from it.
- Damping terms (X_u ... N_ur, lancelet_ros.model.terms): the model keeps its own law (the
  hull's vector-based damping, which holds at any angle of attack, or a lumped vehicle's
  diagonal damping) and gains a correction (value - own) phi(nu_r) on the term's basis
  function, `own` being the model's derivative measured by derivatives.term_values on the
  nominal model (scales 1, the overridden M_A). So the model's derivative at the trim speed
  is exactly the file's value, and every other term keeps its own value.
  The value is of the total (C_A included, the first column of `lancelet model
  coefficients`); the scales multiply the result (scales.drag the damping, overrides
  included; scales.added_mass all of M_A), so they stay the knobs of the gap diagnosis.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from lancelet_ros.model.derivatives import term_values
from lancelet_ros.model.params import VehicleFileError
from lancelet_ros.model.terms import ADDED_MASS, DAMPING_INDEX


@dataclass(frozen=True)
class Override:
    """One overridden term: the file's value and the model's own value it replaces."""
    value: float
    replaces: float


def override_added_mass(M_A: np.ndarray, coefficients: Mapping[str, float], source: str
                        ) -> tuple[np.ndarray, dict[str, Override]]:
    """(M_A with the added-mass overrides, {name: Override}); raises VehicleFileError naming
    the terms and the file when they make M_A indefinite."""
    out = np.array(M_A, dtype=float)
    done = {}
    for name, value in coefficients.items():
        if name in ADDED_MASS:
            i, j = ADDED_MASS[name]
            done[name] = Override(float(value), -float(M_A[i, j]))
            out[i, j] = out[j, i] = -float(value)
    if done:
        eig = np.linalg.eigvalsh(out)
        if eig[0] < -1e-9 * max(1.0, float(np.max(np.abs(eig)))):
            raise VehicleFileError(
                f'{source}: `coefficients` {", ".join(done)} make the added-mass matrix M_A '
                f'indefinite (smallest eigenvalue {eig[0]:.4g}): the water would feed kinetic '
                'energy into some motion')
    return out, done


def override_damping(own: Callable[[np.ndarray], np.ndarray], coef: np.ndarray,
                     coefficients: Mapping[str, float], trim_speed: float, length: float
                     ) -> tuple[np.ndarray, dict[str, Override]]:
    """(coefficient vector with the damping overrides, {name: Override}).

    own(nu_r) -> (6,): the model's nominal total wrench without M_A nu_dot (coef included);
    coef: its coefficient vector (terms.DAMPING order).
    """
    names = [n for n in coefficients if n in DAMPING_INDEX]
    values = term_values(own, names, trim_speed, length) if names else {}
    out = np.array(coef, dtype=float)
    done = {}
    for name in names:
        value = float(coefficients[name])
        out[DAMPING_INDEX[name]] += value - values[name]
        done[name] = Override(value, values[name])
    return out, done
