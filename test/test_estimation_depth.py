"""Depth Kalman filter (spike rejection, ramp tracking, NaN, port offset) and pitot speed."""
import numpy as np
import pytest
import yaml

from lancelet_ros.estimation.depth import DepthFilter, PitotSpeed
from lancelet_ros.model import quaternion as Q
from lancelet_ros.paths import vehicle_path

P_ATM, RHO, G = 101325.0, 1000.0, 9.81
RATE = 50.0


@pytest.fixture(scope='module')
def vehicle():
    with open(vehicle_path('lancelet_4jet')) as f:
        return yaml.safe_load(f)


def pressures(depth, seed=0, sigma=21.2):
    """Static pressure of a port at the CB, with the port's datasheet white noise (Pa)."""
    rng = np.random.default_rng(seed)
    return P_ATM + RHO * G * depth + rng.normal(0.0, sigma, depth.size)


def make(vehicle, **kw):
    spec = dict(vehicle['sensors']['static_port'], position=[0.0, 0.0, 0.0])
    return DepthFilter.from_spec(spec, vehicle['environment'], vehicle['fluid'], **kw)


def test_tracks_a_ramp_in_depth_and_its_rate(vehicle):
    t = np.arange(0.0, 40.0, 1.0 / RATE)
    depth = 0.5 + np.clip(0.2 * (t - 5.0), 0.0, 4.0)     # dive at 0.2 m/s from 5 s to 25 s
    out = make(vehicle).filter(t, pressures(depth))
    steady = (t > 10.0) & (t < 25.0)
    assert np.max(np.abs(out[steady, 0] - depth[steady])) < 0.02     # 2 cm
    assert np.max(np.abs(out[steady, 1] - 0.2)) < 0.05                # 5 cm/s
    assert np.max(np.abs(out[t > 32.0, 1])) < 0.05                    # stopped again


def test_a_single_spike_is_rejected_and_counted(vehicle):
    t = np.arange(0.0, 20.0, 1.0 / RATE)
    depth = np.full(t.size, 1.0)
    p = pressures(depth, seed=1)
    p[500] = np.nan
    missing = make(vehicle).filter(t, p)                # the same run with that sample lost
    p[500] = P_ATM + RHO * G * 1.5                      # half a metre spike, one sample
    f = make(vehicle)
    out = f.filter(t, p)
    assert f.rejected == 1
    # a rejected spike leaves exactly what a lost sample leaves: it did not pass through
    np.testing.assert_allclose(out, missing, atol=1e-12)
    assert np.max(np.abs(out[:, 0] - 1.0)) < 0.01


def test_a_real_step_is_followed_after_the_gate_gives_up(vehicle):
    t = np.arange(0.0, 20.0, 1.0 / RATE)
    depth = np.where(t < 10.0, 1.0, 1.5)               # e.g. a sensor re-zeroed
    f = make(vehicle, max_rejections=10)
    out = f.filter(t, pressures(depth, seed=2))
    assert f.rejected >= 10
    assert abs(out[-1, 0] - 1.5) < 0.02


def test_a_jump_at_the_second_sample_does_not_run_away(vehicle):
    # the first sample before the attitude is known reads the port 3.5 cm off the CB
    t = np.arange(0.0, 4.0, 1.0 / RATE)
    depth = np.full(t.size, 1.0)
    p = pressures(depth, seed=3)
    p[0] -= RHO * G * 0.035
    out = make(vehicle).filter(t, p)
    assert np.max(np.abs(out[:, 0] - 1.0)) < 0.05         # never further off than the jump
    assert np.max(np.abs(out[t > 2.0, 0] - 1.0)) < 0.01   # and back on the truth within 2 s


def test_nan_samples_are_skipped(vehicle):
    t = np.arange(0.0, 10.0, 1.0 / RATE)
    p = pressures(np.full(t.size, 2.0), seed=3)
    p[100:110] = np.nan
    f = make(vehicle)
    out = f.filter(t, p)
    assert f.nan_skipped == 10 and np.all(np.isfinite(out))
    assert abs(out[-1, 0] - 2.0) < 0.01


