"""Surge speed and acceleration from the commanded duties and the pitot: the attitude aiding.

The attitude filter takes the linear acceleration of the hull out of the accelerometer before
it corrects the tilt (estimation.complementary, "aiding"): u_dot + omega x v. The pitot alone
gives no usable u_dot (its derivative is mostly noise: over the bench manoeuvres the error of a
low-passed derivative was larger than u_dot itself), so u_dot comes from the surge model the
onboard software already has, driven by what it commands:

    s_i' = (duty_i - s_i) / time_constant_i        pump lag (exact for a duty held over dt)
    T_i = inflow_thrust(static_thrust(s_i), u_in)   the vehicle file's curve and jet inflow
    X = sum_i T_i d_i,x + (B - W) up_x              thrust along body x, net buoyancy
    m u_dot = X - c u |u|                           m = m - X_udot, c = -X_uu (surge_config)

and the speed from control's `SurgeObserver` (signed: the model gives the sign, the pitot the
magnitude above its noise floor), the same observer the speed loop uses. Ignored: the sway,
heave and rotation couplings of the surge equation, and the free surface (at the surface the
model's u_dot is wrong; the filter's gate is what protects the tilt there).
"""
from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from lancelet_ros.control.controllers import SurgeObserver
from lancelet_ros.control.main_control import surge_config
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.restoring import weight_and_buoyancy
from lancelet_ros.model.thrusters import curve_duty, inflow_coefficient


class SurgeModel:
    """Signed surge speed u (m/s) and u_dot (m/s^2) from duties, pitot speed and attitude.

    `floor` (m/s) and `tau` (s) are SurgeObserver's pitot noise floor and correction time.
    """

    def __init__(self, params: VehicleParams, floor: float = 0.15, tau: float = 0.3):
        cfg = surge_config(params)
        self.mass, self.drag = cfg.surge_mass, cfg.surge_drag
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

    def set_duty(self, duty) -> None:
        """The latest commanded duties (one per thruster, fractions; clipped to [-1, 1])."""
        d = np.asarray(duty, dtype=float).ravel()
        if d.shape != (self.n,) or not np.all(np.isfinite(d)):
            raise ValueError(f'duty must be {self.n} finite values, got {duty!r}')
        self.duty = np.clip(d, -1.0, 1.0).tolist()

    def _thrust(self, i: int, s: float, u: float) -> float:
        _, db, curves, scale, rA, dx = self._thr[i]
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

    def update(self, pitot_speed: float, dt: float, up_x: float = 0.0) -> tuple[float, float]:
        """Advance dt (s) with the held duties: pitot speed (m/s, unsigned; NaN: none) and the
        x component of the earth's up axis in body axes (attitude) -> (u, u_dot)."""
        if not (dt > 0.0):
            return self.u, self.u_dot
        u = self.observer.u_model
        X = 0.0
        for i, (tc, *_rest, dx) in enumerate(self._thr):
            d = self.duty[i]
            s = self.level[i]
            s = d if tc <= 0.0 else s + (1.0 - math.exp(-dt / tc)) * (d - s)
            self.level[i] = s
            X += self._thrust(i, s, u) * dx
        if math.isfinite(up_x):
            X += self.net_buoyancy * up_x
        self.force = X
        self.u = self.observer.update(pitot_speed, X, dt)
        um = self.observer.u_model
        self.u_dot = (X - self.drag * um * abs(um)) / self.mass
        return self.u, self.u_dot
