"""sensor_board_node: the sensor board (thesis 3.2.2) on the true state from the plant.

Subscribes (sensor QoS) to the plant's truth (plant_node), paired by stamp:
- `truth/odom` (`nav_msgs/Odometry`): pose ENU (position, body -> ENU orientation), twist in
  the body frame FLU (`nu` = [u, v, w, p, q, r], inertial velocity);
- `truth/accel` (`geometry_msgs/AccelStamped`, body frame): `nu_dot`, the time derivative of
  the body-frame velocity components (linear: v_dot, angular: the angular acceleration);
- `truth/water_velocity` (`geometry_msgs/TwistStamped`, body frame): `nu_r`, the velocity
  relative to the water. With `water_velocity_from_truth` false it is not awaited and
  nu_r = nu - [R^T v_current; 0] is computed with the vehicle file's current instead.
At each truth sample the `SensorSuite` returns the readings due at that time,
each sensor at its own rate from the vehicle file, and each is published (sensor QoS) on

    imu/data_raw      sensor_msgs/Imu            gyro rad/s, accelerometer m/s^2 (specific force;
                                                 level at rest +g on z), orientation_covariance[0]
                                                 = -1 (no orientation)
    imu/mag           sensor_msgs/MagneticField  T
    pressure/static   sensor_msgs/FluidPressure  Pa, absolute, at the static port
    pressure/pitot    sensor_msgs/FluidPressure  Pa, absolute total pressure at the nose port

in the frames `imu_link` (IMU topics) and `static_port_link`, `pitot_port_link` (pressures),
which it publishes on `/tf_static` from `base_link` at their positions in the vehicle file,
with the hull on `vehicle/marker` (nodes.description), all prefixed per vehicle (nodes.frames),
stamped with the measurement time (the truth stamp) and delivered `link_latency` (vehicle file,
board -> main board) later on the node's clock, by a one-shot timer armed for the first reading
waiting to go out (its stamp plus the latency) and re-armed for the next: the board wakes when a
reading is due and only then (a 1 kHz periodic timer cost 0.3 CPU as a process of its own). On
sim time in lock step the delay is rounded up to the graph's tick.
Covariances are the datasheet white noise per sample, sigma^2 = noise_density^2 rate, plus
resolution^2 / 12 of the quantisation. /diagnostics: each output's rate against its sensor's
rate, the truth input's age, and counters (non-finite truth, truth unpaired or out of order).

    ros2 run lancelet_ros sensor_board_node --ros-args -p use_sim_time:=true -p seed:=3
"""
from __future__ import annotations

import collections
import math
import sys

import numpy as np
from geometry_msgs.msg import AccelStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Imu, MagneticField

from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams, load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import (
    ns_from_stamp,
    quaternion_from_msg,
    vector3_from_msg,
)
from lancelet_ros.nodes.description import Description, tf_available
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics
from lancelet_ros.nodes.frames import Frames
from lancelet_ros.nodes.params import COMMON_PARAMS, ParamSpec, declare_parameters
from lancelet_ros.nodes.run import param_error, run_node
from lancelet_ros.sensors import SensorSuite

NODE_NAME = 'sensor_board_node'

PARAMS = [
    ParamSpec('vehicle', 'lancelet_4jet', 'vehicle file (name in config/vehicles or a path): '
              'sensor specs, rates, link latency, current', read_only=True),
    ParamSpec('seed', 0, 'seed of the sensor noise streams (same seed, same readings)',
              range=(0, 2**31 - 1), read_only=True),
    ParamSpec('water_velocity_from_truth', True, 'nu_r from truth/water_velocity (true), or '
              "from nu and the vehicle file's current (false)", read_only=True),
    ParamSpec('truth_timeout', 0.5, 'truth older than this on the node clock is reported '
              'stale (s)', range=(0.01, 60.0)),
]

# sensor -> (topic, message type) of the readings that go out on their own topic
_PRESSURE_TOPICS = {'static_port': 'pressure/static', 'pitot_port': 'pressure/pitot'}


def reading_variance(sensor) -> float:
    """Per-sample variance of a datasheet sensor (unit^2): white noise plus quantisation."""
    n = sensor.noise
    return n.sigma ** 2 + n.resolution ** 2 / 12.0


def _diag3(var: float) -> list[float]:
    return [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]


