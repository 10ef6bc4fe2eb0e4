"""Jet drives and propellers: duty -> thrust law, motor lag, allocation matrix, inverse curve.

The law (agreed in the model API, DESIGN.md 3.1.2 and appendix A):
  s_dot = (clip(duty, -1, 1) - s) / time_constant        first-order motor + pump lag
  F0(s) = 0 for |s| <= deadband, else the measured curve (forward for s > 0, reverse for s < 0,
          negative thrust) with its duty axis [d0, 1] remapped onto [deadband, 1],
          times gain, times (V_supply / V_nom)^2
  inflow, jets, by momentum: F0 = rho A_n V_j^2 at rest; T = rho A_n V_j (V_j - u_in), u_in
          the axial inflow along the thrust, floored at 0; the reduction never reverses it.
  inflow, propellers: K_T linear in the advance ratio J = u_in / (n D), zero at J0. At a fixed
          level n ~ sqrt(F0), so T = F0 (1 - u_in / V0) with V0 = V_max sqrt(|F0| / F_max):
          V_max = `zero_thrust_speed` (full duty, F_max = the forward curve's last thrust).
          That is T = F0 - sqrt(F0 F_max) u_in / V_max, the momentum law's form with
          rho A -> F_max / V_max^2 (`inflow_coefficient`), so both share one code path.
The thruster pushes T * direction at position, plus reaction_torque * T about direction.
"""
from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Sequence

import numpy as np

from lancelet_ros.model import fast
from lancelet_ros.model.params import Thruster, VehicleParams


def allocation_matrix(thrusters: Sequence[Thruster]) -> np.ndarray:
    """B (6, n): tau = B T, columns [d_i; r_i x d_i + k_i d_i] (k_i reaction torque per N)."""
    B = np.zeros((6, len(thrusters)))
    for i, t in enumerate(thrusters):
        B[:3, i] = t.direction
    r = np.array([t.position for t in thrusters], dtype=float).T
    k = np.array([t.reaction_torque for t in thrusters], dtype=float)
    B[3:] = np.cross(r, B[:3], axis=0) + k * B[:3]          # all columns in one call
    return B


def curve_duty(s_abs: float, deadband: float, d0: float) -> float:
    """The curve's duty for a commanded |s| > deadband: [deadband, 1] maps onto [d0, 1]."""
    return d0 + (s_abs - deadband) * (1.0 - d0) / (1.0 - deadband)


def static_thrust(t: Thruster, s: float, supply_voltage: float) -> float:
    """F0 (N) at zero inflow for the lagged level s (duty fraction, clipped to [-1, 1])."""
    s = min(max(float(s), -1.0), 1.0)
    if abs(s) <= t.deadband:
        return 0.0
    curve = t.curve_forward if s > 0.0 else t.curve_reverse
    c = curve_duty(abs(s), t.deadband, curve[0, 0])
    F = float(np.interp(c, curve[:, 0], curve[:, 1])) * t.gain
    F *= (supply_voltage / t.nominal_voltage) ** 2
    return F if s > 0.0 else -F


def inflow_thrust(F0: float, u_in: float, rho: float, nozzle_area: float) -> float:
    """T (N) from the static thrust F0 and the axial inflow u_in (m/s along +direction).

    Momentum theory: V_j = sqrt(|F0| / (rho A_n)), T = rho A_n V_j (V_j - u_in'), where u_in' is
    the inflow along the thrust's own sense floored at 0, and the result keeps the sign of F0.
    """
    if F0 == 0.0:
        return 0.0
    sign = 1.0 if F0 > 0.0 else -1.0
    Vj = np.sqrt(abs(F0) / (rho * nozzle_area))
    u = max(sign * u_in, 0.0)
    return sign * rho * nozzle_area * Vj * max(Vj - u, 0.0)