def test_port_offset_is_removed_with_the_attitude():
    r_port = np.array([0.10, 0.0, 0.035])
    q = Q.from_euler(0.0, -np.pi / 2, 0.0)              # vertical, nose up: port 10 cm above CB
    port_depth = 1.0 - Q.rotate(q, r_port)[2]
    f = DepthFilter(P_ATM, RHO, G, r_port)
    assert f.measured_depth(P_ATM + RHO * G * port_depth, q) == pytest.approx(1.0, abs=1e-12)
    assert f.measured_depth(P_ATM + RHO * G * port_depth) == pytest.approx(0.9, abs=1e-9)


@pytest.mark.parametrize('kw,match', [({'rho': -1.0}, 'rho'), ({'gate': 0.0}, 'gate'),
                                      ({'sigma_p': float('nan')}, 'sigma_p'),
                                      ({'max_rejections': 0}, 'max_rejections')])
def test_bad_settings_raise_naming_them(kw, match):
    args = {'p_atm': P_ATM, 'rho': RHO, 'gravity': G, **kw}
    with pytest.raises(ValueError, match=match):
        DepthFilter(**args)


def test_pitot_speed_with_port_heights_and_smoothing():
    r_pitot, r_static = np.array([0.25, 0.0, 0.0]), np.array([0.10, 0.0, 0.035])
    s = PitotSpeed(RHO, G, r_pitot, r_static, tau=0.2)
    q = Q.IDENTITY
    # level: the pitot port is 3.5 cm deeper than the static port
    p_s = P_ATM + RHO * G * (1.0 - 0.035)
    p_t = P_ATM + RHO * G * 1.0 + 0.5 * RHO * 0.8 ** 2
    for _ in range(100):
        u = s.update(p_t, p_s, 0.02, q)
    assert u == pytest.approx(0.8, rel=1e-6)
    assert s.update(np.nan, p_s, 0.02, q) == u                 # NaN holds the last value
    with pytest.raises(ValueError, match='tau'):
        PitotSpeed(RHO, G, r_pitot, r_static, tau=-1.0)


def test_pitot_speed_is_settled_after_tau_of_smoothing():
    # at rest the first sample's noise alone (30 Pa of differential noise) reads ~0.25 m/s,
    # above a surge observer's 0.15 m/s floor: not a speed until tau s have smoothed it away
    s = PitotSpeed(RHO, G, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], tau=0.3)
    assert not s.settled
    assert s.update(P_ATM + 30.0, P_ATM, 0.02) == pytest.approx(0.245, abs=1e-3)
    assert not s.settled
    for _ in range(14):
        s.update(P_ATM, P_ATM, 0.02)
    assert not s.settled                                       # 0.28 s smoothed
    s.update(P_ATM, P_ATM, 0.02)
    assert s.settled and s.u < 0.4 * 0.245                     # the first sample: ~e^-1
    assert PitotSpeed(RHO, G, [0.0] * 3, [0.0] * 3, tau=0.0).update(P_ATM, P_ATM, 0.02) == 0.0
    unsmoothed = PitotSpeed(RHO, G, [0.0] * 3, [0.0] * 3, tau=0.0)
    unsmoothed.update(P_ATM, P_ATM, 0.02)
    assert unsmoothed.settled


def test_pitot_speed_uncertainty_grows_towards_zero_speed():
    s = PitotSpeed(RHO, G, [0.23, 0.0, 0.0], [0.08, 0.0, 0.035])
    sigma_dp = 26.0                    # Pa: 1 degree of tilt across the ports' 0.15 m
    at_rest, slow, cruise = (s.stddev(sigma_dp, u) for u in (0.0, 0.3, 1.0))
    # at rest the sqrt turns sigma_dp into V0 = sqrt(2 sigma_dp / rho) = 0.23 m/s: half of it
    assert at_rest == pytest.approx(0.5 * np.sqrt(2 * sigma_dp / RHO), rel=1e-9)
    assert at_rest > slow > cruise
    # far from zero, dV = d(dp) / (rho V)
    assert cruise == pytest.approx(sigma_dp / RHO, rel=1e-9)
    assert s.stddev(sigma_dp) == np.inf          # no reading yet


