"""The lift axis system and the normal-force axis system, and the hull coefficient sets
(thesis 5.2, figure 5.1; DESIGN.md "Modular modeling").

Force coefficients at a total angle of attack alpha (rad), both on the same reference area:

    C_N = C_L cos(alpha) + C_D sin(alpha)      C_A = C_D cos(alpha) - C_L sin(alpha)
    C_L = C_N cos(alpha) - C_A sin(alpha)      C_D = C_N sin(alpha) + C_A cos(alpha)

The normal-force axes are the body's own (axial force along the body axis, normal force across
it), so every section of a hull has the same ones and their forces add. The lift axes turn with
the flow each section meets: lift is across the *local* velocity, which differs from section to
section when the hull pitches or yaws (the local angle of attack is alpha - q' x / d), so
section lifts point in different directions and a sum of them is not the hull's lift.

The five hull coefficients of a component in the normal-force axes (thesis tables 5.2 to 5.6),
reference area A_f = pi d^2 / 4 and reference length d (the same for every section of a family:
d is what the sections share), moments about a stated reference point on the axis, rates as
q' = q d / U:

    C_N_alpha  normal-force curve slope          Z_uw = -1/2 rho A_f C_N_alpha
    C_N_q      normal-force pitching coefficient Z_uq = -1/2 rho A_f d C_N_q
    C_m_alpha  moment curve slope                M_uw = +1/2 rho A_f d C_m_alpha
    C_m_q      moment pitching coefficient       M_uq = +1/2 rho A_f d^2 C_m_q
    C_A0       zero-lift drag (= C_D0)           X_uu = -1/2 rho A_f C_A0

(the relation to the derivatives, thesis 2.6, in Prestero's notation, which keeps its signs in
FLU; the horizontal plane mirrors it: Y_uv = Z_uw, N_uv = -M_uw, Y_ur = -Z_uq, N_ur = M_uq).
These are the linear terms at the trim speed, the Munk moment of the added mass included: what
trials identify.
"""
from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np

# the five coefficient kinds, in the order of the thesis's tables 5.2 to 5.6
KINDS = ('C_N_alpha', 'C_N_q', 'C_m_alpha', 'C_m_q', 'C_A0')
LIFT_KINDS = ('C_L_alpha', 'C_L_q', 'C_m_alpha', 'C_m_q', 'C_D0')
# the derivative terms of each plane, in KINDS order (X_uu is shared)
VERTICAL = ('Z_uw', 'Z_uq', 'M_uw', 'M_uq', 'X_uu')
HORIZONTAL = ('Y_uv', 'Y_ur', 'N_uv', 'N_ur', 'X_uu')
# Y_uv = Z_uw, Y_ur = -Z_uq, N_uv = -M_uw, N_ur = M_uq for a body of revolution
MIRROR = {'Y_uv': ('Z_uw', 1.0), 'Y_ur': ('Z_uq', -1.0), 'N_uv': ('M_uw', -1.0),
          'N_ur': ('M_uq', 1.0)}
TERMS = ('Z_uw', 'Z_uq', 'M_uw', 'M_uq', 'Y_uv', 'Y_ur', 'N_uv', 'N_ur', 'X_uu')
PLANES = ('vertical', 'horizontal')


def normal_from_lift(C_L, C_D, alpha):
    """(C_N, C_A) from lift-axis (C_L, C_D) at the angle of attack alpha (rad); arrays too."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    return C_L * ca + C_D * sa, C_D * ca - C_L * sa


def lift_from_normal(C_N, C_A, alpha):
    """(C_L, C_D) from normal-force-axis (C_N, C_A) at the angle of attack alpha (rad)."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    return C_N * ca - C_A * sa, C_N * sa + C_A * ca


