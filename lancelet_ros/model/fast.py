"""The fused derivative and RK4 step in numba (nopython, cached): the plant's fast path.

Same equations as `Vehicle.derivatives` (the clear numpy reference, which this must match to
1e-9). The model is handed over as a few flat float64 arrays so one kernel serves a single
vehicle and, per vehicle, the batch path (lancelet_ros.model.batch):

  Minv (6, 6)      (M_RB + M_A)^-1
  M_A (6, 6)       added mass (for C_A, inside the hydrodynamic kernel, and the current term)
  rb (RB_N,)       m, r_G, I_o (row major), W, B, drag_scale, current (ENU), see RB_* below
  thr (n, TH_N)    per thruster: position, direction, reaction torque, deadband, time constant,
                   gain, (V/V_nom)^2, nozzle area
  fin_max (n_fin,) saturation of the fin deflection inputs, rad
  cf, cr (n, K, 2) forward / reverse curves, padded; nf, nr (n,) their lengths
  rho              fluid density
  packed           the hydrodynamic model's arrays (HydroModel.packed)
"""
from __future__ import annotations

import numba as nb
import numpy as np

try:
    from lancelet_ros.model.hydrodynamics import hydro_wrench_nb
except ModuleNotFoundError as e:      # TEMPORARY: until hydrodynamics.py lands
    if e.name != 'lancelet_ros.model.hydrodynamics':
        raise
    from lancelet_ros.model._hydro_standin import hydro_wrench_nb

RB_M, RB_RG, RB_I, RB_W, RB_B, RB_DRAG, RB_CUR, RB_N = 0, 1, 4, 13, 14, 15, 16, 19
TH_POS, TH_DIR, TH_REACT, TH_DB, TH_TAU, TH_GAIN, TH_VS, TH_AREA, TH_N = 0, 3, 6, 7, 8, 9, 10, 11, 12
N_BASE = 13                       # position 3, quaternion 4, nu 6

# beyond these the state is not a vehicle any more: the integration has diverged
MAX_SPEED = 100.0                 # m/s
MAX_RATE = 1000.0                 # rad/s
MAX_DISTANCE = 1.0e6              # m


@nb.njit(cache=True)
def _interp(xq, curve, n):
    """np.interp(xq, curve[:n, 0], curve[:n, 1]) for a rising duty axis."""
    if xq <= curve[0, 0]:
        return curve[0, 1]
    if xq >= curve[n - 1, 0]:
        return curve[n - 1, 1]
    j = 1
    while curve[j, 0] < xq:
        j += 1
    x0, y0, x1, y1 = curve[j - 1, 0], curve[j - 1, 1], curve[j, 0], curve[j, 1]
    return (y1 - y0) / (x1 - x0) * (xq - x0) + y0


@nb.njit(cache=True)
def thrust_nb(level, u_in, th, cf, nf, cr, nr, rho):
    """One thruster's thrust (N) for its effective level and axial inflow (thrusters.py law)."""
    db = th[TH_DB]
    s = min(max(level, -1.0), 1.0)
    if abs(s) <= db:
        return 0.0
    if s > 0.0:
        c = cf[0, 0] + (s - db) * (1.0 - cf[0, 0]) / (1.0 - db)
        F = _interp(c, cf, nf)
        sign = 1.0
    else:
        c = cr[0, 0] + (-s - db) * (1.0 - cr[0, 0]) / (1.0 - db)
        F = _interp(c, cr, nr)
        sign = -1.0
    F *= th[TH_GAIN] * th[TH_VS]
    if F == 0.0:
        return 0.0
    rA = rho * th[TH_AREA]
    Vj = np.sqrt(F / rA)
    u = max(sign * u_in, 0.0)
    return sign * rA * Vj * max(Vj - u, 0.0)


