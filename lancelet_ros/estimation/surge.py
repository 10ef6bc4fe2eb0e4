"""Surge speed and acceleration from the commanded duties and the pitot: the attitude aiding.

The attitude filter takes the linear acceleration of the hull out of the accelerometer before
it corrects the tilt (estimation.complementary, "aiding"): u_dot + omega x v. The pitot alone
gives no usable u_dot (its derivative is mostly noise: over the bench manoeuvres the error of a
low-passed derivative was larger than u_dot itself), so u_dot comes from the surge model the
onboard software already has, driven by what it commands:

    s_i' = (duty_i - s_i) / time_constant_i        pump lag (exact for a duty held over dt)
    T_i = inflow_thrust(static_thrust(s_i), u_in)   the vehicle file's curve and jet inflow
    X = sum_i T_i d_i,x + (B - W) up_x              thrust along body x, net buoyancy
    m u_dot = X - c u |u|                           m = m - X_udot, c = -X_uu
                                                    (model.hydrodynamics.surge_mass_and_drag)

and the speed from `SurgeObserver` (signed: the model gives the sign, the pitot the magnitude
above its noise floor), the same observer the control loop's speed loop uses. Ignored: the sway,
heave and rotation couplings of the surge equation, and the free surface (at the surface the
model's u_dot is wrong; the filter's gate is what protects the tilt there).
"""
from __future__ import annotations

import math
from bisect import bisect_right

import numba
import numpy as np

from lancelet_ros.checks import non_negative, time_step
from lancelet_ros.model.hydrodynamics import surge_mass_and_drag
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.restoring import weight_and_buoyancy
from lancelet_ros.model.thrusters import curve_duty, inflow_coefficient


