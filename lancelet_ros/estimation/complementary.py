"""Quaternion complementary filter for the Lancelet's attitude (thesis 3.3.2).

Gyro integration corrected toward the tilt seen by the accelerometer and the heading seen by the
magnetometer, in the explicit complementary filter form of Mahony et al. (2008) on the
quaternion, body FLU -> ENU, scalar first:

    e_a = a_hat x v_hat,       v_hat = R^T e_z (estimated "up" in body axes), a_hat = a / |a|
    e_m = psi_err v_hat,       psi_err = angle from the horizontal part of R m to the reference
    omega = omega_gyro - b + k_a w_a e_a + k_m w_m e_m
    b_dot = -k_i (w_a e_a + w_m e_m),        q <- q (x) exp(omega dt / 2)

No Euler angle appears inside, so pitching in place to vertical (and through it) is regular.
The magnetometer corrects only the rotation about the earth vertical, so a magnetic error never
tilts the estimate. What is better than imu_tools' filter:
- aiding: the accelerometer reads the specific force a_CB - g (imu.specific_force), and a
  generic AHRS takes all of it for gravity. Given the speed through the water u (signed where
  the caller knows it), the depth rate and the surge acceleration u_dot (from the commanded
  thrust: estimation.surge), the CB's acceleration [u_dot, 0, 0] + omega x v is taken out of
  `a` first, so the gate and the tilt correction see gravity. v is the body velocity closest
  to [u', 0, 0] that matches the depth rate exactly (r . v = -depth_rate, r = v_hat; the
  correction along W r with W = diag(1, l^2, l^2), l = `lateral_speed_ratio`): level it is
  [u', 0, -depth_rate], nose up it takes its speed from the depth rate (as estimator_node's
  twist). u' = u^3 / (u^2 + `speed_floor`^2) shrinks a speed at the pitot's noise level (its
  rectified noise reads ~0.1 m/s at rest) toward 0. omega x v is the centripetal part (r u in
  a turn at speed, -q u while pitching); sway and heave accelerations are not modelled. Each
  aiding input is optional: without them the step is the unaided one (bit for bit); a NaN,
  infinite or implausible value is ignored and counted (`aiding_rejected`);
- linear acceleration gate: w_a falls from 1 to 0 as the apparent linear acceleration
  |a - g v_hat| / g rises from `acc_gate[0]` to `acc_gate[1]` (g units). Unlike a gate on
  |a| - g alone this sees accelerations at right angles to gravity (a surge when level), which
  barely change |a|. If the gate keeps rejecting for `recovery_time` s (the estimate itself may
  be wrong) it is overridden until the two agree again, as in Madgwick's revised AHRS;
- gyro bias: integral action (`ki`). Its learning time is about kp / ki for the tilt axes
  (25 s with the defaults), kp_mag / ki for the heading. Anti-windup: nothing is learnt until
  the estimate has first come within 0.05 rad of the references, its tilt within the gate's
  lower bound, and then for three time constants of the boosted proportional loop,
  3 / (startup_gain min(kp_acc, kp_mag)) (a large initial error, or TRIAD's error from one
  sample's noise, is removed by the proportional term, not stored as a false bias); after that the error fed to the integral is saturated at 0.05 rad, so learning
  never stops (a plain "learn only while the error is small" gate locks a wrong bias in as
  soon as the error it causes, b_err / k, exceeds the gate). Learning pauses while the
  references say nothing about the bias: the low-passed rate |omega - b| above
  `bias_max_rate` (a gyro's scale error, 0.2 % of a 6 rad/s tumble at the surface, then looks
  like a bias of 12 mrad/s), or | |a| / g - 1 | above the gate's lower bound (a broaching or
  falling hull: the heading the magnetometer gives through a tilt the accelerometer cannot
  check would teach the bias the tilt's error);
- start-up: initial attitude from one accelerometer + magnetometer sample (TRIAD, valid at any
  attitude), then `startup_gain` times kp_acc and kp_mag for `startup_time` s after the
  first alignment, moving or not (a proportional boost stores nothing), and ki times its
  square only while the vehicle is at rest: the low-passed (0.2 s) gyro rate |omega - b|
  under `rest_rate` and the low-passed apparent linear acceleration under the gate's lower
  bound (until the estimate has first been level to within that bound, | |a| - g |
  instead). The first sign of motion ends the integral's boost for good (`startup_active`).
  Why: the boosted integral learns within a second whatever the references say; a vehicle
  that starts its mission at once (dive from the surface, pitching at 0.3 rad/s while the
  hull settles in the water) would store that motion as a bias several times the true one.
Gains are rates (1/s, 1/s^2), so the behaviour does not depend on the sample rate. The
defaults were chosen as the peers' settings of `lancelet bench estimator` were: on other seeds
(1000..) than the bench's, pooled over the plant-flown trajectories.

`ComplementaryFilter.update` is the per-sample API (nodes); `update_batch` and
`complementary_batch` run the same step over arrays (benchmarks, offline trials), compiled with
numba when it is available.
"""
from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:          # pragma: no cover - numba is pinned in requirements.txt
    numba = None

