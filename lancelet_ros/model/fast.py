"""The fused derivative and RK4 step in numba (nopython, cached): the plant's fast path.

Same equations as `Vehicle.derivatives` (the clear numpy reference, which this must match to
1e-9). The model is handed over as a few flat float64 arrays so one kernel serves a single
vehicle and, per vehicle, the batch path (lancelet_ros.model.batch):

  Minv (6, 6)      (M_RB + M_A)^-1
  M_A (6, 6)       added mass (for C_A, inside the hydrodynamic kernel, and the current term)
  rb (RB_N,)       m, r_G, I_o (row major), W, B, drag_scale, current (ENU), the CB height
                   below which the free surface is skipped, a lumped vehicle's height (0 for a
                   hull), and the coefficient terms' vector (lancelet_ros.model.terms: a
                   lumped vehicle's damping, `coefficients:` overrides) with a flag that it is
                   not all zero, see RB_* below
  thr (n, TH_N)    per thruster: position, direction, reaction torque, deadband, time constant,
                   gain, (V/V_nom)^2, rho A of the inflow law (thrusters.inflow_coefficient),
                   and per curve the duty remap factor
                   (1 - d0) / (1 - deadband)
  fin_max (n_fin,) saturation of the fin deflection inputs, rad
  curves (n, 2, K, 3) forward [0] and reverse [1] curves: duty, thrust, slope to the next
                   point; padded to K; n_curve (n, 2) their lengths
  packed           the hydrodynamic model's arrays (HydroModel.packed; empty arrays for a
                   lumped vehicle, lumped.LumpedModel.packed)

error_model='numpy': a float division by zero gives inf/nan (caught by `state_ok_nb` as a
diverged state) instead of a Python exception check at every division.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from lancelet_ros.model.hydrodynamics import (
    damping_wrench_add_nb,
    hydro_wrench_into_nb,
    surface_nb,
)
from lancelet_ros.model.terms import N_DAMPING

RB_M, RB_RG, RB_I, RB_W, RB_B, RB_DRAG, RB_CUR = 0, 1, 4, 13, 14, 15, 16
RB_ZDEEP, RB_H, RB_HAS_COEF, RB_COEF = 19, 20, 21, 22
RB_N = RB_COEF + N_DAMPING
TH_POS, TH_DIR, TH_REACT, TH_DB, TH_TAU, TH_GAIN, TH_VS, TH_RA = 0, 3, 6, 7, 8, 9, 10, 11
TH_KF = 12
TH_N = 14                         # TH_KF + 1 is the reverse curve's factor
N_BASE = 13                       # position 3, quaternion 4, nu 6

# beyond these the state is not a vehicle any more: the integration has diverged
MAX_SPEED = 100.0                 # m/s
MAX_RATE = 1000.0                 # rad/s
MAX_DISTANCE = 1.0e6              # m


@nb.njit(cache=True, error_model='numpy')
def derivatives_nb(x, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                   xdot, thrust, nu_r, nu_dot, delta, ws):
    """x_dot into `xdot`; also fills thrust (n,), nu_r (6,), nu_dot (6,), delta (n_fin,);
    ws (6 + n_strips,) is scratch (hydrodynamic wrench, strips' submerged fractions).

    Allocates nothing itself (the batch path runs it millions of times a second).
    """
    # two compiled copies: the deep one has no free-surface code at all (it halves the cost)
    if x[2] > rb[RB_ZDEEP]:
        _derivatives(x, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                     xdot, thrust, nu_r, nu_dot, delta, ws, True)
    else:
        _derivatives(x, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                     xdot, thrust, nu_r, nu_dot, delta, ws, False)


@nb.njit(cache=True, error_model='numpy', inline='always')
def _derivatives(x, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                 xdot, thrust, nu_r, nu_dot, delta, ws, near_surface):
    """derivatives_nb; near_surface False (a constant at each call) leaves the surface out."""
    n_thr = thr.shape[0]
    n_fin = fin_max.shape[0]
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    qn = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
    R00 = 1.0 - 2.0 * (b * b + c * c)
    R01 = 2.0 * (a * b - w * c)
    R02 = 2.0 * (a * c + w * b)
    R10 = 2.0 * (a * b + w * c)
    R11 = 1.0 - 2.0 * (a * a + c * c)
    R12 = 2.0 * (b * c - w * a)
    R20 = 2.0 * (a * c - w * b)
    R21 = 2.0 * (b * c + w * a)
    R22 = 1.0 - 2.0 * (a * a + b * b)
    uu, vv, ww, p, q, r = x[7], x[8], x[9], x[10], x[11], x[12]

    # kinematics: position rate in ENU, q_dot = 1/2 q (x) [0, omega]
    xdot[0] = R00 * uu + R01 * vv + R02 * ww
    xdot[1] = R10 * uu + R11 * vv + R12 * ww
    xdot[2] = R20 * uu + R21 * vv + R22 * ww
    xdot[3] = 0.5 * (-qx * p - qy * q - qz * r)
    xdot[4] = 0.5 * (qw * p + qy * r - qz * q)
    xdot[5] = 0.5 * (qw * q - qx * r + qz * p)
    xdot[6] = 0.5 * (qw * r + qx * q - qy * p)

    # current in body axes (R^T v_c) and velocity relative to the water
    cx, cy, cz = rb[RB_CUR], rb[RB_CUR + 1], rb[RB_CUR + 2]
    vcx = R00 * cx + R10 * cy + R20 * cz
    vcy = R01 * cx + R11 * cy + R21 * cz
    vcz = R02 * cx + R12 * cy + R22 * cz
    nu_r[0] = uu - vcx
    nu_r[1] = vv - vcy
    nu_r[2] = ww - vcz
    nu_r[3] = p
    nu_r[4] = q
    nu_r[5] = r

    # thrusters: lagged level, thrust with inflow, wrench B T
    t0 = t1 = t2 = t3 = t4 = t5 = 0.0
    for i in range(n_thr):
        duty = min(max(u[i], -1.0), 1.0)
        tau_i = thr[i, TH_TAU]
        if tau_i > 0.0:
            level = x[N_BASE + i]
            xdot[N_BASE + i] = (duty - level) / tau_i
        else:
            level = duty
            xdot[N_BASE + i] = 0.0
        px, py, pz = thr[i, TH_POS], thr[i, TH_POS + 1], thr[i, TH_POS + 2]
        dx, dy, dz = thr[i, TH_DIR], thr[i, TH_DIR + 1], thr[i, TH_DIR + 2]
        # local relative velocity v_r + omega x r_i along the thrust direction
        lx = nu_r[0] + q * pz - r * py
        ly = nu_r[1] + r * px - p * pz
        lz = nu_r[2] + p * py - q * px
        # static thrust from the curve (duty axis [d0, 1] remapped onto [deadband, 1]), then
        # momentum inflow: T = rho A V_j (V_j - u_in) with F0 = rho A V_j^2 (written out here:
        # a call per thruster costs more than its arithmetic)
        u_in = dx * lx + dy * ly + dz * lz
        db = thr[i, TH_DB]
        T = 0.0
        if abs(level) > db:
            side, sign = (0, 1.0) if level > 0.0 else (1, -1.0)
            n_pts = n_curve[i, side]
            d0 = curves[i, side, 0, 0]
            c_duty = d0 + (min(abs(level), 1.0) - db) * thr[i, TH_KF + side]
            if c_duty >= curves[i, side, n_pts - 1, 0]:
                F = curves[i, side, n_pts - 1, 1]
            else:
                j = 1
                while curves[i, side, j, 0] < c_duty:
                    j += 1
                F = (curves[i, side, j - 1, 1]
                     + curves[i, side, j - 1, 2] * (c_duty - curves[i, side, j - 1, 0]))
            F *= thr[i, TH_GAIN] * thr[i, TH_VS]
            if F > 0.0:
                rA = thr[i, TH_RA]
                Vj = np.sqrt(F / rA)
                T = sign * rA * Vj * max(Vj - max(sign * u_in, 0.0), 0.0)
        thrust[i] = T
        k = thr[i, TH_REACT]
        t0 += T * dx
        t1 += T * dy
        t2 += T * dz
        t3 += T * (py * dz - pz * dy + k * dx)
        t4 += T * (pz * dx - px * dz + k * dy)
        t5 += T * (px * dy - py * dx + k * dz)

    # hydrodynamics (added-mass Coriolis, damping, lift, fins) at the saturated deflections
    for j in range(n_fin):
        delta[j] = min(max(u[n_thr + j], -fin_max[j]), fin_max[j])
    # free surface: submerged fractions, buoyancy lost and its moment, wave radiation
    ux, uy, uz = R20, R21, R22
    f = ws[6:]
    if near_surface and rb[RB_H] > 0.0:
        # lumped vehicle: a level prism of height h, buoyancy of its submerged part at the CB
        h = rb[RB_H]
        surfaced, wet, arm, Fs, Fx = True, min(max((0.5 * h - x[2]) / h, 0.0), 1.0), 0.0, 0.0, 0.0
    elif near_surface:
        surfaced, wet, arm, Fs, Fx = surface_nb(x[2], ux, uy, uz, nu_r, packed[5], f)
    else:
        surfaced, wet, arm, Fs, Fx = False, 1.0, 0.0, 0.0, 0.0
    tau_h = ws[:6]
    hydro_wrench_into_nb(nu_r, delta, M_A, rb[RB_DRAG], packed, f, wet, surfaced, tau_h)
    # coefficient terms: a lumped vehicle's damping, the file's `coefficients:` overrides
    if rb[RB_HAS_COEF] != 0.0:
        damping_wrench_add_nb(rb[RB_COEF:], nu_r, rb[RB_DRAG], tau_h)

    # rigid-body Coriolis C_RB(nu) nu (Fossen eq. 3.57 times nu)
    m = rb[RB_M]
    gx, gy, gz = rb[RB_RG], rb[RB_RG + 1], rb[RB_RG + 2]
    o = RB_I
    Iw0 = rb[o] * p + rb[o + 1] * q + rb[o + 2] * r
    Iw1 = rb[o + 3] * p + rb[o + 4] * q + rb[o + 5] * r
    Iw2 = rb[o + 6] * p + rb[o + 7] * q + rb[o + 8] * r
    wv0 = q * ww - r * vv                      # omega x v
    wv1 = r * uu - p * ww
    wv2 = p * vv - q * uu
    wg0 = q * gz - r * gy                      # omega x r_G
    wg1 = r * gx - p * gz
    wg2 = p * gy - q * gx
    C0 = m * (wv0 + q * wg2 - r * wg1)
    C1 = m * (wv1 + r * wg0 - p * wg2)
    C2 = m * (wv2 + p * wg1 - q * wg0)
    C3 = m * (gy * wv2 - gz * wv1) + (q * Iw2 - r * Iw1)
    C4 = m * (gz * wv0 - gx * wv2) + (r * Iw0 - p * Iw2)
    C5 = m * (gx * wv1 - gy * wv0) + (p * Iw1 - q * Iw0)

    # restoring g(q): up = R^T e_z; g = [(W - B wet) up; W r_G x up - B arm e_x x up]
    W, Bu = rb[RB_W], rb[RB_B]
    Bw = Bu * wet if surfaced else Bu
    g0 = (W - Bw) * ux
    g1 = (W - Bw) * uy
    g2 = (W - Bw) * uz
    g3 = W * (gy * uz - gz * uy)
    g4 = W * (gz * ux - gx * uz)
    g5 = W * (gx * uy - gy * ux)
    if surfaced:
        mb = Bu * arm
        g4 += mb * uz
        g5 -= mb * uy
        # wave radiation (damping, so scaled with drag_scale) along up at the strips
        ds = rb[RB_DRAG]
        tau_h[0] += ds * Fs * ux
        tau_h[1] += ds * Fs * uy
        tau_h[2] += ds * Fs * uz
        tau_h[4] -= ds * Fx * uz
        tau_h[5] += ds * Fx * uy

    # M_A acts on the relative acceleration: nu_r_dot = nu_dot + [omega x v_c; 0]
    oc0 = q * vcz - r * vcy
    oc1 = r * vcx - p * vcz
    oc2 = p * vcy - q * vcx

    r0 = t0 + tau_h[0] - C0 - g0 - (M_A[0, 0] * oc0 + M_A[0, 1] * oc1 + M_A[0, 2] * oc2)
    r1 = t1 + tau_h[1] - C1 - g1 - (M_A[1, 0] * oc0 + M_A[1, 1] * oc1 + M_A[1, 2] * oc2)
    r2 = t2 + tau_h[2] - C2 - g2 - (M_A[2, 0] * oc0 + M_A[2, 1] * oc1 + M_A[2, 2] * oc2)
    r3 = t3 + tau_h[3] - C3 - g3 - (M_A[3, 0] * oc0 + M_A[3, 1] * oc1 + M_A[3, 2] * oc2)
    r4 = t4 + tau_h[4] - C4 - g4 - (M_A[4, 0] * oc0 + M_A[4, 1] * oc1 + M_A[4, 2] * oc2)
    r5 = t5 + tau_h[5] - C5 - g5 - (M_A[5, 0] * oc0 + M_A[5, 1] * oc1 + M_A[5, 2] * oc2)
    for i in range(6):
        acc = (Minv[i, 0] * r0 + Minv[i, 1] * r1 + Minv[i, 2] * r2 + Minv[i, 3] * r3
               + Minv[i, 4] * r4 + Minv[i, 5] * r5)
        nu_dot[i] = acc
        xdot[7 + i] = acc


@nb.njit(cache=True, error_model='numpy')
def nu_dot_rows_nb(X, U, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed, out):
    """out[i] = nu_dot (6,) at state X[i] under input U[i], for every row."""
    xdot = np.empty(X.shape[1])
    thrust, nu_r, nu_dot = np.empty(thr.shape[0]), np.empty(6), np.empty(6)
    delta, ws = np.empty(fin_max.shape[0]), np.empty(6 + packed[0].shape[0])
    for i in range(X.shape[0]):
        derivatives_nb(X[i], U[i], Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                       xdot, thrust, nu_r, nu_dot, delta, ws)
        out[i] = nu_dot


@nb.njit(cache=True, error_model='numpy')
def workspace(n_state, n_thr, n_fin, n_strip):
    """Scratch arrays for rk4_step_nb: (K (5, n_state), thrust, nu_r, nu_dot, delta, ws)."""
    return (np.empty((5, n_state)), np.empty(n_thr), np.empty(6), np.empty(6),
            np.empty(n_fin), np.empty(6 + n_strip))


@nb.njit(cache=True, error_model='numpy')
def rk4_step_nb(x, u, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed, x_new,
                K, thrust, nu_r, nu_dot, delta, ws):
    """One RK4 step (zero-order-hold u) into x_new; q renormalised, lag-free levels = duty.

    K (5, n), thrust, nu_r, nu_dot, delta, ws: scratch from `workspace` (overwritten).
    """
    derivatives_nb(x, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                   K[0], thrust, nu_r, nu_dot, delta, ws)
    rk4_finish_nb(x, u, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed, x_new,
                  K, thrust, nu_r, nu_dot, delta, ws)


@nb.njit(cache=True, error_model='numpy')
def rk4_finish_nb(x, u, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed, x_new,
                  K, thrust, nu_r, nu_dot, delta, ws):
    """rk4_step_nb with k1 = f(x, u) already in K[0] (simulate_nb logs it at each sample)."""
    n = x.shape[0]
    n_thr = thr.shape[0]
    k1, k2, k3, k4, xt = K[0], K[1], K[2], K[3], K[4]
    h2 = 0.5 * dt
    for i in range(n):
        xt[i] = x[i] + h2 * k1[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                   k2, thrust, nu_r, nu_dot, delta, ws)
    for i in range(n):
        xt[i] = x[i] + h2 * k2[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                   k3, thrust, nu_r, nu_dot, delta, ws)
    for i in range(n):
        xt[i] = x[i] + dt * k3[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                   k4, thrust, nu_r, nu_dot, delta, ws)
    h6 = dt / 6.0
    for i in range(n):
        x_new[i] = x[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    qn = np.sqrt(x_new[3] ** 2 + x_new[4] ** 2 + x_new[5] ** 2 + x_new[6] ** 2)
    for i in range(3, 7):
        x_new[i] /= qn
    for i in range(n_thr):
        if thr[i, TH_TAU] <= 0.0:
            x_new[N_BASE + i] = min(max(u[i], -1.0), 1.0)


@nb.njit(cache=True, error_model='numpy')
def state_ok_nb(x):
    """False for a non-finite or diverged state."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    if abs(x[0]) > MAX_DISTANCE or abs(x[1]) > MAX_DISTANCE or abs(x[2]) > MAX_DISTANCE:
        return False
    if np.sqrt(x[7] ** 2 + x[8] ** 2 + x[9] ** 2) > MAX_SPEED:
        return False
    return np.sqrt(x[10] ** 2 + x[11] ** 2 + x[12] ** 2) <= MAX_RATE


@nb.njit(cache=True, error_model='numpy')
def simulate_nb(x0, U, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                X, NU_DOT, THRUST, NU_R):
    """RK4 over the rows of U (steps, n_u) into X (steps + 1, n) and the per-sample outputs.

    Returns -1 on success, else the index of the first sample whose input or state is bad
    (X holds the trajectory up to and including it).
    """
    steps = U.shape[0]
    K, thrust, nu_r, nu_dot, delta, ws = workspace(x0.shape[0], thr.shape[0],
                                                   fin_max.shape[0], packed[0].shape[0])
    X[0] = x0
    for k in range(steps + 1):
        uk = U[min(k, steps - 1)]
        for j in range(uk.shape[0]):
            if not np.isfinite(uk[j]):
                return k
        if not state_ok_nb(X[k]):
            return k
        # k1 of the step from X[k] is the derivative logged at X[k]
        derivatives_nb(X[k], uk, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                       K[0], THRUST[k], NU_R[k], NU_DOT[k], delta, ws)
        if k < steps:
            rk4_finish_nb(X[k], uk, dt, Minv, M_A, rb, thr, fin_max, curves, n_curve, packed,
                          X[k + 1], K, thrust, nu_r, nu_dot, delta, ws)
        else:
            break
    return -1