@dataclass(frozen=True)
class NormalForceCoefficients:
    """The five hull coefficients in the normal-force axes about a reference point (module
    docstring). Superposition: coefficients about the same point add (`+`, `-`, `sum`)."""
    C_N_alpha: float = 0.0
    C_N_q: float = 0.0
    C_m_alpha: float = 0.0
    C_m_q: float = 0.0
    C_A0: float = 0.0

    def __add__(self, other: NormalForceCoefficients) -> NormalForceCoefficients:
        return NormalForceCoefficients(*(a + b for a, b in zip(astuple(self), astuple(other))))

    def __radd__(self, other):
        if other == 0:                       # sum() starts from 0
            return self
        return NotImplemented

    def __sub__(self, other: NormalForceCoefficients) -> NormalForceCoefficients:
        return NormalForceCoefficients(*(a - b for a, b in zip(astuple(self), astuple(other))))

    def moved(self, dx: float) -> NormalForceCoefficients:
        """The same loads about a point `dx` reference lengths *behind* the current one
        (dx = (x_old - x_new) / d, body x forward).

        Rigid-body kinematics: the old point moves with w_old = w_new - q (x_old - x_new), and
        the moment gains the normal force's arm, so with D = dx:
        C_N_q' = C_N_q - D C_N_alpha, C_m_alpha' = C_m_alpha + D C_N_alpha,
        C_m_q' = C_m_q + D C_N_q - D C_m_alpha - D^2 C_N_alpha; C_N_alpha, C_A0 unchanged.
        (In the normal-force axes the axial force acts along the axis and has no arm.)
        """
        D = float(dx)
        return NormalForceCoefficients(
            C_N_alpha=self.C_N_alpha,
            C_N_q=self.C_N_q - D * self.C_N_alpha,
            C_m_alpha=self.C_m_alpha + D * self.C_N_alpha,
            C_m_q=self.C_m_q + D * self.C_N_q - D * self.C_m_alpha - D * D * self.C_N_alpha,
            C_A0=self.C_A0)

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict, where: str = 'coefficients') -> NormalForceCoefficients:
        bad = [k for k in d if k not in KINDS]
        if bad:
            raise ValueError(f'{where}: {bad[0]!r} is not a hull coefficient; known: '
                             f'{", ".join(KINDS)}')
        vals = {}
        for k, v in d.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f'{where}.{k} must be a finite number, got {v!r}')
            vals[k] = float(v)
        return cls(**vals)

    # ---- derivatives (thesis 2.6) --------------------------------------------------------

    def derivatives(self, rho: float, d: float, plane: str = 'vertical') -> dict[str, float]:
        """{term: value} of one plane (VERTICAL or HORIZONTAL terms), SI (module docstring)."""
        q = 0.5 * rho * math.pi * d * d / 4.0
        z = {'Z_uw': -q * self.C_N_alpha, 'Z_uq': -q * d * self.C_N_q,
             'M_uw': q * d * self.C_m_alpha, 'M_uq': q * d * d * self.C_m_q,
             'X_uu': -q * self.C_A0}
        if plane == 'vertical':
            return z
        if plane != 'horizontal':
            raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")
        out = {h: s * z[v] for h, (v, s) in MIRROR.items()}
        out['X_uu'] = z['X_uu']
        return out

    @classmethod
    def from_derivatives(cls, terms: dict, rho: float, d: float, plane: str = 'vertical'
                         ) -> NormalForceCoefficients:
        """The inverse of `derivatives` for one plane; `terms` needs that plane's names."""
        names = VERTICAL if plane == 'vertical' else HORIZONTAL
        if plane not in PLANES:
            raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")
        missing = [n for n in names if n not in terms]
        if missing:
            raise ValueError(f'{plane} plane needs {", ".join(missing)}')
        z = dict(terms) if plane == 'vertical' else {
            v: s * terms[h] for h, (v, s) in MIRROR.items()}
        q = 0.5 * rho * math.pi * d * d / 4.0
        return cls(C_N_alpha=-z['Z_uw'] / q, C_N_q=-z['Z_uq'] / (q * d),
                   C_m_alpha=z['M_uw'] / (q * d), C_m_q=z['M_uq'] / (q * d * d),
                   C_A0=-terms['X_uu'] / q)


@dataclass(frozen=True)
class LiftCoefficients:
    """The same five in the lift axes of the component's own flow (at alpha = 0):
    C_L_alpha = C_N_alpha - C_A0 (d/dalpha of C_N cos - C_A sin), C_L_q = C_N_q (the lift
    axes follow the flow at the reference point, which q does not turn), C_D0 = C_A0; the
    moment is the same vector in both systems."""
    C_L_alpha: float = 0.0
    C_L_q: float = 0.0
    C_m_alpha: float = 0.0
    C_m_q: float = 0.0
    C_D0: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def to_lift_axes(c: NormalForceCoefficients) -> LiftCoefficients:
    """Lift-axis coefficients at alpha = 0 of normal-force-axis ones (same reference)."""
    return LiftCoefficients(C_L_alpha=c.C_N_alpha - c.C_A0, C_L_q=c.C_N_q,
                            C_m_alpha=c.C_m_alpha, C_m_q=c.C_m_q, C_D0=c.C_A0)


def to_normal_force_axes(c: LiftCoefficients) -> NormalForceCoefficients:
    """The inverse of `to_lift_axes`."""
    return NormalForceCoefficients(C_N_alpha=c.C_L_alpha + c.C_D0, C_N_q=c.C_L_q,
                                   C_m_alpha=c.C_m_alpha, C_m_q=c.C_m_q, C_A0=c.C_D0)


def lift_axes_sum(parts: list[tuple[LiftCoefficients, float]]) -> LiftCoefficients:
    """Superposition done (wrongly) in the lift axes: each part's lift taken as the force
    across the axis and moved like a normal force, parts = [(coefficients about the part's
    point, dx of that point ahead of the common one in reference lengths)].

    Kept to show why the thesis moves to the normal-force axes: the result differs from the
    hull's own lift-axis coefficients by the parts' drag times their arms (C_m_alpha by
    -sum dx_i C_D0_i, C_L_q by +sum dx_i C_D0_i, ...), because each part's lift is across its
    own local flow.
    """
    total = NormalForceCoefficients()
    for c, dx in parts:
        as_normal = NormalForceCoefficients(C_N_alpha=c.C_L_alpha, C_N_q=c.C_L_q,
                                            C_m_alpha=c.C_m_alpha, C_m_q=c.C_m_q, C_A0=c.C_D0)
        total = total + as_normal.moved(dx)
    return LiftCoefficients(C_L_alpha=total.C_N_alpha, C_L_q=total.C_N_q,
                            C_m_alpha=total.C_m_alpha, C_m_q=total.C_m_q, C_D0=total.C_A0)