# parameter tuple layout (floats, so one compiled kernel serves every setting)
(_P_KA, _P_KM, _P_KI, _P_G, _P_LO, _P_HI, _P_REC, _P_ST, _P_SG, _P_BL, _P_HX, _P_HY,
 _P_RR, _P_UF, _P_LR, _P_BR) = range(16)
_N_P = 16
_BIAS_ERROR_MAX = 0.05      # rad: alignment threshold, and saturation of the integrated error
_REST_TAU = 0.2             # s: low-pass of the rest detector's rate and |a| - g
MAX_AIDING_SPEED = 10.0     # m/s: a speed or depth rate beyond it is a bad input (ignored)
MAX_AIDING_ACCEL = 20.0     # m/s^2: likewise a surge acceleration (2 g)
# state tuple: qw qx qy qz bx by bz t_run t_rejected initialised,
#              rate_lp (rad/s) lin_lp (g) startup_over (0/1) aligned (0/1) levelled (0/1)
_N_STATE = 15


def _quat_from_matrix(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    # Shepperd's method: pick the largest of w, x, y, z to divide by
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    if r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        return (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    if r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        return (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
    return (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s


def _triad(ax, ay, az, mx, my, mz, hx, hy, use_mag):
    """Body -> ENU from the measured up (a) and field (m) and the field's horizontal heading."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    t1x, t1y, t1z = ax / n, ay / n, az / n
    # body second axis: up x m (horizontal, at right angles to the field); without a usable
    # magnetometer, any horizontal body direction (the heading is then arbitrary)
    c = 0.0
    if use_mag:
        cx, cy, cz = t1y * mz - t1z * my, t1z * mx - t1x * mz, t1x * my - t1y * mx
        c = math.sqrt(cx * cx + cy * cy + cz * cz)
    if c < 1e-6 * max(1e-30, math.sqrt(mx * mx + my * my + mz * mz)):
        # no heading: take the body axis least aligned with up, made horizontal
        if abs(t1x) < 0.9:
            cx, cy, cz = 0.0, -t1z, t1y          # up x e_x
        else:
            cx, cy, cz = t1z, 0.0, -t1x          # up x e_y
        c = math.sqrt(cx * cx + cy * cy + cz * cz)
        hx, hy = 0.0, 1.0
    t2x, t2y, t2z = cx / c, cy / c, cz / c
    t3x, t3y, t3z = t1y * t2z - t1z * t2y, t1z * t2x - t1x * t2z, t1x * t2y - t1y * t2x
    # earth: up, up x h_ref, and their cross product
    hn = math.sqrt(hx * hx + hy * hy)
    T2x, T2y = -hy / hn, hx / hn                 # e_z x [hx, hy, 0]
    T3x, T3y = -T2y, T2x                         # e_z x T2 (horizontal)
    # R = T1 t1^T + T2 t2^T + T3 t3^T with T1 = e_z
    r00 = T2x * t2x + T3x * t3x
    r01 = T2x * t2y + T3x * t3y
    r02 = T2x * t2z + T3x * t3z
    r10 = T2y * t2x + T3y * t3x
    r11 = T2y * t2y + T3y * t3y
    r12 = T2y * t2z + T3y * t3z
    r20, r21, r22 = t1x, t1y, t1z
    return _quat_from_matrix(r00, r01, r02, r10, r11, r12, r20, r21, r22)


def _step(s, gx, gy, gz, ax, ay, az, mx, my, mz, dt, u, d_rate, u_dot, p):
    """One filter step: state tuple s, measurements (rad/s, m/s^2, any field unit), dt (s);
    aiding u (m/s), d_rate (m/s, down), u_dot (m/s^2), each NaN when not given."""
    qw, qx, qy, qz, bx, by, bz, t_run, t_rej, init, w_lp, a_lp, st_over, aligned, levelled = s
    acc_ok = (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az)
              and ax * ax + ay * ay + az * az > 0.0)
    mag_ok = (math.isfinite(mx) and math.isfinite(my) and math.isfinite(mz)
              and mx * mx + my * my + mz * mz > 0.0)
    if init == 0.0:
        if not acc_ok:
            return s
        qw, qx, qy, qz = _triad(ax, ay, az, mx, my, mz, p[_P_HX], p[_P_HY], mag_ok)
        return (qw, qx, qy, qz, bx, by, bz, 0.0, 0.0, 1.0, w_lp, a_lp, st_over, aligned,
                levelled)
    if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
        gx, gy, gz = bx, by, bz                  # no gyro sample: hold the attitude
    if not (dt > 0.0):
        return s
    # estimated up in body axes: third row of R
    vx = 2.0 * (qx * qz - qw * qy)
    vy = 2.0 * (qy * qz + qw * qx)
    vz = 1.0 - 2.0 * (qx * qx + qy * qy)
    g = p[_P_G]
    if acc_ok and not (math.isnan(u) and math.isnan(u_dot)):
        # linear acceleration of the CB (module doc, "aiding"): u_dot + omega x v
        vbx = vby = vbz = 0.0
        if not math.isnan(u):
            uf = p[_P_UF]
            u2 = u * u
            vbx = u * u2 / (u2 + uf * uf) if u2 > 0.0 else 0.0
            if not math.isnan(d_rate):
                # [u, 0, 0] moved onto r . v = -d_rate along W r, W = diag(1, l^2, l^2)
                l2 = p[_P_LR] * p[_P_LR]
                c = (-d_rate - vx * vbx) / (vx * vx + l2 * (vy * vy + vz * vz))
                vbx, vby, vbz = vbx + vx * c, l2 * vy * c, l2 * vz * c
        ox, oy, oz = gx - bx, gy - by, gz - bz
        ax -= oy * vbz - oz * vby + (0.0 if math.isnan(u_dot) else u_dot)
        ay -= oz * vbx - ox * vbz
        az -= ox * vby - oy * vbx
        acc_ok = ax * ax + ay * ay + az * az > 0.0
    lin, an = 0.0, 1.0
    if acc_ok:
        an = math.sqrt(ax * ax + ay * ay + az * az)
        lx, ly, lz = ax - g * vx, ay - g * vy, az - g * vz
        lin = math.sqrt(lx * lx + ly * ly + lz * lz) / g      # apparent linear acceleration, g
    # rest detector (start-up only, module doc): low-passed |omega - b| and linear acceleration;
    # until the estimate has been levelled (tilt error under the gate's lower bound) it cannot
    # say what is linear acceleration, so | |a| - g | stands in for it
    k_lp = min(1.0, dt / _REST_TAU)
    rx_, ry_, rz_ = gx - bx, gy - by, gz - bz
    w_lp += k_lp * (math.sqrt(rx_ * rx_ + ry_ * ry_ + rz_ * rz_) - w_lp)
    if acc_ok:
        if levelled == 0.0 and lin < p[_P_LO]:
            levelled = 1.0
        a_lp += k_lp * ((lin if levelled != 0.0 else abs(an / g - 1.0)) - a_lp)
    if t_run >= p[_P_ST] or w_lp > p[_P_RR] or a_lp > p[_P_LO]:
        st_over = 1.0
    startup = st_over == 0.0
    # proportional boost for startup_time whatever the motion (it stores nothing), integral
    # boost only while at rest (module doc)
    early = startup or t_run < p[_P_ST]
    boost = p[_P_SG] if early else 1.0
    eax = eay = eaz = 0.0
    wa = 0.0
    if acc_ok:
        lo, hi = p[_P_LO], p[_P_HI]
        if lin <= lo:
            wa = 1.0
        elif lin < hi:
            wa = (hi - lin) / (hi - lo)
        if wa >= 1.0:
            t_rej = 0.0
        else:
            t_rej += dt
            if startup or t_rej > p[_P_REC]:
                wa = 1.0                           # recovery: the estimate may be the wrong one
        ux, uy, uz = ax / an, ay / an, az / an
        eax, eay, eaz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    emx = emy = emz = 0.0
    wm = 0.0
    if mag_ok:
        # field in earth axes: only its horizontal direction is used
        hx = ((1.0 - 2.0 * (qy * qy + qz * qz)) * mx + 2.0 * (qx * qy - qw * qz) * my
              + 2.0 * (qx * qz + qw * qy) * mz)
        hy = (2.0 * (qx * qy + qw * qz) * mx + (1.0 - 2.0 * (qx * qx + qz * qz)) * my
              + 2.0 * (qy * qz - qw * qx) * mz)
        hn = math.sqrt(hx * hx + hy * hy)
        if hn > 1e-3 * math.sqrt(mx * mx + my * my + mz * mz):
            rx, ry = p[_P_HX], p[_P_HY]
            # signed angle from the measured to the reference heading, about earth z
            psi = math.atan2(hx * ry - hy * rx, hx * rx + hy * ry)
            emx, emy, emz = psi * vx, psi * vy, psi * vz
            wm = 1.0
    # boosting ki by the square of the kp boost keeps the loop's damping ratio
    ka, km = p[_P_KA] * boost * wa, p[_P_KM] * boost * wm
    ki = p[_P_KI] * p[_P_SG] * p[_P_SG] if startup else p[_P_KI]
    ex = wa * eax + wm * emx
    ey = wa * eay + wm * emy
    ez = wa * eaz + wm * emz
    # anti-windup (module doc): wait for the first alignment, then saturate the error
    en = math.sqrt(ex * ex + ey * ey + ez * ez)
    if en < _BIAS_ERROR_MAX and levelled != 0.0:
        aligned = 1.0
    # the integral waits three time constants of the boosted proportional loop after the
    # first alignment: TRIAD's initial error is not evidence of a bias
    k_min = p[_P_SG] * min(p[_P_KA], p[_P_KM])
    settled = k_min <= 0.0 or t_run * k_min >= 3.0
    if (aligned != 0.0 and settled and w_lp <= p[_P_BR] and acc_ok
            and abs(an / g - 1.0) <= p[_P_LO]):
        sat = 1.0 if en <= _BIAS_ERROR_MAX else _BIAS_ERROR_MAX / en
        bl = p[_P_BL]
        bx = min(bl, max(-bl, bx - ki * sat * ex * dt))
        by = min(bl, max(-bl, by - ki * sat * ey * dt))
        bz = min(bl, max(-bl, bz - ki * sat * ez * dt))
    wx = gx - bx + ka * eax + km * emx
    wy = gy - by + ka * eay + km * emy
    wz = gz - bz + ka * eaz + km * emz
    # q <- q (x) exp(omega dt / 2): exact for a rate constant over the step
    hx_, hy_, hz_ = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt
    a = math.sqrt(hx_ * hx_ + hy_ * hy_ + hz_ * hz_)
    if a > 1e-8:
        c, k = math.cos(a), math.sin(a) / a
    else:
        c, k = 1.0 - 0.5 * a * a, 1.0 - a * a / 6.0
    dw, dx, dy, dz = c, k * hx_, k * hy_, k * hz_
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    # the start-up time counts from the first alignment, so a boosted integral that learnt
    # during a large initial transient has the whole start-up to unlearn it
    t_run = t_run + dt if aligned != 0.0 else 0.0
    return (nw / n, nx / n, ny / n, nz / n, bx, by, bz, t_run, t_rej, 1.0, w_lp, a_lp,
            st_over, aligned, levelled)


def _batch_py(s, gyro, accel, mag, dt, aid, p):
    """Reference loop over arrays (pure Python): the compiled `_batch` must agree with it.

    aid (N, 3): speed, depth rate, surge acceleration (NaN: not given)."""
    n = gyro.shape[0]
    q_out = np.empty((n, 4))
    b_out = np.empty((n, 3))
    for i in range(n):
        s = _step(s, gyro[i, 0], gyro[i, 1], gyro[i, 2], accel[i, 0], accel[i, 1], accel[i, 2],
                  mag[i, 0], mag[i, 1], mag[i, 2], dt[i], aid[i, 0], aid[i, 1], aid[i, 2], p)
        q_out[i] = s[0:4]
        b_out[i] = s[4:7]
    return s, q_out, b_out


if numba is not None:
    _jit = numba.njit(cache=True)
    # the helpers are compiled in place, so the Python `_step` (reference) and the compiled
    # one call the same initialisation code
    _quat_from_matrix = _jit(_quat_from_matrix)
    _triad = _jit(_triad)
    _step_jit = _jit(_step)

    @_jit
    def _batch(s, gyro, accel, mag, dt, aid, p):
        n = gyro.shape[0]
        q_out = np.empty((n, 4))
        b_out = np.empty((n, 3))
        for i in range(n):
            s = _step_jit(s, gyro[i, 0], gyro[i, 1], gyro[i, 2], accel[i, 0], accel[i, 1],
                          accel[i, 2], mag[i, 0], mag[i, 1], mag[i, 2], dt[i], aid[i, 0],
                          aid[i, 1], aid[i, 2], p)
            q_out[i, 0], q_out[i, 1], q_out[i, 2], q_out[i, 3] = s[0], s[1], s[2], s[3]
            b_out[i, 0], b_out[i, 1], b_out[i, 2] = s[4], s[5], s[6]
        return s, q_out, b_out
else:                        # pragma: no cover
    _step_jit = _step
    _batch = _batch_py


def _check(name: str, value: float, lo: float = 0.0, lo_open: bool = False,
           hi: float = math.inf) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(v) or v < lo or (lo_open and v == lo) or v > hi:
        lo_s = f'({lo}' if lo_open else f'[{lo}'
        raise ValueError(f'{name} must be finite and in {lo_s}, {hi}], got {value!r}')
    return v


class ComplementaryFilter:
    """Attitude (body FLU -> ENU quaternion, scalar first) from gyro, accelerometer, magnetometer.

    Gains: `kp_acc`, `kp_mag` (1/s), `ki` (1/s^2, bias); `acc_gate` = (lo, hi) in g;
    `recovery_time`, `startup_time` (s); `startup_gain` (factor); `rest_rate` (rad/s: above
    it the vehicle is moving and the integral's start-up boost ends); `bias_limit` (rad/s);
    `gravity` (m/s^2); `mag_reference`: the earth field (ENU), of which only the horizontal
    direction is used (default north); `bias_max_rate` (rad/s): no bias is learnt while the
    low-passed bias-corrected rate is above it. Aiding (module doc): `speed_floor` (m/s,
    the pitot's noise level: a speed u counts as u^3 / (u^2 + floor^2)),
    `lateral_speed_ratio` (prior standard deviation of the sway and heave speed over that of
    the given speed, for the body velocity that matches the depth rate).
    """

    def __init__(self, kp_acc: float = 2.0, kp_mag: float = 1.0, ki: float = 0.08,
                 acc_gate: tuple[float, float] = (0.0075, 0.015), recovery_time: float = 10.0,
                 startup_time: float = 3.0, startup_gain: float = 5.0,
                 rest_rate: float = 0.2, bias_limit: float = 0.1, gravity: float = 9.81,
                 mag_reference: np.ndarray | None = None, q0: np.ndarray | None = None,
                 speed_floor: float = 0.15,
                 lateral_speed_ratio: float = 1.0, bias_max_rate: float = 0.1,
                 jit: bool = True):
        self._p = [0.0] * _N_P
        self.set_gains(kp_acc, kp_mag, ki)
        self.set_acc_gate(*acc_gate)
        self.recovery_time = recovery_time
        self.set_startup(startup_time, startup_gain, rest_rate)
        self.bias_limit = bias_limit
        self.gravity = gravity
        self.set_mag_reference([0.0, 1.0, 0.0] if mag_reference is None else mag_reference)
        self.speed_floor = speed_floor
        self.lateral_speed_ratio = lateral_speed_ratio
        self.bias_max_rate = bias_max_rate
        self._use_jit = jit and numba is not None
        self.aiding_rejected = 0
        self.reset(q0)

    # -- settings (each rejects a bad value with a message naming it) --
    def set_gains(self, kp_acc: float, kp_mag: float, ki: float) -> None:
        # all checked before any is set, so a rejected call changes nothing
        ka, km, ki = _check('kp_acc', kp_acc), _check('kp_mag', kp_mag), _check('ki', ki)
        self._p[_P_KA], self._p[_P_KM], self._p[_P_KI] = ka, km, ki

    def set_acc_gate(self, lo: float, hi: float) -> None:
        lo = _check('acc_gate lower bound', lo)
        hi = _check('acc_gate upper bound', hi, lo=lo, lo_open=True)
        self._p[_P_LO], self._p[_P_HI] = lo, hi

    def set_startup(self, startup_time: float, startup_gain: float,
                    rest_rate: float | None = None) -> None:
        st, sg = _check('startup_time', startup_time), _check('startup_gain', startup_gain, lo=1.0)
        rr = self._p[_P_RR] if rest_rate is None else _check('rest_rate', rest_rate,
                                                              lo_open=True)
        self._p[_P_ST], self._p[_P_SG], self._p[_P_RR] = st, sg, rr

    def set_mag_reference(self, B_enu: np.ndarray) -> None:
        B = np.asarray(B_enu, dtype=float)
        if B.shape != (3,) or not np.all(np.isfinite(B)) or math.hypot(B[0], B[1]) == 0.0:
            raise ValueError(f'mag_reference must be a finite ENU vector with a horizontal '
                             f'part, got {B_enu!r}')
        h = math.hypot(B[0], B[1])
        self._p[_P_HX], self._p[_P_HY] = B[0] / h, B[1] / h

    @property
    def kp_acc(self) -> float:
        return self._p[_P_KA]

    @property
    def kp_mag(self) -> float:
        return self._p[_P_KM]

    @property
    def ki(self) -> float:
        return self._p[_P_KI]

    @property
    def acc_gate(self) -> tuple[float, float]:
        return self._p[_P_LO], self._p[_P_HI]

    @property
    def rest_rate(self) -> float:
        return self._p[_P_RR]

    @property
    def startup_active(self) -> bool:
        """True during the at-rest start-up (boosted bias learning: initialised, at rest,
        within startup_time); the proportional boost may outlast it (module doc)."""
        return self.initialised and self._s[12] == 0.0

    @property
    def recovery_time(self) -> float:
        return self._p[_P_REC]

    @recovery_time.setter
    def recovery_time(self, value: float) -> None:
        self._p[_P_REC] = _check('recovery_time', value)

    @property
    def bias_limit(self) -> float:
        return self._p[_P_BL]

    @bias_limit.setter
    def bias_limit(self, value: float) -> None:
        self._p[_P_BL] = _check('bias_limit', value, lo_open=True)

    @property
    def gravity(self) -> float:
        return self._p[_P_G]

    @gravity.setter
    def gravity(self, value: float) -> None:
        self._p[_P_G] = _check('gravity', value, lo_open=True)

    @property
    def speed_floor(self) -> float:
        return self._p[_P_UF]

    @speed_floor.setter
    def speed_floor(self, value: float) -> None:
        self._p[_P_UF] = _check('speed_floor', value)

    @property
    def lateral_speed_ratio(self) -> float:
        return self._p[_P_LR]

    @lateral_speed_ratio.setter
    def lateral_speed_ratio(self, value: float) -> None:
        self._p[_P_LR] = _check('lateral_speed_ratio', value, lo_open=True)

    @property
    def bias_max_rate(self) -> float:
        return self._p[_P_BR]

    @bias_max_rate.setter
    def bias_max_rate(self, value: float) -> None:
        self._p[_P_BR] = _check('bias_max_rate', value, lo_open=True)

    # -- state --
    def reset(self, q0: np.ndarray | None = None, bias: np.ndarray | None = None) -> None:
        """Forget the estimate; with q0 (unit, [w, x, y, z]) start from it instead of TRIAD."""
        b = np.zeros(3) if bias is None else np.asarray(bias, dtype=float)
        if b.shape != (3,) or not np.all(np.isfinite(b)):
            raise ValueError(f'bias must be 3 finite rad/s values, got {bias!r}')
        if q0 is None:
            self._s = (1.0, 0.0, 0.0, 0.0, *map(float, b), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                       0.0)
            return
        q = np.asarray(q0, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1) > 1e-6:
            raise ValueError(f'q0 must be a unit quaternion [w, x, y, z], got {q0!r}')
        self._s = (*map(float, q), *map(float, b), 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def initialised(self) -> bool:
        return self._s[9] != 0.0

    @property
    def q(self) -> np.ndarray:
        """Current attitude, body -> ENU, [w, x, y, z]."""
        return np.array(self._s[:4])

    def up_in_body(self) -> tuple[float, float, float]:
        """The earth's up axis in body axes (the third row of R) of the current estimate."""
        qw, qx, qy, qz = self._s[0], self._s[1], self._s[2], self._s[3]
        return (2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx),
                1.0 - 2.0 * (qx * qx + qy * qy))

    @property
    def bias(self) -> np.ndarray:
        """Current gyro bias estimate, rad/s."""
        return np.array(self._s[4:7])

    @property
    def accel_rejected(self) -> bool:
        """True while the linear-acceleration gate is (partly) rejecting the accelerometer."""
        return self._s[8] > 0.0

    def _aid(self, value: float | None, limit: float) -> float:
        """An aiding value for the kernel: NaN when not given; a non-finite or implausible one
        (beyond `limit`) is ignored (NaN) and counted in `aiding_rejected`."""
        if value is None:
            return math.nan
        v = float(value)
        if math.isfinite(v) and abs(v) <= limit:
            return v
        self.aiding_rejected += 1
        return math.nan

    def update(self, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None,
               dt: float, speed: float | None = None, depth_rate: float | None = None,
               surge_accel: float | None = None) -> np.ndarray:
        """One sample: gyro (rad/s), accel (m/s^2), mag (any unit or None), dt (s) -> q.

        Aiding (module doc), each optional: `speed` (m/s) through the water along body x,
        signed where the caller knows the sign; `depth_rate` (m/s, positive down);
        `surge_accel` u_dot (m/s^2, e.g. from the commanded thrust). Without them the step is
        the unaided one; a NaN, infinite or implausible value (|speed|, |depth_rate| >
        MAX_AIDING_SPEED, |surge_accel| > MAX_AIDING_ACCEL) is ignored and counted in
        `aiding_rejected`.
        """
        g = np.asarray(gyro, dtype=float)
        a = np.asarray(accel, dtype=float)
        m = np.full(3, np.nan) if mag is None else np.asarray(mag, dtype=float)
        for name, v in (('gyro', g), ('accel', a), ('mag', m)):
            if v.shape != (3,):
                raise ValueError(f'{name} must have shape (3,), got {v.shape}')
        self.update_floats(g.tolist(), a.tolist(), m.tolist(), dt, speed, depth_rate,
                           surge_accel)
        return self.q

    def update_floats(self, gyro: tuple, accel: tuple, mag: tuple | None, dt: float,
                      speed: float | None = None, depth_rate: float | None = None,
                      surge_accel: float | None = None) -> tuple[float, float, float, float]:
        """`update` for three floats each (a node's per-sample path: no arrays) -> q (w, x, y,
        z) as floats; `bias_floats` is the bias after it."""
        if len(gyro) != 3 or len(accel) != 3 or (mag is not None and len(mag) != 3):
            raise ValueError(f'gyro, accel and mag must have 3 values each, got {gyro!r}, '
                             f'{accel!r}, {mag!r}')
        mx, my, mz = (math.nan,) * 3 if mag is None else mag
        u = self._aid(speed, MAX_AIDING_SPEED)
        w = self._aid(depth_rate, MAX_AIDING_SPEED)
        ud = self._aid(surge_accel, MAX_AIDING_ACCEL)
        step = _step_jit if self._use_jit else _step
        s = self._s = step(self._s, float(gyro[0]), float(gyro[1]), float(gyro[2]),
                           float(accel[0]), float(accel[1]), float(accel[2]), float(mx),
                           float(my), float(mz), float(dt), u, w, ud, tuple(self._p))
        return s[0], s[1], s[2], s[3]

    @property
    def bias_floats(self) -> tuple[float, float, float]:
        """The gyro bias estimate (rad/s) as floats."""
        return self._s[4], self._s[5], self._s[6]

    def update_batch(self, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None,
                     dt: float | np.ndarray, speed: np.ndarray | None = None,
                     depth_rate: np.ndarray | None = None,
                     surge_accel: np.ndarray | None = None) -> np.ndarray:
        """N samples at once (NaN rows in mag: no magnetometer sample) -> q (N, 4).

        Same step as `update`, continued from the current state; the aiding arrays (N,) are
        optional, their bad entries ignored and counted as `update` does. The bias after each
        sample is kept in `bias_history` (N, 3).
        """
        g = np.ascontiguousarray(gyro, dtype=float)
        n = g.shape[0] if g.ndim == 2 else -1
        a = np.ascontiguousarray(accel, dtype=float)
        m = np.full((max(n, 0), 3), np.nan) if mag is None else np.ascontiguousarray(
            mag, dtype=float)
        for name, v in (('gyro', g), ('accel', a), ('mag', m)):
            if v.shape != (n, 3):
                raise ValueError(f'{name} must have shape (N, 3) like gyro, got {v.shape}')
        d = np.broadcast_to(np.asarray(dt, dtype=float), (n,)).copy()
        aid = np.full((max(n, 0), 3), np.nan)
        for j, (name, x, limit) in enumerate((('speed', speed, MAX_AIDING_SPEED),
                                              ('depth_rate', depth_rate, MAX_AIDING_SPEED),
                                              ('surge_accel', surge_accel, MAX_AIDING_ACCEL))):
            if x is None:
                continue
            x = np.asarray(x, dtype=float)
            if x.shape != (n,):
                raise ValueError(f'{name} must have shape (N,) like gyro, got {x.shape}')
            ok = np.isfinite(x) & (np.abs(x) <= limit)
            self.aiding_rejected += int(n - np.count_nonzero(ok))
            aid[ok, j] = x[ok]
        run = _batch if self._use_jit else _batch_py
        self._s, q, b = run(self._s, g, a, m, d, aid, tuple(self._p))
        self.bias_history = b
        return q


def initial_attitude(accel: np.ndarray, mag: np.ndarray | None,
                     mag_reference: np.ndarray = (0.0, 1.0, 0.0)) -> np.ndarray:
    """Body -> ENU quaternion from one accelerometer and magnetometer sample (TRIAD), any
    attitude; without mag the heading is arbitrary."""
    a = np.asarray(accel, dtype=float)
    m = np.full(3, np.nan) if mag is None else np.asarray(mag, dtype=float)
    B = np.asarray(mag_reference, dtype=float)
    h = math.hypot(B[0], B[1])
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not np.any(a):
        raise ValueError(f'accel must be 3 finite values, not all zero, got {accel!r}')
    if h == 0.0:
        raise ValueError(f'mag_reference must have a horizontal part, got {mag_reference!r}')
    use_mag = bool(np.all(np.isfinite(m)) and np.any(m))
    return np.array(_triad(a[0], a[1], a[2], m[0], m[1], m[2], B[0] / h, B[1] / h, use_mag))


def complementary_batch(gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None,
                        dt: float | np.ndarray, q0: np.ndarray | None = None,
                        speed: np.ndarray | None = None, depth_rate: np.ndarray | None = None,
                        surge_accel: np.ndarray | None = None,
                        **settings) -> tuple[np.ndarray, np.ndarray]:
    """Run a fresh filter over arrays: -> (q (N, 4) body -> ENU, gyro bias (N, 3) rad/s)."""
    f = ComplementaryFilter(q0=q0, **settings)
    q = f.update_batch(gyro, accel, mag, dt, speed, depth_rate, surge_accel)
    return q, f.bias_history
