"""estimator_node: attitude, depth and speed on the main board (thesis 3.3.2).

In (sensor QoS), from sensor_board_node:
    imu/data_raw      sensor_msgs/Imu            gyro rad/s, accelerometer m/s^2
    imu/mag           sensor_msgs/MagneticField  T (only its direction is used)
    pressure/static   sensor_msgs/FluidPressure  Pa, absolute
    pressure/pitot    sensor_msgs/FluidPressure  Pa, absolute total pressure
In (reliable), from main_control_node:
    motor/duty        std_msgs/Float64MultiArray the commanded duties, one per thruster
Out (sensor QoS), each stamped with the IMU sample it comes from:
    imu/data          sensor_msgs/Imu   orientation body FLU -> ENU (x, y, z, w) from the
                                        ComplementaryFilter; angular velocity with the
                                        estimated gyro bias removed; acceleration as measured
    estimate/water_velocity  geometry_msgs/TwistWithCovarianceStamped, `base_link`: the
                                        surge speed through the water (below)
    estimate/odom     nav_msgs/Odometry the pose and the motion over ground (below)
    /tf               tf2_msgs/TFMessage `odom -> base_link`, the pose of estimate/odom
                                        (where tf2_msgs imports: nodes.description)
Each output goes out only when what it carries is current: nothing on the wire is NaN. A
withheld output, and why, is on /diagnostics (`outputs`).

The attitude filter runs once per IMU sample with the latest magnetometer sample (held between
its samples, dropped when older than `mag_timeout`); it starts (TRIAD) at the first IMU sample
that has a magnetometer sample to go with it. Depth and depth rate come from the static
pressure in a 2-state Kalman filter (`DepthFilter`, the port offset removed with the
estimated attitude, innovation gate against spikes), speed through the water from the pitot
and static samples of the same stamp (`PitotSpeed`).

Aiding (`attitude_aiding`, estimation.complementary's module doc): before the accelerometer
corrects the tilt, the hull's own acceleration u_dot + omega x v is taken out of it. The
speed, signed, and u_dot come from estimation.surge.SurgeModel, which runs the latest
commanded duties through the pump lag and thrust curves of the vehicle file, corrected by the
pitot speed; the depth rate from the depth filter. A depth or speed older than
`pressure_timeout` is not used, nor a pitot speed whose smoothing has not yet run for
`speed_tau` (`PitotSpeed.settled`: until then it is mostly its first sample's noise). Without current duties (none yet, or the last one older than
`duty_timeout`: the motor driver's watchdog has stopped the pumps, and the model follows them
down) the speed is the pitot's and no surge acceleration is taken out.
estimation.offline.aided_attitude is the same path over arrays (`lancelet trial`, `lancelet
bench estimator`).

`estimate/odom` (frame `odom` ENU, child `base_link` FLU, prefixed per vehicle: nodes.frames),
REP-105: the pose in odom, the twist in base_link as motion relative to odom (over ground):
- pose.position.z = -depth (x, y not estimated: variance 1e6); orientation = the filter's;
- twist.angular = bias-corrected gyro rates;
- twist.linear: over ground only the vertical is known (the depth rate: a current moves the
  hull sideways, not up), so it is the earth-vertical velocity in body axes, -depth_rate r
  (r: the body components of the earth's up axis), with covariance
  1e6 (I - r r^T) + var(depth_rate) r r^T: unknown in every direction but the vertical.
  Hence `depth_rate = -(R twist.linear)_z`: `decode_estimate` (lancelet_ros.trials.recording,
  re-exported here).
- withheld while the depth is not current (none yet, or older than `pressure_timeout`).

`estimate/water_velocity` (frame `base_link`): twist.linear is the body velocity through the
water [u, v, w] that matches the depth rate exactly (its earth vertical component is
-depth_rate: a current is taken to be horizontal) and is otherwise closest to
[u_pitot, 0, 0], closeness weighted by `speed_stddev` (u) and `lateral_speed_stddev` (v, w).
Level it is [u_pitot, 0, -depth_rate]; nose up it is [-depth_rate, 0, 0]: the vertical
surfacing is seen by the pressure filter, not by a pitot port that reads only forward flow.
The speed the control loop takes is twist.linear.x (`water_speed`).
- u_pitot is the pitot's reading (sqrt of a pressure difference: unsigned, going astern it
  reads ~0) with the sign of the surge model's speed where the node runs it
  (`attitude_aiding`). Its variance is not fixed: speed_stddev (model error) combined with
  `PitotSpeed.stddev` of the differential-pressure error, which is the two ports' smoothed
  noise and the hydrostatic error of their height difference under the tilt uncertainty
  (rho g |dx| tilt_stddev: 26 Pa, the dynamic pressure of 0.23 m/s on lancelet_4jet). It
  grows as the speed falls (~0.1 m/s at rest, ~0.09 m/s at 0.3 m/s). twist.covariance holds
  the 3 x 3 of [u, v, w]; the rotation is not given (variance 1e6).
- withheld while the pitot speed or the depth is not current.
/diagnostics: input and output rates, input ages (stale or missing named), the outputs withheld
and why, the gyro bias, accelerometer-gate rejections, depth spike rejections, non-finite
samples skipped.
"""
from __future__ import annotations