# ---- the written-out filter against filterpy's KalmanFilter --------------------------------

class _FilterpyDepth:
    """The depth filter as it was written on filterpy (the reference the float code follows)."""

    def __init__(self, f: DepthFilter):
        from filterpy.kalman import KalmanFilter
        self.f = f
        self.kf = KalmanFilter(dim_x=2, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0]])
        self.kf.R = np.array([[f.R]])
        self.initialised, self.rejected, self.in_a_row = False, 0, 0

    def update(self, p, dt, q):
        from filterpy.common import Q_discrete_white_noise

        from lancelet_ros.estimation.depth import INITIAL_RATE_STD
        from lancelet_ros.sensors.pressure import depth_from_static
        f, kf = self.f, self.kf
        z = float(depth_from_static(p, f.p_atm, f.rho, f.gravity, q,
                                    f.r_port if q is not None else None))

        def start():
            kf.x = np.array([[z], [0.0]])
            kf.P = np.diag([kf.R[0, 0], INITIAL_RATE_STD ** 2])
            self.initialised = True
        if np.isnan(z):
            if self.initialised and dt > 0.0:
                kf.predict(F=np.array([[1.0, dt], [0.0, 1.0]]),
                           Q=Q_discrete_white_noise(dim=2, dt=dt, var=f.accel_psd))
            return
        if not self.initialised:
            return start()
        if dt > 0.0:
            kf.predict(F=np.array([[1.0, dt], [0.0, 1.0]]),
                       Q=Q_discrete_white_noise(dim=2, dt=dt, var=f.accel_psd))
        y = z - kf.x[0, 0]
        if y * y > f.gate ** 2 * (kf.P[0, 0] + kf.R[0, 0]):
            self.rejected += 1
            self.in_a_row += 1
            if self.in_a_row >= f.max_rejections:
                self.in_a_row = 0
                start()
            return
        self.in_a_row = 0
        kf.update(np.array([[z]]))


def test_written_out_filter_agrees_with_filterpy_to_1e_12():
    rng = np.random.default_rng(0)
    for run in range(5):
        r_port = rng.normal(0.0, 0.1, 3)
        f = DepthFilter(P_ATM, RHO, G, r_port, sigma_p=20.0, max_rejections=5)
        ref = _FilterpyDepth(f)
        depth, worst = 1.0, 0.0
        for _ in range(3000):
            depth += 0.01 * rng.normal()
            p = P_ATM + RHO * G * depth + rng.normal(0.0, 20.0)
            if rng.random() < 0.02:
                p += 3000.0                                # spikes: gated, and restarts
            if rng.random() < 0.01:
                p = np.nan
            q = Q.from_euler(*rng.normal(0.0, 0.3, 3)) if rng.random() < 0.9 else None
            dt = 0.02 if rng.random() < 0.95 else float(rng.choice([0.0, 0.04, 0.013]))
            f.update(p, dt, q)
            ref.update(p, dt, q)
            worst = max(worst, np.max(np.abs(f.x - ref.kf.x)), np.max(np.abs(f.P - ref.kf.P)))
        assert f.rejected == ref.rejected > 10
        assert worst < 1e-12


def test_float_port_corrections_are_the_pressure_functions_bit_for_bit():
    from lancelet_ros.sensors.pressure import depth_from_static, speed_from_pitot
    rng = np.random.default_rng(1)
    r_pitot, r_static = rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.1, 3)
    f = DepthFilter(P_ATM, RHO, G, r_static)
    s = PitotSpeed(RHO, G, r_pitot, r_static)
    for _ in range(2000):
        q = Q.from_euler(*rng.normal(0.0, 0.5, 3))
        p_s = P_ATM + rng.normal(0.0, 3000.0)
        p_t = p_s + rng.normal(50.0, 200.0)
        assert f.measured_depth(p_s, q) == float(depth_from_static(p_s, P_ATM, RHO, G, q,
                                                                   r_static))
        assert s.measured_speed(p_t, p_s, q) == float(speed_from_pitot(p_t, p_s, RHO, G, q,
                                                                       r_pitot, r_static))
        assert s.measured_speed(p_t, p_s) == float(speed_from_pitot(p_t, p_s, RHO))