class SurgeObserver:
    """Signed surge speed through the water (m/s) from an unsigned pitot speed.

    Model: m u_dot = X - c u |u| (m = m - X_udot, c = -X_uu), driven by the surge force that
    acts over the step (the commanded one; the pumps' 0.15 s lag is left out). Where the pitot
    reads above `floor`, the model is pulled toward the pitot's magnitude with the model's own
    sign (time constant `tau`) and the output is that signed pitot reading, so a speed loop
    regulates the sensor without a model bias. Below the floor the output is the model, pulled
    down to the floor if it is faster (the reading still bounds a forward speed). The
    correction never changes the sign: only the force can push the speed through zero, and a
    zero reading (the wake of a hull going backwards) is taken for what it is, no information.
    While the force brakes a speed below twice the floor there is no correction at all: the
    model alone carries the speed through zero.
    """

    def __init__(self, mass: float, drag: float, floor: float = 0.15, tau: float = 0.3):
        for name, v in (('surge mass', mass), ('correction tau', tau)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be positive, got {v!r}')
        self.mass = float(mass)
        self.drag = non_negative('surge drag', drag)
        self.floor = non_negative('pitot floor', floor)
        self.tau = float(tau)
        self.reset()

    def reset(self, u: float = 0.0) -> None:
        self.u_model = float(u)
        self.u = float(u)

    def update(self, measured: float, X: float, dt: float) -> float:
        """Speed (m/s, signed) after dt (s) with force X (N) held, given the pitot speed."""
        dt = time_step(dt)
        u = self.u_model
        # semi-implicit drag: stable and sign-keeping for any dt
        u = (u + dt * X / self.mass) / (1.0 + dt * self.drag * abs(u) / self.mass)
        a = 1.0 - math.exp(-dt / self.tau)
        V = abs(measured) if math.isfinite(measured) else math.nan
        if X * u < 0.0 and abs(u) < 2.0 * self.floor:
            # braking near zero: the reading is no guide through the sign change (a pitot
            # backing up reads its bias, 0.2 m/s on the sensor chain), the force is
            self.u_model = self.u = u
            return u
        if V > self.floor:
            # a forward prior at exactly zero: a torpedo hull is normally going forward
            signed = math.copysign(V, u) if u != 0.0 else V
            u += a * (signed - u)
            self.u_model = u
            self.u = signed
            return signed
        if V <= self.floor and abs(u) > self.floor:
            # a low reading still says "not faster than the floor" (more drag than the
            # model's, at the surface say): the model may not hold a speed the pitot denies
            u += a * (math.copysign(self.floor, u) - u)
        self.u_model = self.u = u
        return u


class SurgeModel:
    """Signed surge speed u (m/s) and u_dot (m/s^2) from duties, pitot speed and attitude.

    `floor` (m/s) and `tau` (s) are SurgeObserver's pitot noise floor and correction time.
    """

    def __init__(self, params: VehicleParams, floor: float = 0.15, tau: float = 0.3,
                 jit: bool = True):
        self.mass, self.drag = surge_mass_and_drag(params)
        self.observer = SurgeObserver(self.mass, self.drag, floor, tau)
        W, B = weight_and_buoyancy(params)
        self.net_buoyancy = B - W                         # N, along the earth's up axis
        V = params.environment.supply_voltage
        rho = params.fluid.density
        # per thruster, as plain floats (a sample costs a few microseconds, not numpy calls):
        # (time constant, deadband, forward curve, reverse curve, scale, rho A, direction x)
        self._thr = []
        for t in params.thrusters:
            curves = tuple((t_c[:, 0].tolist(), t_c[:, 1].tolist())
                           for t_c in (t.curve_forward, t.curve_reverse))
            scale = t.gain * (V / t.nominal_voltage) ** 2
            self._thr.append((float(t.time_constant), float(t.deadband), curves, scale,
                              inflow_coefficient(t, rho), float(t.direction[0])))
        self.n = len(self._thr)
        self.level = [0.0] * self.n
        self.duty = [0.0] * self.n
        self.u = 0.0
        self.u_dot = 0.0
        self.force = 0.0
        self._lag_dt = math.nan
        self._lag: list = []
        # the same thrusters as arrays for the compiled sum (_surge_force_nb): state rows
        # level, duty, lag factor (-1: no lag); parameter rows deadband, scale, rho A,
        # direction x; curves (n, forward/reverse, duty/thrust, points) and their lengths
        self._jit = jit
        n = self.n
        k = max(len(c[0]) for *_a, curves, _s, _r, _d in self._thr for c in curves)
        self._st = np.zeros((3, n))
        self._par = np.array([[t[1], t[3], t[4], t[5]] for t in self._thr]).T.copy()
        self._cv = np.zeros((n, 2, 2, k))
        self._cn = np.zeros((n, 2), dtype=np.int64)
        for i, (*_a, curves, _s, _r, _d) in enumerate(self._thr):
            for j, (xs, ys) in enumerate(curves):
                self._cn[i, j] = len(xs)
                self._cv[i, j, 0, :len(xs)] = xs
                self._cv[i, j, 1, :len(ys)] = ys

    def set_duty(self, duty) -> None:
        """The latest commanded duties (one per thruster, fractions; clipped to [-1, 1])."""
        try:
            d = [float(x) for x in duty]
        except (TypeError, ValueError):
            d = []
        if len(d) != self.n or not all(math.isfinite(x) for x in d):
            raise ValueError(f'duty must be {self.n} finite values, got {duty!r}')
        self.duty = [min(max(x, -1.0), 1.0) for x in d]
        self._st[1] = self.duty

    def _thrust(self, i: int, s: float, u: float) -> float:
        """Thrust (N) of thruster i at lagged level s and surge speed u (m/s)."""
        _, db, curves, scale, rA, dx = self._thr[i]
        return _thrust(s, u, db, curves, scale, rA, dx)

    def update(self, pitot_speed: float, dt: float, up_x: float = 0.0) -> tuple[float, float]:
        """Advance dt (s) with the held duties: pitot speed (m/s, unsigned; NaN: none) and the
        x component of the earth's up axis in body axes (attitude) -> (u, u_dot)."""
        if not (dt > 0.0):
            return self.u, self.u_dot
        if dt != self._lag_dt:
            # pump lag over a held duty: exact, the same factor while dt does not change
            self._lag = [None if tc <= 0.0 else 1.0 - math.exp(-dt / tc)
                         for tc, *_rest in self._thr]
            self._lag_dt = dt
            self._st[2] = [-1.0 if k is None else k for k in self._lag]
        u = self.observer.u_model
        if self._jit:
            st = self._st
            X = _surge_force_nb(st, self._par, self._cv, self._cn, u)
            self.level = st[0].tolist()
        else:
            X = 0.0
            level, duty = self.level, self.duty
            for i, (_tc, db, curves, scale, rA, dx) in enumerate(self._thr):
                d, k = duty[i], self._lag[i]
                s = d if k is None else level[i] + k * (d - level[i])
                level[i] = s
                X += _thrust(s, u, db, curves, scale, rA, dx) * dx
        if math.isfinite(up_x):
            X += self.net_buoyancy * up_x
        self.force = X
        self.u = self.observer.update(pitot_speed, X, dt)
        um = self.observer.u_model
        self.u_dot = (X - self.drag * um * abs(um)) / self.mass
        return self.u, self.u_dot


def _surge_force_nb(st, par, cv, cn, u):
    """Sum of thrust along body x (N) after one lag step, in place on st (level row); the
    compiled form of SurgeModel.update's loop over `_thrust` (they agree to 1e-12)."""
    X = 0.0
    for i in range(st.shape[1]):
        d, k = st[1, i], st[2, i]
        s = d if k < 0.0 else st[0, i] + k * (d - st[0, i])
        st[0, i] = s
        db, scale, rA, dx = par[0, i], par[1, i], par[2, i], par[3, i]
        if abs(s) <= db:
            continue
        j = 0 if s > 0.0 else 1
        m = cn[i, j]
        xs, ys = cv[i, j, 0], cv[i, j, 1]
        c = xs[0] + (abs(s) - db) * (1.0 - xs[0]) / (1.0 - db)      # thrusters.curve_duty
        kk = 1
        while kk < m - 1 and xs[kk] <= c:                            # bisect_right, clamped
            kk += 1
        x0, x1 = xs[kk - 1], xs[kk]
        F0 = ys[kk - 1] + (ys[kk] - ys[kk - 1]) * min(max((c - x0) / (x1 - x0), 0.0), 1.0)
        F0 *= scale
        Vj = math.sqrt(F0 / rA)
        u_in = max((u if s > 0.0 else -u) * dx, 0.0)
        T = rA * Vj * max(Vj - u_in, 0.0)
        X += (T if s > 0.0 else -T) * dx
    return X


_surge_force_nb = numba.njit(cache=True)(_surge_force_nb)


def _thrust(s: float, u: float, db: float, curves: tuple, scale: float, rA: float,
            dx: float) -> float:
    """model.thrusters' static curve and jet inflow law in floats: level s, surge speed u."""
    if abs(s) <= db:
        return 0.0
    xs, ys = curves[0] if s > 0.0 else curves[1]
    c = curve_duty(abs(s), db, xs[0])
    k = min(max(bisect_right(xs, c), 1), len(xs) - 1)       # np.interp, clamped ends
    x0, x1 = xs[k - 1], xs[k]
    F0 = ys[k - 1] + (ys[k] - ys[k - 1]) * min(max((c - x0) / (x1 - x0), 0.0), 1.0)
    F0 *= scale
    # thrusters.inflow_thrust: the jet's momentum law with the inflow along its thrust
    Vj = math.sqrt(F0 / rA)
    u_in = max((u if s > 0.0 else -u) * dx, 0.0)
    T = rA * Vj * max(Vj - u_in, 0.0)
    return T if s > 0.0 else -T