@nb.njit(cache=True)
def derivatives_nb(x, u, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                   xdot, thrust, nu_r, nu_dot):
    """x_dot into `xdot`; also fills thrust (n,), nu_r (6,), nu_dot (6,). Returns nothing."""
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
    tau = np.zeros(6)
    for i in range(n_thr):
        th = thr[i]
        duty = min(max(u[i], -1.0), 1.0)
        if th[TH_TAU] > 0.0:
            level = x[N_BASE + i]
            xdot[N_BASE + i] = (duty - level) / th[TH_TAU]
        else:
            level = duty
            xdot[N_BASE + i] = 0.0
        px, py, pz = th[TH_POS], th[TH_POS + 1], th[TH_POS + 2]
        dx, dy, dz = th[TH_DIR], th[TH_DIR + 1], th[TH_DIR + 2]
        # local relative velocity v_r + omega x r_i along the thrust direction
        lx = nu_r[0] + q * pz - r * py
        ly = nu_r[1] + r * px - p * pz
        lz = nu_r[2] + p * py - q * px
        T = thrust_nb(level, dx * lx + dy * ly + dz * lz, th, cf[i], nf[i], cr[i], nr[i], rho)
        thrust[i] = T
        k = th[TH_REACT]
        tau[0] += T * dx
        tau[1] += T * dy
        tau[2] += T * dz
        tau[3] += T * (py * dz - pz * dy + k * dx)
        tau[4] += T * (pz * dx - px * dz + k * dy)
        tau[5] += T * (px * dy - py * dx + k * dz)

    # hydrodynamics (added-mass Coriolis, damping, lift, fins) at the saturated deflections
    delta = np.empty(n_fin)
    for j in range(n_fin):
        delta[j] = min(max(u[n_thr + j], -fin_max[j]), fin_max[j])
    tau_h = hydro_wrench_nb(nu_r, delta, M_A, rb[RB_DRAG], packed)

    # rigid-body Coriolis C_RB(nu) nu (Fossen eq. 3.57 times nu)
    m = rb[RB_M]
    gx, gy, gz = rb[RB_RG], rb[RB_RG + 1], rb[RB_RG + 2]
    I = rb[RB_I:RB_I + 9]
    Iw0 = I[0] * p + I[1] * q + I[2] * r
    Iw1 = I[3] * p + I[4] * q + I[5] * r
    Iw2 = I[6] * p + I[7] * q + I[8] * r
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

    # restoring g(q): up = R^T e_z; g = [(W - B) up; W r_G x up]
    W, Bu = rb[RB_W], rb[RB_B]
    ux, uy, uz = R20, R21, R22
    g0 = (W - Bu) * ux
    g1 = (W - Bu) * uy
    g2 = (W - Bu) * uz
    g3 = W * (gy * uz - gz * uy)
    g4 = W * (gz * ux - gx * uz)
    g5 = W * (gx * uy - gy * ux)

    # M_A acts on the relative acceleration: nu_r_dot = nu_dot + [omega x v_c; 0]
    oc0 = q * vcz - r * vcy
    oc1 = r * vcx - p * vcz
    oc2 = p * vcy - q * vcx

    rhs = np.empty(6)
    rhs[0] = tau[0] + tau_h[0] - C0 - g0
    rhs[1] = tau[1] + tau_h[1] - C1 - g1
    rhs[2] = tau[2] + tau_h[2] - C2 - g2
    rhs[3] = tau[3] + tau_h[3] - C3 - g3
    rhs[4] = tau[4] + tau_h[4] - C4 - g4
    rhs[5] = tau[5] + tau_h[5] - C5 - g5
    for i in range(6):
        rhs[i] -= M_A[i, 0] * oc0 + M_A[i, 1] * oc1 + M_A[i, 2] * oc2
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += Minv[i, j] * rhs[j]
        nu_dot[i] = acc
        xdot[7 + i] = acc


@nb.njit(cache=True)
def rk4_step_nb(x, u, dt, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed, x_new):
    """One RK4 step (zero-order-hold u) into x_new; q renormalised, lag-free levels = duty."""
    n = x.shape[0]
    n_thr = thr.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xt = np.empty(n)
    thrust = np.empty(n_thr)
    nu_r = np.empty(6)
    nu_dot = np.empty(6)
    derivatives_nb(x, u, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                   k1, thrust, nu_r, nu_dot)
    h2 = 0.5 * dt
    for i in range(n):
        xt[i] = x[i] + h2 * k1[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                   k2, thrust, nu_r, nu_dot)
    for i in range(n):
        xt[i] = x[i] + h2 * k2[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                   k3, thrust, nu_r, nu_dot)
    for i in range(n):
        xt[i] = x[i] + dt * k3[i]
    derivatives_nb(xt, u, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                   k4, thrust, nu_r, nu_dot)
    h6 = dt / 6.0
    for i in range(n):
        x_new[i] = x[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    qn = np.sqrt(x_new[3] ** 2 + x_new[4] ** 2 + x_new[5] ** 2 + x_new[6] ** 2)
    for i in range(3, 7):
        x_new[i] /= qn
    for i in range(n_thr):
        if thr[i, TH_TAU] <= 0.0:
            x_new[N_BASE + i] = min(max(u[i], -1.0), 1.0)


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def simulate_nb(x0, U, dt, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                X, NU_DOT, THRUST, NU_R):
    """RK4 over the rows of U (steps, n_u) into X (steps + 1, n) and the per-sample outputs.

    Returns -1 on success, else the index of the first sample whose input or state is bad
    (X holds the trajectory up to and including it).
    """
    steps = U.shape[0]
    xdot = np.empty(x0.shape[0])
    X[0] = x0
    for k in range(steps + 1):
        uk = U[min(k, steps - 1)]
        for j in range(uk.shape[0]):
            if not np.isfinite(uk[j]):
                return k
        if not state_ok_nb(X[k]):
            return k
        derivatives_nb(X[k], uk, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                       xdot, THRUST[k], NU_R[k], NU_DOT[k])
        if k < steps:
            rk4_step_nb(X[k], uk, dt, Minv, M_A, rb, thr, fin_max, cf, nf, cr, nr, rho, packed,
                        X[k + 1])
        else:
            break
    return -1
