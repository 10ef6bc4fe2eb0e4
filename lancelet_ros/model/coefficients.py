"""Empirical hydrodynamic coefficients from hull and fin geometry (thesis 2.5.1, 2.5.2).

Each function cites its source; all inputs SI. DESIGN.md appendix A has the formulas.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import Appendage, VehicleParams

# Hoerner's viscous body lift acts near the aft body; Prestero (2001) puts it at 0.65 l
# from the nose for REMUS, following Hoerner (Fluid-Dynamic Lift, 1985)
X_CP_FRACTION = 0.65


def skin_friction_ittc57(Re: float) -> float:
    """ITTC-57 model-ship correlation line, 0.075 / (log10 Re - 2)^2 (turbulent, Re > ~1e5)."""
    if not Re > 100.0:
        raise ValueError(f'Reynolds number must be > 100 for ITTC-57, got {Re!r}')
    return 0.075 / (math.log10(Re) - 2.0) ** 2


def reynolds(geom: HullGeometry, speed: float, kinematic_viscosity: float) -> float:
    """Length Reynolds number U l / nu."""
    return abs(speed) * geom.length / kinematic_viscosity


def axial_drag_coefficient(geom: HullGeometry, C_ss: float) -> float:
    """Myring's streamlined-hull drag on the frontal area (appendix A, Prestero 2001 eq. 3.7):

    C_d = C_ss pi (A_p / A_f) [1 + 60 (d/l)^3 + 0.0025 (l/d)].
    """
    ld = geom.fineness
    return (C_ss * math.pi * geom.planform_area / geom.frontal_area
            * (1.0 + 60.0 / ld**3 + 0.0025 * ld))


def fin_lift_slope(effective_aspect_ratio: float, a0: float = 0.9) -> float:
    """Low-aspect-ratio fin lift slope per rad, [1/(2 a0 pi) + 1/(pi AR_e)]^-1 (Hoerner)."""
    if not effective_aspect_ratio > 0:
        raise ValueError(f'effective aspect ratio must be > 0, got {effective_aspect_ratio!r}')
    return 1.0 / (1.0 / (2.0 * a0 * math.pi) + 1.0 / (math.pi * effective_aspect_ratio))


def body_lift_slope(geom: HullGeometry, per_deg_per_ld: float) -> float:
    """Hoerner's viscous body-lift slope C_ydbeta per rad, on d^2: c (l/d) per degree."""
    return per_deg_per_ld * geom.fineness * 180.0 / math.pi


def body_lift_centre(geom: HullGeometry, x_cp: float | None) -> float:
    """Body x of the body-lift centre of pressure, m: given, or 0.65 l aft of the nose."""
    if x_cp is not None:
        return float(x_cp)
    return geom.x_nose - X_CP_FRACTION * geom.length


@dataclass(frozen=True)
class Coefficients:
    """The empirical coefficients the damping model is built from."""
    trim_speed: float          # m/s, where C_ss (ITTC) and the derivatives are evaluated
    Re: float                  # length Reynolds number at trim
    C_ss: float                # skin friction used
    C_d: float                 # hull axial drag, frontal area
    X_uu_hull: float           # -1/2 rho A_f C_d, kg/m
    C_dc: float                # crossflow drag of a section
    C_ydbeta: float            # body lift per rad, on d^2
    x_cp: float                # body lift centre of pressure (forward motion), body x, m
    x_cp_reverse: float        # the same point mirrored about mid-hull, for backing up
    fin_C_Lalpha: tuple[float, ...]   # per fin, per rad


def empirical_coefficients(params: VehicleParams, geom: HullGeometry | None = None,
                           trim_speed: float | None = None) -> Coefficients:
    """All empirical coefficients of a vehicle at its trim speed (default hydro.trim_speed)."""
    geom = HullGeometry(params.hull) if geom is None else geom
    hy = params.hydro
    U = hy.trim_speed if trim_speed is None else float(trim_speed)
    if not U > 0:
        raise ValueError(f'trim speed must be > 0 m/s, got {U!r}')
    Re = reynolds(geom, U, params.fluid.kinematic_viscosity)
    C_ss = hy.C_ss if hy.C_ss is not None else skin_friction_ittc57(Re)
    C_d = axial_drag_coefficient(geom, C_ss)
    x_cp = body_lift_centre(geom, hy.x_cp)
    # backing up, the aft (downstream) body is the nose: mirror the point about mid-hull
    x_mid = 0.5 * (geom.x_nose + geom.x_tail)
    return Coefficients(
        trim_speed=U, Re=Re, C_ss=C_ss, C_d=C_d,
        X_uu_hull=-0.5 * params.fluid.density * geom.frontal_area * C_d,
        C_dc=hy.C_dc,
        C_ydbeta=body_lift_slope(geom, hy.C_ydbeta_per_deg_per_ld),
        x_cp=x_cp, x_cp_reverse=2.0 * x_mid - x_cp,
        fin_C_Lalpha=tuple(fin_lift_slope(a.effective_aspect_ratio) for a in params.appendages),
    )


def fin_chord_axis(fin: Appendage) -> np.ndarray:
    """Unit chord direction of the undeflected fin (normal x span, pointing forward)."""
    c = np.cross(fin.normal, fin.span_axis)
    return c if c[0] >= 0 else -c