import inspect
import math
import sys

import numpy as np
from geometry_msgs.msg import TransformStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
from std_msgs.msg import Float64MultiArray

from lancelet_ros.estimation.complementary import ComplementaryFilter
from lancelet_ros.estimation.depth import DepthFilter, PitotSpeed
from lancelet_ros.estimation.surge import SurgeModel
from lancelet_ros.model.params import VehicleParams, load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp
from lancelet_ros.nodes.description import TF_TOPIC, TFMessage
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, worst
from lancelet_ros.nodes.frames import Frames
from lancelet_ros.nodes.params import COMMON_PARAMS, ParamSpec, declare_parameters
from lancelet_ros.nodes.run import param_error, run_node
from lancelet_ros.trials.recording import (  # ROS-free: recordings are read without rclpy
    decode_estimate,  # noqa: F401 - estimate/odom's decoder, re-exported for main_control_node
    up_in_body,
    water_speed,  # noqa: F401 - estimate/water_velocity's, the same
)

NODE_NAME = 'estimator_node'
DUTY_TOPIC = 'motor/duty'
ODOM_TOPIC = 'estimate/odom'
WATER_TOPIC = 'estimate/water_velocity'
_DUTY_FROM_NEXT_IMU = -1    # a duty that came before any IMU sample: its age counts from the next
UNKNOWN_VARIANCE = 1e6     # m^2, (m/s)^2: a component that is not estimated
_UNKNOWN_STD = math.sqrt(UNKNOWN_VARIANCE)


def _default(cls, name):
    """A core's own default, so the parameter table holds no second copy of it."""
    return float(inspect.signature(cls).parameters[name].default)


_CF_GATE = inspect.signature(ComplementaryFilter).parameters['acc_gate'].default

PARAMS = [
    ParamSpec('vehicle', 'lancelet_4jet', 'vehicle file (name in config/vehicles or a path): '
              'gravity, magnetic field, atmosphere, port positions, sensor noise and rates',
              read_only=True),
    ParamSpec('kp_acc', _default(ComplementaryFilter, 'kp_acc'),
              'attitude filter: accelerometer (tilt) correction gain (1/s)', range=(0.0, 100.0)),
    ParamSpec('kp_mag', _default(ComplementaryFilter, 'kp_mag'),
              'attitude filter: magnetometer (heading) correction gain (1/s)',
              range=(0.0, 100.0)),
    ParamSpec('ki', _default(ComplementaryFilter, 'ki'),
              'attitude filter: gyro bias integral gain (1/s^2)', range=(0.0, 100.0)),
    ParamSpec('acc_gate_low', float(_CF_GATE[0]), 'apparent linear acceleration (g) below '
              'which the accelerometer has full weight', range=(0.0, 10.0)),
    ParamSpec('acc_gate_high', float(_CF_GATE[1]), 'apparent linear acceleration (g) above '
              'which the accelerometer is ignored (> acc_gate_low)', range=(0.0, 10.0)),
    ParamSpec('recovery_time', _default(ComplementaryFilter, 'recovery_time'),
              'accelerometer rejected this long (s): trusted again', range=(0.0, 600.0)),
    ParamSpec('startup_time', _default(ComplementaryFilter, 'startup_time'),
              'boosted gains for this long after the start (s)', range=(0.0, 600.0),
              read_only=True),
    ParamSpec('startup_gain', _default(ComplementaryFilter, 'startup_gain'),
              'gain boost factor during start-up (1)', range=(1.0, 1000.0), read_only=True),
    ParamSpec('rest_rate', _default(ComplementaryFilter, 'rest_rate'),
              'start-up boost only at rest: body rate above this (rad/s) ends it',
              range=(1e-4, 10.0), read_only=True),
    ParamSpec('bias_limit', _default(ComplementaryFilter, 'bias_limit'),
              'largest gyro bias estimate (rad/s)', range=(1e-6, 10.0)),
    ParamSpec('attitude_aiding', True, 'take the hull acceleration (surge model on motor/duty, '
              'pitot speed, depth rate) out of the accelerometer before it corrects the tilt',
              read_only=True),
    ParamSpec('duty_timeout', 0.5, 'commanded duties older than this count as zero (s)',
              range=(1e-3, 60.0)),
    ParamSpec('depth_accel_psd', _default(DepthFilter, 'accel_psd'),
              'depth filter: white vertical acceleration spectral density ((m/s^2)^2/Hz)',
              range=(1e-9, 100.0), read_only=True),
    ParamSpec('depth_gate', _default(DepthFilter, 'gate'), 'depth filter: innovation gate '
              '(standard deviations) against pressure spikes', range=(1.0, 100.0),
              read_only=True),
    ParamSpec('depth_max_rejections', int(_default(DepthFilter, 'max_rejections')),
              'depth filter: rejections in a row before a jump is believed',
              range=(1, 100000), read_only=True),
    ParamSpec('speed_tau', _default(PitotSpeed, 'tau'),
              'pitot speed: first-order smoothing time constant (s)', range=(0.0, 60.0),
              read_only=True),
    ParamSpec('tilt_stddev', 0.0175, 'orientation covariance: roll and pitch '
              'standard deviation reported (rad; 1 degree, the benchmark bound)',
              range=(1e-6, math.pi)),
    ParamSpec('yaw_stddev', 0.0524, 'orientation covariance: yaw standard deviation '
              'reported (rad; 3 degrees, the benchmark bound)', range=(1e-6, math.pi)),
    ParamSpec('speed_stddev', 0.05, 'pitot surge speed model error (m/s), combined with the '
              'pressure-noise and tilt part that grows near zero speed',
              range=(1e-4, 10.0)),
    ParamSpec('lateral_speed_stddev', 0.3, 'prior standard deviation of the body sway and heave '
              'speed through the water (m/s; estimate/water_velocity)', range=(1e-4, 10.0)),
    ParamSpec('imu_timeout', 0.1, 'IMU samples further apart than this count as a gap; '
              'no IMU for this long is stale (s)',
              range=(1e-3, 60.0)),
    ParamSpec('mag_timeout', 0.5, 'magnetometer sample older than this is not used (s)',
              range=(1e-3, 60.0)),
    ParamSpec('pressure_timeout', 0.5, 'depth / speed older than this is not used: '
              'estimate/odom / estimate/water_velocity are withheld (s)',
              range=(1e-3, 60.0)),
]