def inflow_coefficient(t: Thruster, rho: float) -> float:
    """rho A (kg/m) of the inflow law T = F0 - sqrt(rho A |F0|) u_in (for |F0| >= that loss).

    Jets: rho times the nozzle area (momentum theory); propellers: F_max / V_max^2 with
    V_max = zero_thrust_speed (K_T linear in J, see the module docstring).
    """
    if t.type == 'propeller':
        return t.max_thrust / t.zero_thrust_speed**2
    return rho * t.nozzle_area


def axial_inflow(t: Thruster, nu_r: np.ndarray) -> float:
    """Water velocity relative to the thruster along its direction (m/s), from nu_r (6,)."""
    v = nu_r[:3] + np.cross(nu_r[3:], t.position)
    return float(np.dot(t.direction, v))


class ThrusterSet:
    """The vehicle's thrusters: lag, thrust from lagged levels, allocation, inverse curve."""

    def __init__(self, params: VehicleParams):
        self.thrusters = tuple(params.thrusters)
        self.n = len(self.thrusters)
        self.rho = params.fluid.density
        self.supply_voltage = params.environment.supply_voltage
        self.time_constant = np.array([t.time_constant for t in self.thrusters])
        self.rA = np.array([inflow_coefficient(t, self.rho) for t in self.thrusters])
        self._packed: tuple | None = None

    # what only the per-sample models use is built on first use: an identification builds a
    # set per parameter set and hands the batch kernel its packed arrays alone
    @functools.cached_property
    def B(self) -> np.ndarray:
        """The allocation matrix (allocation_matrix)."""
        return allocation_matrix(self.thrusters)

    @functools.cached_property
    def _inverse(self) -> list[tuple]:
        """duty_for_thrust's constants per thruster: rho A, the voltage-scaled gain, the dead
        band, and per direction the curve's duties, thrusts and scaled reach, as floats."""
        out = []
        for t, rA in zip(self.thrusters, self.rA.tolist()):
            scale = t.gain * (self.supply_voltage / t.nominal_voltage) ** 2
            out.append((rA, scale, float(t.deadband), *(
                (c[:, 0].tolist(), c[:, 1].tolist(), float(c[-1, 1] * scale))
                for c in (t.curve_forward, t.curve_reverse))))
        return out

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The thrusters as the numba kernels' arrays (lancelet_ros.model.fast): thr
        (n, TH_N), curves (n, 2, K, 3) (duty, thrust, slope to the next point) and n_curve
        (n, 2), built once (every vehicle sharing this set holds them: nothing writes them;
        numba would compile another kernel for arrays flagged read-only)."""
        if self._packed is None:
            ths = self.thrusters
            thr = np.zeros((len(ths), fast.TH_N))
            K = max(max(len(t.curve_forward), len(t.curve_reverse)) for t in ths)
            curves = np.zeros((len(ths), 2, K, 3))
            n_curve = np.zeros((len(ths), 2), dtype=np.int64)
            for i, (t, rA) in enumerate(zip(ths, self.rA)):
                thr[i, fast.TH_POS:fast.TH_POS + 3] = t.position
                thr[i, fast.TH_DIR:fast.TH_DIR + 3] = t.direction
                thr[i, fast.TH_REACT] = t.reaction_torque
                thr[i, fast.TH_DB] = t.deadband
                thr[i, fast.TH_TAU] = t.time_constant
                thr[i, fast.TH_GAIN] = t.gain
                thr[i, fast.TH_VS] = (self.supply_voltage / t.nominal_voltage) ** 2
                thr[i, fast.TH_RA] = rA
                for side, c in enumerate((t.curve_forward, t.curve_reverse)):
                    n = len(c)
                    n_curve[i, side] = n
                    curves[i, side, :n, :2] = c
                    step = c[1:] - c[:-1]           # np.diff's numbers, without its checks
                    curves[i, side, :n - 1, 2] = step[:, 1] / step[:, 0]
                    thr[i, fast.TH_KF + side] = (1.0 - c[0, 0]) / (1.0 - t.deadband)
            self._packed = (thr, curves, n_curve)
        return self._packed

    def level_rate(self, duty: np.ndarray, s: np.ndarray) -> np.ndarray:
        """s_dot (n,), 1/s; zero for a thruster without lag (its level is the duty itself)."""
        target = np.clip(duty, -1.0, 1.0)
        out = np.zeros(self.n)
        lag = self.time_constant > 0.0
        out[lag] = (target[lag] - s[lag]) / self.time_constant[lag]
        return out

    def effective_level(self, duty: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The level the thrust follows: the lagged state, or the clipped duty without lag."""
        return np.where(self.time_constant > 0.0, s, np.clip(duty, -1.0, 1.0))

    def thrust(self, level: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
        """T (n,), N, for the effective levels and the velocity relative to the water nu_r."""
        out = np.zeros(self.n)
        for i, t in enumerate(self.thrusters):
            F0 = static_thrust(t, level[i], self.supply_voltage)
            out[i] = inflow_thrust(F0, axial_inflow(t, nu_r), 1.0, self.rA[i])
        return out

    def wrench(self, T: np.ndarray) -> np.ndarray:
        """tau_thr (6,) = B T."""
        return self.B @ T

    def duty_for_thrust(self, T: np.ndarray, u_in: np.ndarray | float = 0.0) -> np.ndarray:
        """Inverse law: the steady duty (n,) that gives thrust T (N) at axial inflow u_in (m/s).

        Saturates at +-1 when T is beyond reach; T = 0 gives duty 0. Within a flat part of the
        curve the smallest duty is returned.
        """
        if not (type(T) is list and len(T) == self.n):
            T = np.broadcast_to(np.asarray(T, dtype=float), (self.n,)).tolist()
        if not (type(u_in) is list and len(u_in) == self.n):
            u_in = np.broadcast_to(np.asarray(u_in, dtype=float), (self.n,)).tolist()
        if not all(map(math.isfinite, T)) or not all(map(math.isfinite, u_in)):
            raise ValueError(f'thrust and inflow must be finite, got {T}, {u_in}')
        out = [0.0] * self.n
        # in floats (the curves as lists, built once): the same arithmetic as on the arrays
        for i, (rA, scale, deadband, forward, reverse) in enumerate(self._inverse):
            Ti = T[i]
            if Ti == 0.0:
                continue
            sign = 1.0 if Ti > 0.0 else -1.0
            # invert T = rho A V_j (V_j - u) for V_j, then F0 = rho A V_j^2
            u = max(sign * u_in[i], 0.0)
            Vj = 0.5 * (u + math.sqrt(u * u + 4.0 * abs(Ti) / rA))
            F0 = rA * Vj * Vj
            duty, thrust, reach = forward if sign > 0.0 else reverse
            if scale <= 0.0 or F0 >= reach:
                c = duty[-1]                     # beyond reach: saturate at the curve's end
            else:
                c = _invert_monotone_lists(duty, thrust, F0 / scale)
            d0 = duty[0]
            out[i] = sign * (deadband + (c - d0) * (1.0 - deadband) / (1.0 - d0))
        return np.array(out)


def pump_readings(params: VehicleParams, level: np.ndarray, max_speed_rpm: float,
                  efficiency: float) -> tuple[np.ndarray, np.ndarray]:
    """(speed [rpm], current [A]) per jet at the lagged thruster levels (duty fractions).

    DC motor: speed proportional to the applied voltage level * V_supply, zero inside the
    deadband (the pump does not turn); scaled so that full duty at the nominal voltage gives
    `max_speed_rpm` (the model's (V / V_nom)^2 thrust law is this speed squared). Current:
    the jet's kinetic power flux 0.5 F0 V_j (F0 = rho A_n V_j^2, the static thrust) divided by
    `efficiency` and the supply voltage; both signed with the level (reverse runs backwards).
    """
    V = params.environment.supply_voltage
    rho = params.fluid.density
    speed = np.zeros(len(params.thrusters))
    current = np.zeros(len(params.thrusters))
    for i, t in enumerate(params.thrusters):
        s = float(np.clip(level[i], -1.0, 1.0))
        if abs(s) <= t.deadband:
            continue
        speed[i] = max_speed_rpm * s * V / t.nominal_voltage
        F0 = abs(static_thrust(t, s, V))
        Vj = math.sqrt(F0 / (rho * t.nozzle_area))
        current[i] = math.copysign(0.5 * F0 * Vj / (efficiency * V), s)
    return speed, current


def _interp(x: float, xp: list[float], fp: list[float]) -> float:
    """np.interp of one x in floats, the same arithmetic (numpy's compiled_base.c)."""
    if math.isnan(x):
        return x
    if x > xp[-1]:
        return fp[-1]
    if x < xp[0]:
        return fp[0]
    j = bisect.bisect_right(xp, x) - 1          # xp[j] <= x < xp[j + 1]
    if j == len(xp) - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    y = slope * (x - xp[j]) + fp[j]
    if math.isnan(y):
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(y) and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


class PumpReadings:
    """`pump_readings` for a caller that asks every few milliseconds (the plant node): the
    thrusters' curves as float lists, built once, and the same arithmetic in floats, so the
    speeds and currents are the same numbers bit for bit (tested)."""

    def __init__(self, params: VehicleParams, max_speed_rpm: float, efficiency: float):
        self.V = params.environment.supply_voltage
        self.rho = params.fluid.density
        self.max_speed_rpm, self.efficiency = max_speed_rpm, efficiency
        self._jets = []
        for t in params.thrusters:
            curves = tuple((float(c[0, 0]), c[:, 0].tolist(), c[:, 1].tolist())
                           for c in (t.curve_forward, t.curve_reverse))
            self._jets.append((t.deadband, t.nominal_voltage, t.gain, t.nozzle_area, curves))

    def __call__(self, level) -> tuple[list[float], list[float]]:
        """(speed [rpm], current [A]) per jet at the lagged levels (a sequence of floats)."""
        V, rho = self.V, self.rho
        speeds, currents = [], []
        for (deadband, v_nom, gain, area, curves), s in zip(self._jets, level):
            s = min(max(float(s), -1.0), 1.0)
            if abs(s) <= deadband:
                speeds.append(0.0)
                currents.append(0.0)
                continue
            speeds.append(self.max_speed_rpm * s * V / v_nom)
            # static_thrust(t, s, V), its sign dropped
            d0, xp, fp = curves[0] if s > 0.0 else curves[1]
            c = d0 + (abs(s) - deadband) * (1.0 - d0) / (1.0 - deadband)
            F0 = abs(_interp(c, xp, fp) * gain * (V / v_nom) ** 2)
            Vj = math.sqrt(F0 / (rho * area))
            currents.append(math.copysign(0.5 * F0 * Vj / (self.efficiency * V), s))
        return speeds, currents


def _invert_monotone_lists(duty: list[float], thrust: list[float], F: float) -> float:
    """`_invert_monotone` on the curve's columns as lists (the same arithmetic)."""
    if F <= thrust[0]:
        return duty[0]
    j = bisect.bisect_left(thrust, F)                 # thrust[j-1] < F <= thrust[j]
    f = (F - thrust[j - 1]) / (thrust[j] - thrust[j - 1])
    return duty[j - 1] + f * (duty[j] - duty[j - 1])


def _invert_monotone(curve: np.ndarray, F: float) -> float:
    """Smallest curve duty whose thrust reaches F (curve thrust non-decreasing)."""
    duty, thrust = curve[:, 0], curve[:, 1]
    if F <= thrust[0]:
        return float(duty[0])
    j = int(np.searchsorted(thrust, F, side='left'))   # thrust[j-1] < F <= thrust[j]
    f = (F - thrust[j - 1]) / (thrust[j] - thrust[j - 1])
    return float(duty[j - 1] + f * (duty[j] - duty[j - 1]))
