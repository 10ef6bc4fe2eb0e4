"""main_control_node: the main control loop (thesis 3.3.1) over `control.MainControl`.

A fixed-rate loop (`rate`, node clock, so sim time in a simulation): the loaded mission (open-loop
field-trial manoeuvres and closed-loop segments) or external setpoints -> depth, pitch, heading
and speed loops -> bounded allocation -> duty cycles, under the failsafes (stale estimate, stale
setpoint, depth limit, motor fault, NaN): all stop, then surface, and the reason goes on
/diagnostics.

Topics (relative names):
  in   estimate/odom      nav_msgs/Odometry, sensor QoS, from estimator_node (decode_estimate):
                          depth, depth rate, attitude, body rates.
  in   estimate/water_velocity  geometry_msgs/TwistWithCovarianceStamped, sensor QoS, from
                          estimator_node (water_speed): the speed through the water, taken
                          into the estimate of the same stamp (the estimator publishes it
                          first), else the latest one not older than `estimate_timeout`
                          against the odometry's stamp; none such is a NaN speed.
                          Until the first fully finite estimate the loop waits (zero duty);
                          after it a NaN field trips the nan_estimate failsafe, and no
                          estimate for `estimate_timeout` the stale-estimate one.
  in   setpoint/depth     std_msgs/Float64, reliable: depth (m, positive down)
  in   setpoint/pitch     std_msgs/Float64, reliable: pitch (rad, positive nose DOWN, REP-103:
                          -pi/2 is nose up vertical); depth and pitch exclude each other, the
                          later one replaces the other
  in   setpoint/heading   std_msgs/Float64, reliable: ENU yaw (rad, counter-clockwise from east)
  in   setpoint/speed     std_msgs/Float64, reliable: surge through the water (m/s)
                          Each message updates its field of the external setpoint and offers
                          the whole setpoint to the loop, which takes over from a mission. A
                          field never sent is not controlled. A NaN or out-of-range value is
                          refused (the last valid setpoint stays), counted
                          (`setpoints_refused`) and named on /diagnostics. External setpoints
                          have to keep coming: `setpoint_timeout` after the last one the
                          stale-setpoint failsafe stops and surfaces the vehicle.
  in   motor/faults       std_msgs/UInt8MultiArray, reliable, from motor_driver_node: fault bits
                          per jet; any set bit trips the motor_fault failsafe
  in   motor/state        sensor_msgs/JointState, sensor QoS: its age is on /diagnostics
  out  motor/duty         std_msgs/Float64MultiArray, reliable: one duty in [-1, 1] per jet, in
                          the vehicle file's thruster order (what motor_driver_node expects)
  out  control/wrench     geometry_msgs/WrenchStamped, reliable: the controllers' desired body
                          wrench tau (N, N m, `base_link` FLU), stamped with the estimate it
                          comes from
  out  /diagnostics       `<node>: status`: level, message (the failsafe reason: why it stops
                          and surfaces), mode, mission segment, failsafe code, recovery;
                          `<node>: control`: setpoint, errors, duty, input ages;
                          `<node>: control loop rate`
Services (std_srvs/Trigger):
  control/start_mission   (re)start the loaded mission (refused while a failsafe is latched)
  control/reset_failsafe  clear a latched failsafe; the loop goes idle

Timing: with `sync_to_estimate` (default) a step runs in the estimate callback for the first
estimate whose stamp falls in a new control period (stamp // period), so the loop runs at
`rate` on the sensor clock with the least latency from a sample to the duty it causes; the
timer at `rate` runs the step when none has run for 1.5 periods (the failsafes keep running,
at half the rate, when the estimator stops). Without it the timer alone runs the loop.

    ros2 run lancelet_ros main_control_node --ros-args -p use_sim_time:=true
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, UInt8MultiArray
from std_srvs.srv import Trigger

from lancelet_ros.control.failsafe import FailsafeConfig
from lancelet_ros.control.main_control import ControlStatus, MainControl
from lancelet_ros.control.mission import Mission, load_mission
from lancelet_ros.control.setpoint import Estimate, Setpoint, SetpointLimits
from lancelet_ros.model.params import VehicleParams, load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp, stamp_from_ns
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, worst
from lancelet_ros.nodes.estimator_node import WATER_TOPIC, decode_estimate, water_speed
from lancelet_ros.nodes.frames import Frames
from lancelet_ros.nodes.params import COMMON_PARAMS, ParamSpec, declare_parameters
from lancelet_ros.nodes.run import param_error, run_node
from lancelet_ros.paths import vehicle_path

NODE_NAME = 'main_control_node'
ESTIMATE_TOPIC = 'estimate/odom'
DUTY_TOPIC = 'motor/duty'
WRENCH_TOPIC = 'control/wrench'
FAULTS_TOPIC = 'motor/faults'
STATE_TOPIC = 'motor/state'
SETPOINT_FIELDS = ('depth', 'pitch', 'heading', 'speed')
SETPOINT_TOPICS = {f: f'setpoint/{f}' for f in SETPOINT_FIELDS}
START_SERVICE = 'control/start_mission'
RESET_SERVICE = 'control/reset_failsafe'

_FS = FailsafeConfig()
_LIM = SetpointLimits()
_LEVEL = {0: OK, 1: WARN, 2: ERROR, 3: ERROR}

PARAMS = [
    ParamSpec('vehicle', 'lancelet_4jet', 'vehicle file (name in config/vehicles or a path): '
              'thruster layout and curves for the allocation', read_only=True),
    ParamSpec('mission', 'default', "mission file (name in config/missions or a path); '' = "
              'no mission, external setpoints only', read_only=True),
    ParamSpec('autostart', True, 'start the mission at the first control step (else on '
              'control/start_mission)', read_only=True),
    ParamSpec('rate', 50.0, 'control loop rate (Hz)', range=(1.0, 1000.0), read_only=True),
    ParamSpec('sync_to_estimate', True, 'run each step on the first estimate of its period '
              '(least latency); the timer steps when none ran for 1.5 periods', read_only=True),
    ParamSpec('estimate_timeout', _FS.estimate_timeout, 'failsafe: estimate older than this '
              'stops the vehicle (s)', range=(0.01, 60.0), read_only=True),
    ParamSpec('setpoint_timeout', _FS.setpoint_timeout, 'failsafe: external setpoint older '
              'than this stops and surfaces the vehicle (s)', range=(0.01, 3600.0),
              read_only=True),
    ParamSpec('max_depth', _FS.max_depth, 'failsafe depth limit (m); above setpoint_max_depth',
              range=(0.1, 1000.0), read_only=True),
    ParamSpec('stop_time', _FS.stop_time, 'failsafe: all stop for this long before a powered '
              'surfacing (s)', range=(0.0, 60.0), read_only=True),
    ParamSpec('powered_surface', _FS.powered_surface, 'failsafe: pitch nose up and thrust to '
              'the surface where the estimate is still trustworthy', read_only=True),
    ParamSpec('surface_pitch_deg', math.degrees(_FS.surface_pitch), 'failsafe: pitch while '
              'surfacing (deg, nose up negative)', range=(-90.0, -1.0), read_only=True),
    ParamSpec('surface_speed', _FS.surface_speed, 'failsafe: speed while surfacing (m/s)',
              range=(0.01, 2.0), read_only=True),
    ParamSpec('surface_depth', _FS.surface_depth, 'failsafe: surfaced once the hull\'s '
              'highest point is at or above this depth (m)', range=(0.0, 10.0), read_only=True),
    ParamSpec('setpoint_max_depth', _LIM.max_depth, 'deepest setpoint accepted (m)',
              range=(0.0, 1000.0), read_only=True),
    ParamSpec('setpoint_max_pitch_deg', math.degrees(_LIM.max_pitch), 'largest |pitch| '
              'setpoint accepted (deg)', range=(0.0, 90.0), read_only=True),
    ParamSpec('setpoint_max_speed', _LIM.max_speed, 'fastest forward speed setpoint accepted '
              '(m/s)', range=(0.0, 5.0), read_only=True),
    ParamSpec('setpoint_max_reverse_speed', _LIM.max_reverse_speed, 'fastest reverse speed '
              'setpoint accepted (m/s)', range=(0.0, 5.0), read_only=True),
    ParamSpec('motor_state_timeout', 0.5, 'motor/state older than this is reported stale on '
              '/diagnostics (s)', range=(0.01, 60.0)),
]


class MainControlNode(Node):
    """The control loop; see the module docstring.

    `vehicle` / `mission` (optional) inject already loaded objects instead of the files named
    by the parameters. `on_step(wall_ns, estimate_stamp_ns, duty)`, if set, is called after each
    published step (benchmarks hook it to measure jitter and latency).
    """

    def __init__(self, vehicle: VehicleParams | None = None, mission: Mission | None = None,
                 node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.p = p = declare_parameters(self, PARAMS + COMMON_PARAMS)
        self.params = vehicle if vehicle is not None else self._load_vehicle()
        self.mission = mission if mission is not None else self._load_mission()
        if p['max_depth'] <= p['setpoint_max_depth']:
            raise param_error(self, 'max_depth', p['max_depth'], 'must be deeper than '
                         f'setpoint_max_depth ({p["setpoint_max_depth"]} m): a valid setpoint '
                         'would trip the depth limit')
        try:
            failsafe = FailsafeConfig(
                estimate_timeout=p['estimate_timeout'], setpoint_timeout=p['setpoint_timeout'],
                max_depth=p['max_depth'], stop_time=p['stop_time'],
                powered_surface=p['powered_surface'],
                surface_pitch=math.radians(p['surface_pitch_deg']),
                surface_speed=p['surface_speed'], surface_depth=p['surface_depth'],
                resurface_depth=max(_FS.resurface_depth, p['surface_depth']))
        except ValueError as e:
            raise ValueError(f'node {self.get_name()!r}: failsafe parameters: {e}') from e
        limits = SetpointLimits(max_depth=p['setpoint_max_depth'],
                                max_pitch=math.radians(p['setpoint_max_pitch_deg']),
                                max_speed=p['setpoint_max_speed'],
                                max_reverse_speed=p['setpoint_max_reverse_speed'])
        self.period = 1.0 / p['rate']
        self.period_ns = round(self.period * 1e9)
        self.control = MainControl(self.params, self.mission, failsafe=failsafe, limits=limits,
                                   autostart=p['autostart'], nominal_dt=self.period)
        self.n_jets = self.control.n_thr
        self.jets = [t.name for t in self.params.thrusters]
        self.on_step: Callable[[int, int, list], None] | None = None

        self._estimate: Estimate | None = None
        self._estimate_msg: Odometry | None = None      # newer than _estimate, not decoded
        self._estimate_speed = math.nan                  # the speed that goes with it
        self._water: tuple[int, float] | None = None     # (stamp ns, speed) of the latest
        self._water_rx_ns: int | None = None
        self._estimate_rx_ns: int | None = None
        self._period_index: int | None = None
        self._last_step_ns: int | None = None
        self._motor_state_ns: int | None = None
        self._setpoint = dict.fromkeys(SETPOINT_FIELDS)
        self._refusal = ''
        self._refusal_reported = False
        self._status_key: tuple | None = None
        self.control_status: ControlStatus | None = None
        self.duty = [0.0] * self.n_jets

        self.diag = Diagnostics(self, p['diagnostics_period'], hardware_id='main_board')
        for name in ('setpoints_refused', 'setpoints_accepted', 'estimates_not_ready'):
            self.diag.count(name, 0)
        self._loop_rate = self.diag.add_frequency('control loop', p['rate'])
        self.diag.add_task('control', self._control_status)
        self.diag.set_status(WARN, 'waiting for the first estimate on ' + ESTIMATE_TOPIC,
                             mode='idle', mission=self.mission.name if self.mission else 'none')

        self.duty_pub = self.create_publisher(Float64MultiArray, DUTY_TOPIC, qos.RELIABLE)
        self.wrench_pub = self.create_publisher(WrenchStamped, WRENCH_TOPIC, qos.RELIABLE)
        self.create_subscription(Odometry, ESTIMATE_TOPIC, self.estimate_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(TwistWithCovarianceStamped, WATER_TOPIC, self.water_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        for field, topic in SETPOINT_TOPICS.items():
            self.create_subscription(Float64, topic,
                                     lambda msg, f=field: self.setpoint_callback(f, msg.data),
                                     qos.RELIABLE)
        self.create_subscription(UInt8MultiArray, FAULTS_TOPIC, self.faults_callback,
                                 qos.RELIABLE)
        self.create_subscription(JointState, STATE_TOPIC, self.motor_state_callback,
                                 qos.SENSOR_SUBSCRIPTION)
        self.create_service(Trigger, START_SERVICE, self.start_mission_callback)
        self.create_service(Trigger, RESET_SERVICE, self.reset_failsafe_callback)
        self.create_timer(self.period, self.timer_callback)

        self._duty_msg = Float64MultiArray()
        self._duty_msg.layout.dim = [MultiArrayDimension(label='jets', size=self.n_jets,
                                                         stride=self.n_jets)]
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = Frames.of(self).base_link
        self.get_logger().info(
            f'{self.params.name}: {self.n_jets} jets {self.jets}, loop {p["rate"]:g} Hz'
            f'{" synced to the estimate" if p["sync_to_estimate"] else ""}, mission '
            f'{self.mission.name if self.mission else "none"}'
            f'{" (autostart)" if self.mission and p["autostart"] else ""}')

    # -- set-up -----------------------------------------------------------------------------
    def _load_vehicle(self) -> VehicleParams:
        try:
            return load_vehicle(vehicle_path(self.p['vehicle']))
        except (OSError, ValueError) as e:
            raise param_error(self, 'vehicle', self.p['vehicle'], f'cannot be loaded: {e}') from e

    def _load_mission(self) -> Mission | None:
        if not self.p['mission']:
            return None
        try:
            return load_mission(self.p['mission'], params=self.params)
        except (OSError, ValueError) as e:
            raise param_error(self, 'mission', self.p['mission'], f'cannot be loaded: {e}') from e

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    @property
    def estimate(self) -> Estimate | None:
        """The latest usable estimate (None before the first fully finite one)."""
        if self._estimate_msg is not None:
            self._estimate = Estimate(**decode_estimate(self._estimate_msg,
                                                        self._estimate_speed))
            self._estimate_msg = None
        return self._estimate

    # -- inputs -----------------------------------------------------------------------------
    def water_callback(self, msg: TwistWithCovarianceStamped) -> None:
        self._water = (ns_from_stamp(msg.header.stamp), water_speed(msg))
        self._water_rx_ns = self._now_ns()

    def _speed_at(self, stamp_ns: int) -> float:
        """The speed through the water for an estimate stamped stamp_ns (ns): the latest
        water velocity's, NaN when there is none within estimate_timeout of the stamp."""
        w = self._water
        if w is None or abs(stamp_ns - w[0]) * 1e-9 > self.p['estimate_timeout']:
            return math.nan
        return w[1]

    def estimate_callback(self, msg: Odometry) -> None:
        speed = self._speed_at(ns_from_stamp(msg.header.stamp))
        if self._estimate is None:
            est = Estimate(**decode_estimate(msg, speed))
            if est.bad_fields():
                # no speed through the water yet (the pitot pairs with the static port)
                self.diag.count('estimates_not_ready')
                return
            self._estimate = est
        else:
            # decoded when a step uses it: the estimate comes at twice the loop rate
            self._estimate_msg = msg
            self._estimate_speed = speed
        self._estimate_rx_ns = self._now_ns()
        if self.p['sync_to_estimate']:
            k = ns_from_stamp(msg.header.stamp) // self.period_ns
            if self._period_index is None or k > self._period_index:
                self._period_index = k
                self.step()

    def timer_callback(self) -> None:
        if not self.p['sync_to_estimate']:
            self.step()
            return
        # the estimate of this period is over half a period late (or the estimator stopped):
        # step without it, so the failsafes keep running (at half the rate while it lasts)
        last = self._last_step_ns
        if last is None or self._now_ns() - last >= 1.5 * self.period_ns:
            self.step()

    def setpoint_callback(self, field: str, value: float) -> None:
        """Update one field of the external setpoint and offer it; refusals are reported."""
        candidate = dict(self._setpoint)
        candidate[field] = float(value)
        # depth is held through pitch: the later of the two replaces the other
        if field == 'depth':
            candidate['pitch'] = None
        elif field == 'pitch':
            candidate['depth'] = None
        now = self._now_ns() * 1e-9
        reason = self.control.set_setpoint(now, Setpoint(**candidate))
        if reason:
            n = self.diag.count('setpoints_refused')
            self._refusal = f'{SETPOINT_TOPICS[field]} {value!r} refused: {reason}'
            self._refusal_reported = False
            self.get_logger().warning(f'{self._refusal} ({n} refused so far)',
                                      throttle_duration_sec=1.0)
            return
        self.diag.count('setpoints_accepted')
        self._setpoint = candidate

    def faults_callback(self, msg: UInt8MultiArray) -> None:
        bits = [int(b) for b in msg.data]
        if len(bits) != self.n_jets:
            self.diag.count('faults_wrong_length')
            return
        self.control.report_motor_faults(self._now_ns() * 1e-9, dict(zip(self.jets, bits)))

    def motor_state_callback(self, msg: JointState) -> None:
        self._motor_state_ns = self._now_ns()

    def start_mission_callback(self, request: Trigger.Request, response: Trigger.Response
                               ) -> Trigger.Response:
        if self.mission is None:
            response.success, response.message = False, 'no mission loaded (parameter mission)'
        elif self.control.failsafe.tripped:
            response.success = False
            response.message = (f'failsafe latched ({self.control.failsafe.state.reason}): '
                                f'call {RESET_SERVICE} first')
        else:
            self.control.start_mission(self._now_ns() * 1e-9)
            self._setpoint = dict.fromkeys(SETPOINT_FIELDS)
            response.success, response.message = True, f'mission {self.mission.name} started'
        return response

    def reset_failsafe_callback(self, request: Trigger.Request, response: Trigger.Response
                                ) -> Trigger.Response:
        was = self.control.failsafe.state
        self.control.reset_failsafe(self._now_ns() * 1e-9)
        self._setpoint = dict.fromkeys(SETPOINT_FIELDS)
        response.success = True
        response.message = (f'failsafe {was.code} cleared: idle' if was.tripped
                            else 'no failsafe latched: idle')
        return response

    # -- the step ---------------------------------------------------------------------------
    def step(self) -> None:
        """One control step at the node clock's time: update, publish duty and wrench."""
        now_ns = self._now_ns()
        if self._last_step_ns is not None and now_ns < self._last_step_ns:
            self.diag.count('clock_went_backwards')
            self._last_step_ns = now_ns
            return
        self._last_step_ns = now_ns
        est = self.estimate
        if est is None:
            # nothing to steer by and no clock of the mission started yet: all stop
            duty, tau, status = [0.0] * self.n_jets, [0.0] * 6, None
        else:
            d, t, status = self.control.update(now_ns * 1e-9, est)
            duty, tau = d[:self.n_jets].tolist(), t.tolist()
        self.duty = duty
        self._duty_msg.data = duty
        self.duty_pub.publish(self._duty_msg)
        w = self._wrench_msg
        w.header.stamp = stamp_from_ns(round(est.stamp * 1e9)) if est is not None \
            else stamp_from_ns(now_ns)
        f, m = w.wrench.force, w.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = tau
        self.wrench_pub.publish(w)
        self._loop_rate.tick()
        if status is not None:
            self.control_status = status
            self._update_status(status)
        if self.on_step is not None:
            self.on_step(time.perf_counter_ns(), -1 if est is None else round(est.stamp * 1e9),
                         duty)

    # -- diagnostics ------------------------------------------------------------------------
    def _update_status(self, st: ControlStatus) -> None:
        """The node status, set only when what it says changes (the loop runs at 50 Hz)."""
        if self._refusal and self._refusal_reported:
            self._refusal = ''
        level = _LEVEL[int(st.level)]
        message = st.message
        if st.mode == 'mission' and not st.failsafe.tripped and message == 'ok':
            message = f'mission {self.mission.name}: {st.segment}'
        elif st.mode in ('done', 'aborted'):
            message = f'mission {st.mode}: {st.message}' if st.message else f'mission {st.mode}'
        elif st.mode == 'external' and message == 'ok':
            message = 'external setpoint'
        if self._refusal and level == OK:
            level, message = WARN, self._refusal
        key = (level, message, st.mode, st.segment, st.recovery, st.failsafe.code,
               self._refusal)
        if key == self._status_key:
            return
        self._status_key = key
        self.diag.set_status(level, message, mode=st.mode, segment=st.segment or 'none',
                             failsafe=st.failsafe.code or 'none',
                             failsafe_reason=st.failsafe.reason if st.failsafe.tripped
                             else 'none',
                             recovery=st.recovery,
                             mission=self.mission.name if self.mission else 'none',
                             last_refused_setpoint=self._refusal or 'none')

    def _control_status(self):
        """`<node>: control`: what the loop is doing now (computed at publication)."""
        now = self._now_ns()
        values: dict[str, object] = {}
        if self._estimate_rx_ns is not None:
            values['estimate age (s)'] = (now - self._estimate_rx_ns) * 1e-9
        if self._water_rx_ns is not None:
            values[f'{WATER_TOPIC} age (s)'] = (now - self._water_rx_ns) * 1e-9
        if self._motor_state_ns is not None:
            values['motor/state age (s)'] = (now - self._motor_state_ns) * 1e-9
        values['duty'] = ' '.join(f'{d:.4f}' for d in self.duty)
        st = self.control_status
        if st is not None:
            values.update(st.key_values())
            if st.thrust is not None:
                values['thrust (N)'] = ' '.join(f'{x:.3f}' for x in st.thrust)
        self._refusal_reported = True
        level, words = OK, []
        if self._estimate_rx_ns is None:
            level, words = WARN, [f'no estimate yet on {ESTIMATE_TOPIC}']
        if self._motor_state_ns is not None and \
                (now - self._motor_state_ns) * 1e-9 > self.p['motor_state_timeout']:
            level = worst(level, WARN)
            words.append('motor/state stale')
        if self._refusal:
            words.append(self._refusal)
            level = worst(level, WARN)
        return level, '; '.join(words) or 'ok', values


def main(args: list[str] | None = None) -> int:
    """Console script: 0 after SIGINT/SIGTERM, 2 when a parameter is refused at start-up."""
    return run_node(MainControlNode, args)


if __name__ == '__main__':
    sys.exit(main())