def water_relative(eta: np.ndarray, nu: np.ndarray, current_enu: np.ndarray) -> np.ndarray:
    """nu_r = nu - [R^T v_c; 0] (body), the velocity relative to the water."""
    nu_r = np.array(nu, dtype=float)
    if np.any(current_enu):
        nu_r[:3] -= Q.rotate_inverse(eta[3:7], current_enu)
    return nu_r


def _six(v) -> np.ndarray:
    """[linear; angular] of a Twist or Accel."""
    return np.concatenate([vector3_from_msg(v.linear), vector3_from_msg(v.angular)])


def _six_list(v) -> list[float]:
    """[linear; angular] of a Twist or Accel, as floats."""
    lin, ang = v.linear, v.angular
    return [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]


def truth_from_msgs(odom: Odometry, accel: AccelStamped) -> tuple[np.ndarray, ...]:
    """(eta (7,), nu (6,), nu_dot (6,)) from the plant's truth messages (see module doc)."""
    p = odom.pose.pose
    eta = np.concatenate([vector3_from_msg(p.position), quaternion_from_msg(p.orientation)])
    return eta, _six(odom.twist.twist), _six(accel.accel)


class SensorBoardNode(Node):
    """The step 1 sensor models on the plant's true state; see the module docstring.

    `vehicle` (optional) injects already loaded vehicle parameters (e.g. with effects applied
    by `lancelet sim`) instead of reading the `vehicle` parameter's file.
    """

    def __init__(self, vehicle: VehicleParams | None = None, node_name: str = NODE_NAME,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        self.p = declare_parameters(self, PARAMS + COMMON_PARAMS)
        if vehicle is None:
            try:
                vehicle = load_vehicle(self.p['vehicle'])
            except (OSError, ValueError) as e:
                raise param_error(self, 'vehicle', self.p['vehicle'], f'cannot be loaded: {e}') \
                    from e
        self.vehicle = vehicle
        try:
            self.suite = SensorSuite.from_vehicle(self.vehicle, self.p['seed'])
        except ValueError as e:
            raise param_error(self, 'vehicle', self.vehicle.source, f'has a bad sensor spec: {e}') \
                from e
        # the attitude stand-in is not on the board: its stream is spawned but never read
        self.suite.sensors.pop('attitude', None)
        if not self.suite.sensors:
            raise param_error(self, 'vehicle', self.vehicle.source, 'has no sensors')
        s = self.suite.sensors
        if 'gyro' in s and 'accelerometer' in s and s['gyro'].rate != s['accelerometer'].rate:
            raise param_error(self, 'vehicle', self.vehicle.source,
                              f"has sensors.accelerometer.rate ({s['accelerometer'].rate} Hz) "
                              f"!= sensors.gyro.rate ({s['gyro'].rate} Hz): one imu/data_raw")
        self.current = np.asarray(self.vehicle.environment.current, dtype=float)
        self.latency_ns = round(self.suite.link_latency * 1e9)

        self.diag = Diagnostics(self, self.p['diagnostics_period'], hardware_id='sensor_board')
        self.rates = {}
        self.pub_imu = self.pub_mag = None
        self.pub_pressure = {}
        if 'gyro' in s or 'accelerometer' in s:
            self.pub_imu = self.create_publisher(Imu, 'imu/data_raw', qos.SENSOR_PUBLISHER)
            imu_rate = (s.get('gyro') or s['accelerometer']).rate
            self.rates['imu'] = self.diag.add_frequency('imu/data_raw', imu_rate)
        if 'magnetometer' in s:
            self.pub_mag = self.create_publisher(MagneticField, 'imu/mag', qos.SENSOR_PUBLISHER)
            self.rates['magnetometer'] = self.diag.add_frequency('imu/mag', s['magnetometer'].rate)
        for name, topic in _PRESSURE_TOPICS.items():
            if name in s:
                self.pub_pressure[name] = self.create_publisher(FluidPressure, topic,
                                                                qos.SENSOR_PUBLISHER)
                self.rates[name] = self.diag.add_frequency(topic, s[name].rate)
        self.var = {name: reading_variance(m) for name, m in s.items()}
        # each sensor in its own frame, a static transform from base_link at its position in
        # the vehicle file (REP-145); base_link itself where /tf_static cannot be published
        frames = Frames.of(self)
        links = {}
        if self.pub_imu is not None or self.pub_mag is not None:
            acc = s.get('accelerometer')
            links[frames.imu_link] = acc.position if acc is not None else (0.0, 0.0, 0.0)
        for name in self.pub_pressure:
            links[frames.sensor_link(name)] = s[name].position
        self.description = Description(self, frames, self.vehicle, links)
        tf = tf_available()
        self.imu_frame = frames.imu_link if tf else frames.base_link
        self.pressure_frames = {name: frames.sensor_link(name) if tf else frames.base_link
                                for name in self.pub_pressure}
        self._make_messages()

        # the halves of the truth waiting for the rest of their stamp
        self._parts = {'odom': {}, 'accel': {}}
        if self.p['water_velocity_from_truth']:
            self._parts['water'] = {}
        self._last_truth_ns: int | None = None
        self._first_truth_ns: int | None = None
        self._last_truth_rx_ns: int | None = None
        self._queue: collections.deque = collections.deque()
        self.create_subscription(Odometry, 'truth/odom', self.odom_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(AccelStamped, 'truth/accel', self.accel_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        if 'water' in self._parts:
            self.create_subscription(TwistStamped, 'truth/water_velocity', self.water_callback,
                                     qos.SENSOR_SUBSCRIPTION)
        self._delivery = None
        if self.latency_ns > 0:
            # armed by sample() when a reading waits for its delivery time
            self._delivery = self.create_timer(self.suite.link_latency, self.delivery_callback,
                                               autostart=False)
        self.diag.add_task('truth input', self._truth_status)
        self.diag.set_status(OK, 'running', link_latency_s=self.suite.link_latency,
                             seed=self.p['seed'], vehicle=self.vehicle.name)

    # -- truth in ---------------------------------------------------------------------------
    def odom_callback(self, msg: Odometry) -> None:
        self._collect('odom', msg)

    def accel_callback(self, msg: AccelStamped) -> None:
        self._collect('accel', msg)

    def water_callback(self, msg: TwistStamped) -> None:
        self._collect('water', msg)

    def _collect(self, part: str, msg) -> None:
        """Sample once every part of the truth at one stamp is here (in any order)."""
        t_ns = ns_from_stamp(msg.header.stamp)
        self._parts[part][t_ns] = msg
        if all(t_ns in d for d in self._parts.values()):
            msgs = {name: d.pop(t_ns) for name, d in self._parts.items()}
            # anything older can no longer be completed: the plant moved on
            for d in self._parts.values():
                for k in [k for k in d if k < t_ns]:
                    del d[k]
                    self.diag.count('truth_unpaired')
            self.sample(t_ns, msgs['odom'], msgs['accel'], msgs.get('water'))
        else:
            # a part lost (best effort): keep the buffers small
            for d in self._parts.values():
                while len(d) > 8:
                    del d[min(d)]
                    self.diag.count('truth_unpaired')

    def sample(self, t_ns: int, odom: Odometry, accel: AccelStamped,
               water: TwistStamped | None = None) -> None:
        """Readings due at t_ns from one truth sample; queued for delivery."""
        if self._last_truth_ns is not None and t_ns <= self._last_truth_ns:
            self.diag.count('truth_out_of_order')
            return
        # plain floats: the sensor suite's per-sample path works on them (truth_from_msgs and
        # water_relative give the same values as arrays)
        pose = odom.pose.pose
        p, o = pose.position, pose.orientation
        eta = [p.x, p.y, p.z, o.w, o.x, o.y, o.z]
        nu = _six_list(odom.twist.twist)
        nu_dot = _six_list(accel.accel)
        if water is not None:
            nu_r = _six_list(water.twist)
        elif np.any(self.current):
            nu_r = water_relative(np.array(eta), np.array(nu), self.current).tolist()
        else:
            nu_r = nu
        if not all(map(math.isfinite, eta + nu + nu_dot + nu_r)):
            self.diag.count('truth_nonfinite')
            return
        self._last_truth_ns = t_ns
        self._last_truth_rx_ns = self.get_clock().now().nanoseconds
        if self._first_truth_ns is None:
            self._first_truth_ns = t_ns
        # time since the first sample, from integer ns: on the wall clock t_ns * 1e-9 is ~1.8e9 s
        # and its rounding (0.2 us) would now and then put a sample a hair before its sensor's
        # period boundary, dropping it when the truth comes at that sensor's rate
        readings = self.suite.sample_floats((t_ns - self._first_truth_ns) * 1e-9, eta, nu_r,
                                            nu, nu_dot)
        if readings:
            if self.latency_ns == 0:
                self._publish(t_ns, readings)
            else:
                due = t_ns + self.latency_ns
                self._queue.append((due, t_ns, readings))
                if self._delivery.is_canceled():
                    self._arm(due, self.get_clock().now().nanoseconds)

    def _make_messages(self) -> None:
        # One message per topic, built once and refilled when a reading goes out (publish
        # serialises at once): constant frame ids and covariances are set here.
        s = self.suite.sensors
        self._imu_msg = m = Imu()
        m.header.frame_id = self.imu_frame
        m.orientation_covariance[0] = -1.0          # REP-145: no orientation estimate
        for sensor, cov in (('gyro', 'angular_velocity_covariance'),
                            ('accelerometer', 'linear_acceleration_covariance')):
            if sensor in s:
                setattr(m, cov, _diag3(self.var[sensor]))
            else:
                getattr(m, cov)[0] = -1.0
        self._mag_msg = MagneticField()
        self._mag_msg.header.frame_id = self.imu_frame
        if 'magnetometer' in s:
            self._mag_msg.magnetic_field_covariance = _diag3(self.var['magnetometer'])
        self._pressure_msgs = {}
        for name in _PRESSURE_TOPICS:
            if name in s:
                self._pressure_msgs[name] = FluidPressure(variance=self.var[name])
                self._pressure_msgs[name].header.frame_id = self.pressure_frames[name]

    def _publish(self, t_ns: int, readings: dict) -> None:
        """Publish the readings of sample time t_ns (SensorSuite.sample_floats), each on its
        topic, stamped t_ns."""
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        gyro, acc = readings.get('gyro'), readings.get('accelerometer')
        if gyro is not None or acc is not None:
            m = self._imu_msg
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
            if gyro is not None:
                v = m.angular_velocity
                v.x, v.y, v.z = gyro
            if acc is not None:
                v = m.linear_acceleration
                v.x, v.y, v.z = acc
            self.pub_imu.publish(m)
            self.rates['imu'].tick()
        mag = readings.get('magnetometer')
        if mag is not None:
            m = self._mag_msg
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
            v = m.magnetic_field
            v.x, v.y, v.z = mag
            self.pub_mag.publish(m)
            self.rates['magnetometer'].tick()
        for name, m in self._pressure_msgs.items():
            if name in readings:
                m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
                m.fluid_pressure = float(readings[name])
                self.pub_pressure[name].publish(m)
                self.rates[name].tick()

    # -- delivery after the link latency ----------------------------------------------------
    def _arm(self, due_ns: int, now_ns: int) -> None:
        """The delivery timer to fire at due_ns (node clock), or the delivery now if that is
        past (a truth sample that came late on the wall clock)."""
        if due_ns <= now_ns:
            self.delivery_callback()
            return
        timer = self._delivery
        timer.timer_period_ns = due_ns - now_ns
        timer.reset()

    def delivery_callback(self) -> None:
        """Publish every reading whose delivery time has come; arm the timer for the next."""
        now = self.get_clock().now().nanoseconds
        q = self._queue
        while q and q[0][0] <= now:
            _, t_ns, readings = q.popleft()
            self._publish(t_ns, readings)
        self._delivery.cancel()
        if q:
            self._arm(q[0][0], now)

    def _truth_status(self):
        if self._last_truth_rx_ns is None:
            return ERROR, 'no truth received (truth/odom, truth/accel, truth/water_velocity)', {}
        age = (self.get_clock().now().nanoseconds - self._last_truth_rx_ns) * 1e-9
        values = {'age of last truth (s)': age, 'queued readings': len(self._queue)}
        if age > self.p['truth_timeout']:
            return ERROR, f'truth stale for {age:.3g} s', values
        if self.diag.counters.get('truth_nonfinite') or self.diag.counters.get('truth_unpaired'):
            return WARN, 'some truth samples were unusable', values
        return OK, 'truth current', values


def main(args: list[str] | None = None) -> int:
    """Console script: 0 after SIGINT/SIGTERM, 2 when a parameter is refused at start-up."""
    return run_node(SensorBoardNode, args)


if __name__ == '__main__':
    sys.exit(main())