_INPUTS = ('imu/data_raw', 'imu/mag', 'pressure/static', 'pressure/pitot')
_SENSOR_OF = {'imu/data_raw': 'gyro', 'imu/mag': 'magnetometer',
              'pressure/static': 'static_port', 'pressure/pitot': 'pitot_port'}


def body_velocity(u: float, depth_rate: float, q: np.ndarray, var_depth_rate: float,
                  speed_std: float, lateral_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Body velocity [u, v, w] (m/s) and its covariance from the pitot surge and the depth rate.

    The prior [u, 0, 0] with covariance W = diag(speed_std, lateral_std, lateral_std)^2 is
    moved, along W r, onto the constraint r . v = -depth_rate (r: the body components of the
    earth up axis, the third row of R): the minimum-W-norm correction, exact in the vertical.
    """
    r = up_in_body(q)
    W = np.diag([speed_std ** 2, lateral_std ** 2, lateral_std ** 2])
    v0 = np.array([u, 0.0, 0.0])
    Wr = W @ r
    s = float(r @ Wr)
    k = Wr / s
    v = v0 + k * (-depth_rate - float(r @ v0))
    P = W - np.outer(Wr, Wr) / s + np.outer(k, k) * var_depth_rate
    return v, P


def _body_velocity_floats(u: float, depth_rate: float, w: float, x: float, y: float, z: float,
                          var_depth_rate: float, speed_std: float, lateral_std: float) -> tuple:
    """`body_velocity` in plain floats, for the 100 Hz publish: (v, P row-major), tuples."""
    r0, r1, r2 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    a, b = speed_std ** 2, lateral_std ** 2
    Wr0, Wr1, Wr2 = a * r0, b * r1, b * r2
    s = r0 * Wr0 + r1 * Wr1 + r2 * Wr2
    k0, k1, k2 = Wr0 / s, Wr1 / s, Wr2 / s
    c = -depth_rate - r0 * u
    v = (u + k0 * c, k1 * c, k2 * c)
    P01 = -(Wr0 * Wr1) / s + k0 * k1 * var_depth_rate
    P02 = -(Wr0 * Wr2) / s + k0 * k2 * var_depth_rate
    P12 = -(Wr1 * Wr2) / s + k1 * k2 * var_depth_rate
    P = (a - Wr0 * Wr0 / s + k0 * k0 * var_depth_rate, P01, P02,
         P01, b - Wr1 * Wr1 / s + k1 * k1 * var_depth_rate, P12,
         P02, P12, b - Wr2 * Wr2 / s + k2 * k2 * var_depth_rate)
    return v, P


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class EstimatorNode(Node):
    """Complementary attitude filter, depth Kalman filter and pitot speed; see the module doc.

    `vehicle` (optional) injects already loaded vehicle parameters instead of the file named
    by the `vehicle` parameter.
    """

    def __init__(self, vehicle: VehicleParams | None = None, node_name: str = NODE_NAME,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        self.p = p = declare_parameters(self, PARAMS + COMMON_PARAMS)
        if vehicle is None:
            try:
                vehicle = load_vehicle(p['vehicle'])
            except (OSError, ValueError) as e:
                raise param_error(self, 'vehicle', p['vehicle'], f'cannot be loaded: {e}') \
                    from e
        self.vehicle = vehicle
        self._check_gate(p['acc_gate_low'], p['acc_gate_high'])
        env, fluid, spec = vehicle.environment, vehicle.fluid, vehicle.sensors
        for name in ('gyro', 'accelerometer'):
            if name not in spec:
                raise param_error(self, 'vehicle', vehicle.source, f'has no sensors.{name}')
        try:
            self.attitude = ComplementaryFilter(
                kp_acc=p['kp_acc'], kp_mag=p['kp_mag'], ki=p['ki'],
                acc_gate=(p['acc_gate_low'], p['acc_gate_high']),
                recovery_time=p['recovery_time'], startup_time=p['startup_time'],
                startup_gain=p['startup_gain'], rest_rate=p['rest_rate'],
                bias_limit=p['bias_limit'],
                gravity=fluid.gravity, mag_reference=env.magnetic_field)
        except ValueError as e:
            raise param_error(self, 'vehicle', vehicle.source,
                              f'has a bad environment for the attitude filter: {e}') from e
        self.depth = None
        if 'static_port' in spec:
            self.depth = DepthFilter.from_spec(
                spec['static_port'], env, fluid, accel_psd=p['depth_accel_psd'],
                gate=p['depth_gate'], max_rejections=p['depth_max_rejections'])
        self.speed = None
        if 'static_port' in spec and 'pitot_port' in spec:
            self.speed = PitotSpeed(fluid.density, fluid.gravity,
                                    spec['pitot_port']['position'],
                                    spec['static_port']['position'], tau=p['speed_tau'])
        self.has_mag = 'magnetometer' in spec
        self.surge = SurgeModel(vehicle) if p['attitude_aiding'] else None
        self.sigma_dp = math.nan
        if self.speed is not None:
            # differential-pressure error (Pa): white noise of both ports through the
            # first-order smoothing (equivalent bandwidth 1 / (4 tau)), and the port height
            # difference mis-removed by a tilt error of tilt_stddev
            ps, pp = spec['static_port'], spec['pitot_port']
            white = math.hypot(float(ps['noise_density']), float(pp['noise_density']))
            bw = 0.5 * float(pp['rate']) if p['speed_tau'] == 0.0 else \
                min(0.5 * float(pp['rate']), 1.0 / (4.0 * p['speed_tau']))
            dx = np.asarray(pp['position'], float) - np.asarray(ps['position'], float)
            tilt = fluid.density * fluid.gravity * math.hypot(dx[0], dx[2]) * p['tilt_stddev']
            self.sigma_dp = math.hypot(white * math.sqrt(bw), tilt)

        self.diag = Diagnostics(self, p['diagnostics_period'], hardware_id='main_board')
        self.rates = {t: self.diag.add_frequency(t, float(spec[_SENSOR_OF[t]]['rate']))
                      for t in _INPUTS if _SENSOR_OF[t] in spec}
        self.rate_out = self.diag.add_frequency('imu/data', float(spec['gyro']['rate']))
        self._make_messages()
        self.pub_imu = self.create_publisher(Imu, 'imu/data', qos.SENSOR_PUBLISHER)
        self.pub_water = self.create_publisher(TwistWithCovarianceStamped, WATER_TOPIC,
                                               qos.SENSOR_PUBLISHER)
        self.pub_odom = self.create_publisher(Odometry, ODOM_TOPIC, qos.SENSOR_PUBLISHER)
        self.pub_tf = None
        if TFMessage is not None:
            self.pub_tf = self.create_publisher(TFMessage, TF_TOPIC, qos.TF)
        self.create_subscription(Imu, 'imu/data_raw', self.imu_callback, qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(MagneticField, 'imu/mag', self.mag_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(FluidPressure, 'pressure/static', self.static_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(FluidPressure, 'pressure/pitot', self.pitot_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        if self.surge is not None:
            self.create_subscription(Float64MultiArray, DUTY_TOPIC, self.duty_callback,
                                     qos.RELIABLE)
        self.add_post_set_parameters_callback(self._parameters_changed)
        self.add_on_set_parameters_callback(self._check_new_gate)

        self.last_ns = {t: None for t in _INPUTS}      # stamp of the last usable sample
        self._imu_first_ns: int | None = None
        self._mag: tuple | None = None                # the latest magnetometer sample
        self._static: dict[int, float] = {}
        self._pitot: dict[int, float] = {}
        self._depth_ns = self._speed_ns = None           # stamps of the current depth, speed
        self._speed_prev_ns: int | None = None
        self._duty_ns: int | None = None              # IMU stamp when the current duty came
        self.accel_rejected_samples = 0
        # why each output is withheld now (None: published with the last IMU sample)
        self.withheld: dict[str, tuple[int, str] | None] = {ODOM_TOPIC: None, WATER_TOPIC: None}
        self.diag.add_task('inputs', self._inputs_status)
        self.diag.add_task('outputs', self._outputs_status)
        self.diag.add_task('attitude', self._attitude_status)
        self.diag.add_task('depth and speed', self._depth_status)

    # -- parameters ------------------------------------------------------------------------
    def _check_gate(self, lo: float, hi: float) -> None:
        if not hi > lo:
            raise param_error(self, 'acc_gate_high', hi,
                              f'must be greater than acc_gate_low ({lo!r})')

    def _check_new_gate(self, params: list[Parameter]):
        new = {prm.name: prm.value for prm in params}
        lo = new.get('acc_gate_low', self.p['acc_gate_low'])
        hi = new.get('acc_gate_high', self.p['acc_gate_high'])
        try:
            self._check_gate(lo, hi)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def _parameters_changed(self, params: list[Parameter]) -> None:
        # rclpy runs the latest registered callback first: self.p may not be updated yet
        new = {prm.name: prm.value for prm in params}
        names = set(new)
        p, f = {**self.p, **new}, self.attitude
        if names & {'kp_acc', 'kp_mag', 'ki'}:
            f.set_gains(p['kp_acc'], p['kp_mag'], p['ki'])
        if names & {'acc_gate_low', 'acc_gate_high'}:
            f.set_acc_gate(p['acc_gate_low'], p['acc_gate_high'])
        if 'recovery_time' in names:
            f.recovery_time = p['recovery_time']
        if 'bias_limit' in names:
            f.bias_limit = p['bias_limit']

    # -- inputs ----------------------------------------------------------------------------
    def imu_callback(self, msg: Imu) -> None:
        t_ns = ns_from_stamp(msg.header.stamp)
        g, a = msg.angular_velocity, msg.linear_acceleration
        gyro, accel = (g.x, g.y, g.z), (a.x, a.y, a.z)
        isfinite = math.isfinite
        if not (isfinite(gyro[0]) and isfinite(gyro[1]) and isfinite(gyro[2]) and
                isfinite(accel[0]) and isfinite(accel[1]) and isfinite(accel[2])):
            self.diag.count('imu_nonfinite')
            return
        f = self.attitude
        last = self.last_ns['imu/data_raw']
        mag = self._mag_for(t_ns)
        if not f.initialised:
            if self._imu_first_ns is None:
                self._imu_first_ns = t_ns
            # heading needs the magnetometer: wait for it, but not for ever
            if mag is None and self.has_mag and \
                    (t_ns - self._imu_first_ns) * 1e-9 < self.p['mag_timeout']:
                return
            q = f.update_floats(gyro, accel, mag, 0.0)
        else:
            if t_ns <= last:
                self.diag.count('imu_out_of_order')
                return
            dt = (t_ns - last) * 1e-9
            if dt > self.p['imu_timeout']:
                self.diag.count('imu_gaps')
            if self.surge is None:
                q = f.update_floats(gyro, accel, mag, dt)
            else:
                q = f.update_floats(gyro, accel, mag, dt, *self._aiding(t_ns, dt))
            if f.accel_rejected:
                self.accel_rejected_samples += 1
        self.last_ns['imu/data_raw'] = t_ns
        self.rates['imu/data_raw'].tick()
        bx, by, bz = f.bias_floats
        self._publish(msg, t_ns, q, (gyro[0] - bx, gyro[1] - by, gyro[2] - bz))

    def _aiding(self, t_ns: int, dt: float) -> tuple:
        """(speed, depth_rate, surge_accel) for the IMU sample at t_ns, dt after the last one
        (module doc, "aiding"), None where not known: the surge model advanced over dt with
        the duties in force; without current duties the pitot's speed and no surge
        acceleration."""
        sp, d, sm = self.speed, self.depth, self.surge
        u = sp.u if sp is not None and sp.settled and self._fresh(t_ns, self._speed_ns) \
            else math.nan
        w = d.depth_rate if d is not None and d.initialised and \
            self._fresh(t_ns, self._depth_ns) else None
        if self._duty_ns == _DUTY_FROM_NEXT_IMU:
            self._duty_ns = t_ns
        elif self._duty_ns is not None and \
                (t_ns - self._duty_ns) * 1e-9 > self.p['duty_timeout']:
            # the motor driver's watchdog has stopped the pumps: the model follows them down
            sm.set_duty([0.0] * sm.n)
            self._duty_ns = None
            self.diag.count('duty_timeouts')
        u_signed, u_dot = sm.update(u, dt, self.attitude.up_in_body()[0])
        if self._duty_ns is None:
            return (None if math.isnan(u) else u), w, None
        return u_signed, w, u_dot

    def duty_callback(self, msg: Float64MultiArray) -> None:
        try:
            self.surge.set_duty(msg.data)
        except ValueError:
            self.diag.count('duty_refused')
            return
        # its age is counted in IMU time (the stamps), whatever the node's clock
        last = self.last_ns['imu/data_raw']
        self._duty_ns = _DUTY_FROM_NEXT_IMU if last is None else last

    def _mag_for(self, t_ns: int) -> tuple | None:
        m_ns = self.last_ns['imu/mag']
        if m_ns is None or abs(t_ns - m_ns) * 1e-9 > self.p['mag_timeout']:
            return None
        return self._mag

    def mag_callback(self, msg: MagneticField) -> None:
        v = msg.magnetic_field
        m = (v.x, v.y, v.z)
        isfinite = math.isfinite
        if not (isfinite(m[0]) and isfinite(m[1]) and isfinite(m[2]) and any(m)):
            self.diag.count('mag_nonfinite')
            return
        self._mag = m
        self.last_ns['imu/mag'] = ns_from_stamp(msg.header.stamp)
        if 'imu/mag' in self.rates:
            self.rates['imu/mag'].tick()

    def static_callback(self, msg: FluidPressure) -> None:
        if self.depth is None:
            return
        t_ns = ns_from_stamp(msg.header.stamp)
        p = msg.fluid_pressure
        if not _finite(p):
            self.diag.count('static_nonfinite')
            return
        last = self.last_ns['pressure/static']
        if last is not None and t_ns <= last:
            self.diag.count('static_out_of_order')
            return
        if not self.attitude.initialised:
            # the port's offset from the CB is removed with the attitude: a first depth
            # without it would be a step (3.5 cm on lancelet_4jet) the filter reads as motion
            return
        dt = 0.0 if last is None else (t_ns - last) * 1e-9
        self.depth.update(p, dt, self.attitude.q)
        self.last_ns['pressure/static'] = self._depth_ns = t_ns
        self.rates['pressure/static'].tick()
        self._static[t_ns] = p
        self._pair_pressures(t_ns)

    def pitot_callback(self, msg: FluidPressure) -> None:
        if self.speed is None:
            return
        t_ns = ns_from_stamp(msg.header.stamp)
        if not _finite(msg.fluid_pressure):
            self.diag.count('pitot_nonfinite')
            return
        self.last_ns['pressure/pitot'] = t_ns
        self.rates['pressure/pitot'].tick()
        self._pitot[t_ns] = msg.fluid_pressure
        self._pair_pressures(t_ns)

    def _pair_pressures(self, t_ns: int) -> None:
        """Speed from the pitot and static samples of one stamp (either may arrive first)."""
        if self.speed is None:
            return
        if t_ns in self._static and t_ns in self._pitot:
            dt = 0.0 if self._speed_prev_ns is None else (t_ns - self._speed_prev_ns) * 1e-9
            q = self.attitude.q if self.attitude.initialised else None
            self.speed.update(self._pitot[t_ns], self._static[t_ns], dt, q)
            self._speed_prev_ns = self._speed_ns = t_ns
            for d in (self._static, self._pitot):
                for k in [k for k in d if k <= t_ns]:
                    del d[k]
        for d in (self._static, self._pitot):
            while len(d) > 8:
                del d[min(d)]

    # -- outputs ---------------------------------------------------------------------------
    def _fresh(self, t_ns: int, s_ns: int | None) -> bool:
        return s_ns is not None and abs(t_ns - s_ns) * 1e-9 <= self.p['pressure_timeout']

    def _make_messages(self) -> None:
        # One message of each output, refilled for each sample (publish serialises at once, so
        # a subscriber never holds these objects): constant frame ids and covariance entries
        # are set here. The Odometry shares the Imu's orientation and angular velocity
        # objects, filled once a sample for both, and the transform the Odometry's pose.
        self._imu_out = out = Imu()
        self._odom = o = Odometry()
        frames = Frames.of(self)
        o.header.frame_id, o.child_frame_id = frames.odom, frames.base_link
        o.pose.pose.orientation = out.orientation
        o.twist.twist.angular = out.angular_velocity
        pc = o.pose.covariance
        pc[0] = pc[7] = UNKNOWN_VARIANCE               # x, y: not estimated
        self._water = wv = TwistWithCovarianceStamped()
        wv.header.frame_id = frames.base_link
        wc = wv.twist.covariance
        wc[21] = wc[28] = wc[35] = UNKNOWN_VARIANCE    # rotation: not this message's
        self._tf = None
        if TFMessage is not None:
            tf = TransformStamped()
            tf.header.frame_id, tf.child_frame_id = frames.odom, frames.base_link
            tf.transform.rotation = out.orientation
            self._tf = TFMessage(transforms=[tf])
        self._cov_stddevs = None                      # (tilt, yaw) of the covariances set

    def _set_attitude_covariance(self, tilt_std: float, yaw_std: float) -> None:
        # run-time parameters: rewritten when they change
        tilt, yaw = tilt_std ** 2, yaw_std ** 2
        oc, pc = self._imu_out.orientation_covariance, self._odom.pose.covariance
        oc[0] = oc[4] = pc[21] = pc[28] = tilt
        oc[8] = pc[35] = yaw
        self._cov_stddevs = (tilt_std, yaw_std)

    def _publish(self, raw: Imu, t_ns: int, q: tuple, omega: tuple) -> None:
        """estimate/water_velocity, estimate/odom, /tf and imu/data for the IMU sample `raw`
        (each where what it carries is current): q [w, x, y, z] and the bias-corrected rates
        omega (rad/s), floats. The water velocity goes first, so a reader of both has the
        speed of a stamp when its odometry arrives."""
        p = self.p
        stds = (p['tilt_stddev'], p['yaw_stddev'])
        if stds != self._cov_stddevs:
            self._set_attitude_covariance(*stds)
        out = self._imu_out
        # raw's header, acceleration and covariances are referenced, never written here
        out.header = raw.header
        w, x, y, z = q
        oq = out.orientation
        oq.x, oq.y, oq.z, oq.w = x, y, z, w
        av = out.angular_velocity
        av.x, av.y, av.z = omega
        av_cov = raw.angular_velocity_covariance
        out.angular_velocity_covariance = av_cov
        out.linear_acceleration = raw.linear_acceleration
        out.linear_acceleration_covariance = raw.linear_acceleration_covariance
        # what the control loop waits for first (publishing costs ~0.1 ms a message between
        # processes here); imu/data, whose orientation estimate/odom shares, after them
        self._publish_water(raw, t_ns, w, x, y, z)
        self._publish_odom(raw, t_ns, w, x, y, z, av_cov)
        self.pub_imu.publish(out)
        self.rate_out.tick()

    def _publish_water(self, raw: Imu, t_ns: int, w: float, x: float, y: float,
                       z: float) -> None:
        """estimate/water_velocity for the sample `raw`, if the pitot speed and the depth
        are current: the body velocity through the water from both (module doc)."""
        sp, d, p = self.speed, self.depth, self.p
        if sp is None:
            self.withheld[WATER_TOPIC] = WARN, 'no pitot and static port on this vehicle'
            return
        if not (self._fresh(t_ns, self._speed_ns) and math.isfinite(sp.u)):
            self.withheld[WATER_TOPIC] = WARN, self._why_not_current(
                t_ns, self._speed_ns, 'pitot speed')
            self.diag.count('water_velocity_withheld')
            return
        if not (d.initialised and self._fresh(t_ns, self._depth_ns)):
            self.withheld[WATER_TOPIC] = WARN, self._why_not_current(
                t_ns, self._depth_ns, 'depth rate')
            self.diag.count('water_velocity_withheld')
            return
        self.withheld[WATER_TOPIC] = None
        wv = self._water
        wv.header.stamp = raw.header.stamp
        u = sp.u
        if self.surge is not None:
            u = math.copysign(u, self.surge.u)          # the model's sign, the pitot's size
        u_std = math.hypot(p['speed_stddev'], sp.stddev(self.sigma_dp))
        v, Pv = _body_velocity_floats(u, d.depth_rate, w, x, y, z, d.depth_rate_variance,
                                      u_std, p['lateral_speed_stddev'])
        lin = wv.twist.twist.linear
        lin.x, lin.y, lin.z = v
        wc = wv.twist.covariance
        wc[0], wc[1], wc[2], wc[6], wc[7], wc[8], wc[12], wc[13], wc[14] = Pv
        self.pub_water.publish(wv)

    def _publish_odom(self, raw: Imu, t_ns: int, w: float, x: float, y: float, z: float,
                      av_cov) -> None:
        """estimate/odom and /tf for the sample `raw`, if the depth is current."""
        d = self.depth
        if d is None:
            self.withheld[ODOM_TOPIC] = WARN, 'no static port on this vehicle: no depth'
            return
        if not (d.initialised and self._fresh(t_ns, self._depth_ns)):
            # waiting for the first depth is start-up; a depth gone stale leaves the control
            # loop without an estimate
            level = WARN if self._depth_ns is None else ERROR
            self.withheld[ODOM_TOPIC] = level, self._why_not_current(
                t_ns, self._depth_ns, 'depth')
            self.diag.count('odom_withheld')
            return
        self.withheld[ODOM_TOPIC] = None
        o = self._odom
        o.header.stamp = raw.header.stamp
        pc, tc = o.pose.covariance, o.twist.covariance
        o.pose.pose.position.z = -d.depth
        pc[14] = d.depth_variance
        # over ground only the vertical is known: the depth rate along the earth's up axis,
        # the rest unknown (body_velocity with a zero prior of UNKNOWN_VARIANCE everywhere)
        v, Pv = _body_velocity_floats(0.0, d.depth_rate, w, x, y, z, d.depth_rate_variance,
                                      _UNKNOWN_STD, _UNKNOWN_STD)
        lin = o.twist.twist.linear
        lin.x, lin.y, lin.z = v
        tc[0], tc[1], tc[2], tc[6], tc[7], tc[8], tc[12], tc[13], tc[14] = Pv
        tc[21], tc[28], tc[35] = av_cov[0], av_cov[4], av_cov[8]
        self.pub_odom.publish(o)
        if self._tf is not None:
            tf = self._tf.transforms[0]
            tf.header.stamp = raw.header.stamp
            tf.transform.translation.z = o.pose.pose.position.z
            self.pub_tf.publish(self._tf)

    def _why_not_current(self, t_ns: int, s_ns: int | None, what: str) -> str:
        if s_ns is None:
            return f'no {what} yet'
        return (f'{what} stale ({abs(t_ns - s_ns) * 1e-9:.3g} s old, pressure_timeout '
                f'{self.p["pressure_timeout"]:g} s)')

    # -- diagnostics -----------------------------------------------------------------------
    def _inputs_status(self):
        now = self.get_clock().now().nanoseconds
        spec = self.vehicle.sensors
        timeouts = {'imu/data_raw': self.p['imu_timeout'], 'imu/mag': self.p['mag_timeout'],
                    'pressure/static': self.p['pressure_timeout'],
                    'pressure/pitot': self.p['pressure_timeout']}
        level, problems, values = OK, [], {}
        for topic in _INPUTS:
            if _SENSOR_OF[topic] not in spec:
                continue
            last = self.last_ns[topic]
            if last is None:
                problems.append(f'{topic} missing')
                lv = ERROR
            else:
                age = (now - last) * 1e-9
                values[f'{topic} age (s)'] = age
                lv = OK
                if age > timeouts[topic]:
                    problems.append(f'{topic} stale ({age:.3g} s)')
                    lv = ERROR if topic in ('imu/data_raw', 'pressure/static') else WARN
            level = worst(level, lv)
        return level, '; '.join(problems) or 'all inputs current', values

    def _outputs_status(self):
        """ERROR while estimate/odom is withheld after it had gone out (its depth went stale:
        the control loop is without an estimate), WARN while it waits for its first depth or
        estimate/water_velocity is withheld."""
        values = {f'{t} withheld': self.diag.counters.get(k, 0) for t, k in
                  ((ODOM_TOPIC, 'odom_withheld'), (WATER_TOPIC, 'water_velocity_withheld'))}
        if not self.attitude.initialised:
            return WARN, 'no output yet: waiting for the attitude', values
        level, problems = OK, []
        for topic, withheld in self.withheld.items():
            if withheld is not None:
                level = worst(level, withheld[0])
                problems.append(f'{topic} withheld: {withheld[1]}')
        return level, '; '.join(problems) or 'all outputs published', values

    def _attitude_status(self):
        f = self.attitude
        b = f.bias
        values = {'initialised': f.initialised, 'gyro bias x (rad/s)': float(b[0]),
                  'gyro bias y (rad/s)': float(b[1]), 'gyro bias z (rad/s)': float(b[2]),
                  'accel rejected samples': self.accel_rejected_samples,
                  'accel rejecting now': f.accel_rejected,
                  'aiding': self.surge is not None}
        if self.surge is not None:
            values.update({'aiding surge speed (m/s)': self.surge.u,
                           'aiding surge accel (m/s^2)': self.surge.u_dot,
                           'aiding values rejected': f.aiding_rejected})
        if not f.initialised:
            return WARN, 'waiting for the first IMU (and magnetometer) sample', values
        return OK, 'accelerometer gated' if f.accel_rejected else 'running', values

    def _depth_status(self):
        if self.depth is None:
            return WARN, 'no static port on this vehicle: no depth', {}
        d = self.depth
        values = {'depth (m)': d.depth, 'depth rate (m/s)': d.depth_rate,
                  'depth spike rejections': d.rejected,
                  'speed (m/s)': self.speed.u if self.speed is not None else math.nan}
        if not d.initialised:
            return WARN, 'waiting for the attitude and static pressure', values
        return OK, 'running', values


def main(args: list[str] | None = None) -> int:
    """Console script: 0 after SIGINT/SIGTERM, 2 when a parameter is refused at start-up."""
    return run_node(EstimatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
