"""plant_node: the water and the vehicle, with the motor driver board emulated on the CAN bus.

A thin wrapper over `lancelet_ros.model.Vehicle` (RK4 at a fixed internal `step`) and
`lancelet_ros.canbus.MotorBoardEmulator` (docs/can.md). Each internal step of dt at time t:

    board.poll(t)                  MOTOR_COMMAND frames received up to t -> applied duties
    x <- vehicle.step(x, u, dt)    duty held over [t, t + dt]; the jets follow through the
                                   model's first-order thruster lag (time_constant)
    board.tick(t + dt)             heartbeat, board watchdog (zero duty when commands stop)
    board.send_status(t + dt, ..)  MOTOR_STATUS at the DBC period: pump speed and current from
                                   the lagged thruster level (`pump_readings`), supply voltage

Topics (truth, sensor QoS, stamped with the plant time t of the state they describe):
  truth/odom            nav_msgs/Odometry: pose of the CB in `odom` (ENU), orientation body
                        FLU -> ENU; twist = nu, the motion over ground in the body frame
                        (child frame `base_link_truth`, REP-105; not the estimate's
                        `base_link`); frames prefixed per vehicle (nodes.frames)
  truth/accel           geometry_msgs/AccelStamped, body frame: nu_dot = d/dt [u v w p q r]
                        (Fossen's; the inertial acceleration in body axes is nu_dot[:3] +
                        omega x v: what sensors.imu.specific_force computes from eta, nu, nu_dot)
  truth/water_velocity  geometry_msgs/TwistStamped, body frame: nu_r, velocity relative to the
                        water (differs from nu in a current; the pitot port needs it)
  truth/jets            sensor_msgs/JointState: name = jets, velocity = pump speed [rad/s],
                        effort = thrust [N], position empty
  /clock                rosgraph_msgs/Clock, when this node owns sim time (drive = sim)
  /diagnostics          status (sim time, real-time factor, CAN counts), rates

`drive` says who advances the plant:
  sim       this node owns sim time: a wall-clock timer advances it `step` at a time, at
            `real_time_factor` sim seconds per wall second, and publishes /clock (separate
            processes; the other nodes run with use_sim_time). With `clock_subscribers` N
            sim time stays at 0 until N nodes subscribe to /clock (at most
            CLOCK_WAIT_TIMEOUT of wall time): a node whose clock starts late would otherwise
            find a second or more of the run gone by at its first tick (`lancelet launch`
            sets N to the processes on sim time).
  clock     a timer on the node's clock (wall time, or someone else's /clock) steps the plant
            up to the clock's time. With `truth_subscribers` N its time starts only once N
            subscriptions to truth/odom have matched and no new subscription has matched its
            truth topics for START_SETTLE s (at most CLOCK_WAIT_TIMEOUT): while DDS matches
            new readers a publish can block for ~0.35 s (measured with the stack as
            processes), and a plant blocked that long misses the motor driver's status
            timeout, whose motor fault stops the mission (`lancelet launch --realtime` sets
            N to the processes that subscribe to the truth).
  external  nothing here: the owner calls `step(t_ns)`; `add_to_graph` does this for the
            in-process graph of `lancelet sim` (graph.py drives sim time and /clock).
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import AccelStamped, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from lancelet_ros.canbus import Fault, MotorBoardEmulator
from lancelet_ros.canbus.protocol import FAULT_SIGNALS
from lancelet_ros.gap.effects import apply_to_params, parse_effects, plant_effects
from lancelet_ros.model import fast
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.thrusters import PumpReadings
from lancelet_ros.model.vehicle import SimulationError, Vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.can_link import CAN_PARAMS, RPM_TO_RAD_S, load_protocol, open_can_bus
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics
from lancelet_ros.nodes.frames import Frames
from lancelet_ros.nodes.params import COMMON_PARAMS, ParamSpec, declare_parameters
from lancelet_ros.nodes.run import param_error, run_node
from lancelet_ros.nodes.simtime import ClockPublisher, uses_sim_time
from lancelet_ros.nodes.timing import TimerSchedule
from lancelet_ros.paths import vehicle_path

NODE_NAME = 'plant_node'
ODOM_TOPIC = 'truth/odom'
ACCEL_TOPIC = 'truth/accel'
WATER_TOPIC = 'truth/water_velocity'
JETS_TOPIC = 'truth/jets'
DRIVES = ('sim', 'clock', 'external')
CLOCK_WAIT_TIMEOUT = 30.0     # s of wall time the plant waits for its followers (either drive)
START_SETTLE = 1.0            # s drive clock waits after the last new truth subscription
# Driven by a clock (drive clock or external), a plant further behind it than this jumps
# ahead instead of integrating the whole gap in one callback (a stalled process must not
# freeze the graph).
MAX_CATCH_UP = 0.25   # s
_ALL_FAULTS = int(sum(FAULT_SIGNALS))

PARAMS = [
    ParamSpec('vehicle', 'lancelet_4jet', 'vehicle file (name in config/vehicles or a path)',
              read_only=True),
    ParamSpec('inject', [], "effects that make the truth differ from the file, in the --inject "
              "vocabulary (lancelet_ros.gap.effects), e.g. 'buoyancy_offset=0.05'; sensor_* "
              'effects are for sensor_board_node and ignored here', item_type=str,
              read_only=True),
    ParamSpec('step', 0.005, 'fixed internal integration step (s)', range=(1e-4, 0.05),
              read_only=True),
    ParamSpec('truth_rate', 200.0, 'rate of the truth topics (Hz); a whole number of steps '
              'per message', range=(0.1, 10000.0), read_only=True),
    ParamSpec('initial_depth', 0.0, 'initial depth of the CB (m, positive down)',
              range=(0.0, 1000.0), read_only=True),
    ParamSpec('initial_rpy', [0.0, 0.0, 0.0], 'initial roll, pitch, yaw, ZYX, ENU/FLU (rad)',
              range=(-2.0 * math.pi, 2.0 * math.pi), read_only=True),
    ParamSpec('drive', 'sim', 'who advances the plant: sim (owns sim time, publishes /clock), '
              'clock (follows the node clock), external (step() called by the owner)',
              choices=DRIVES, read_only=True),
    ParamSpec('real_time_factor', 1.0, 'drive sim: sim seconds per wall second',
              range=(0.01, 1000.0), read_only=True),
    ParamSpec('clock_subscribers', 0, 'drive sim: hold sim time at 0 until this many nodes '
              'subscribe to /clock (the nodes that follow it; at most '
              f'{CLOCK_WAIT_TIMEOUT:g} s of wall time); 0 = start at once',
              range=(0, 10000), read_only=True),
    ParamSpec('truth_subscribers', 0, 'drive clock: hold the plant until this many '
              'subscriptions to truth/odom have matched and the truth topics have matched no '
              f'new one for {START_SETTLE:g} s (at most {CLOCK_WAIT_TIMEOUT:g} s); 0 = start '
              'at once', range=(0, 10000), read_only=True),
    ParamSpec('board_watchdog_timeout', 0.2, "emulated board's own watchdog: zero duty when "
              'no valid MOTOR_COMMAND arrived for this long (s)', range=(0.01, 60.0)),
    ParamSpec('pump_max_speed', 10000.0, 'pump speed at full duty and nominal voltage (rpm)',
              range=(1.0, 32000.0), read_only=True),
    ParamSpec('pump_efficiency', 0.3, 'electrical to jet power efficiency of a pump (1)',
              range=(0.01, 1.0), read_only=True),
    ParamSpec('motor_faults', [], 'fault bits the emulated board reports per jet (canbus '
              'Fault: 1 overcurrent, 2 undervoltage, 4 overtemperature, 8 stall); [] none. A '
              'jet with a fault is not driven. Settable at run time to test failsafes',
              range=(0, _ALL_FAULTS), item_type=int),
    *CAN_PARAMS,
]

_HARD_FAULTS = int(Fault.OVERCURRENT | Fault.UNDERVOLTAGE | Fault.OVERTEMPERATURE | Fault.STALL)


def _fill(twist_or_accel: Any, v6: list[float]) -> None:
    """linear <- v6[0:3], angular <- v6[3:6] of a Twist or Accel."""
    lin, ang = twist_or_accel.linear, twist_or_accel.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = v6


class PlantNode(Node):
    """The simulated vehicle: CAN commands in, truth and (drive = sim) /clock out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = p = declare_parameters(self, PARAMS + COMMON_PARAMS)
        self.params_nominal, self.effects = self._load_vehicle()
        truth = apply_to_params(self.params_nominal, self.effects)
        self.vehicle = Vehicle(truth)
        self.jets = [t.name for t in truth.thrusters]
        self.n_jets = len(self.jets)
        if self.n_jets not in (3, 4):
            raise param_error(self, 'vehicle', p['vehicle'], f'has {self.n_jets} thrusters; the '
                         'motor board drives 3 or 4')
        self.dt = p['step']
        self.dt_ns = round(self.dt * 1e9)
        per_truth = 1.0 / (p['truth_rate'] * self.dt)
        self._truth_every = round(per_truth)
        if self._truth_every < 1 or abs(per_truth - self._truth_every) > 1e-6:
            raise param_error(self, 'truth_rate', p['truth_rate'], f'Hz is not a whole number of '
                         f'{self.dt:g} s steps per message (at most {1.0 / self.dt:g} Hz)')
        rpy = p['initial_rpy']
        if len(rpy) != 3:
            raise param_error(self, 'initial_rpy', rpy, 'needs 3 angles (roll, pitch, yaw)')
        self._check_motor_faults(p['motor_faults'])
        self.add_on_set_parameters_callback(self._on_set)

        protocol = load_protocol(self, p)
        self.bus = open_can_bus(self, p)
        self.board = MotorBoardEmulator(self.bus, protocol, n_jets=self.n_jets,
                                        watchdog_timeout=p['board_watchdog_timeout'])

        self.x = self.vehicle.initial_state(position=(0.0, 0.0, -p['initial_depth']), rpy=rpy)
        self.u = np.zeros(self.vehicle.n_u)
        self.thrust = np.zeros(self.n_jets)
        # pump speed (rpm) and current (A) per jet at the last status frame or truth sample
        self.speed_rpm = np.zeros(self.n_jets)
        self.current_a = np.zeros(self.n_jets)
        self._pump = PumpReadings(truth, p['pump_max_speed'], p['pump_efficiency'])
        self._lagged = [bool(tc > 0.0) for tc in self.vehicle.thrusters.time_constant]
        # Vehicle.step and Vehicle.accelerations without re-checking the plant's own state
        # (checked after every step) and arrays: the same kernels on the same numbers
        v = self.vehicle
        self._kernels = v.arrays
        self._work = fast.workspace(v.n_state, v.n_thrusters, v.n_fins, v.n_strips)
        self._scratch = (np.empty(v.n_state), np.empty(v.n_thrusters), np.empty(6),
                         np.empty(6), np.empty(v.n_fins), np.empty(6 + v.n_strips))
        if not fast.state_ok_nb(self.x):
            raise param_error(self, 'initial_depth', p['initial_depth'],
                              'gives a non-finite or diverged initial state')
        self.steps = 0
        # drive sim starts sim time at 0; otherwise the plant starts at its clock's time
        self._t_ns = 0 if p['drive'] == 'sim' else self.get_clock().now().nanoseconds
        self._overruns = 0
        self._on_wall_clock = p['drive'] != 'sim' and not uses_sim_time(self)
        self._wall0, self._sim0 = time.perf_counter(), self._t_ns
        self._rtf = float('nan')

        self._has_current = bool(np.any(self.vehicle.current != 0.0))
        self._make_messages()
        self.odom_pub = self.create_publisher(Odometry, ODOM_TOPIC, qos.SENSOR_PUBLISHER)
        self.accel_pub = self.create_publisher(AccelStamped, ACCEL_TOPIC, qos.SENSOR_PUBLISHER)
        self.water_pub = self.create_publisher(TwistStamped, WATER_TOPIC, qos.SENSOR_PUBLISHER)
        self.jets_pub = self.create_publisher(JointState, JETS_TOPIC, qos.SENSOR_PUBLISHER)

        self.clock: ClockPublisher | None = None
        # until when the plant's time may wait for its followers (None: it may start)
        wait = {'sim': p['clock_subscribers'], 'clock': p['truth_subscribers']}.get(p['drive'])
        self._start_wait_until: float | None = \
            time.monotonic() + CLOCK_WAIT_TIMEOUT if wait else None
        if p['drive'] == 'sim':
            self.clock = ClockPublisher(self, start_ns=self._t_ns)
            wall = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(self.dt / p['real_time_factor'], self.sim_callback, clock=wall)
        elif p['drive'] == 'clock':
            self._clock_timer = self.create_timer(self.dt, self.clock_callback)
            self._schedule = TimerSchedule(self.dt_ns)
            self._matched, self._matched_since = -1, time.monotonic()

        self.diag = Diagnostics(self, p['diagnostics_period'], hardware_id='plant')
        self._truth_rate = self.diag.add_frequency(ODOM_TOPIC, p['truth_rate'])
        self._cmd_rate = self.diag.add_frequency('CAN commands received',
                                                 1.0 / protocol.command_period, tolerance=0.5)
        self._rx_commands = 0
        self.diag.add_task('simulation', self._sim_status)
        self.diag.add_task('motor board', self._board_status)
        self.get_logger().info(
            f'{truth.name}: {self.n_jets} jets, step {self.dt:g} s, drive {p["drive"]}, CAN '
            f'{self.bus.description}' + (f', inject {self.effects}' if self.effects else ''))

    # -- set-up -----------------------------------------------------------------------------
    def _load_vehicle(self):
        try:
            nominal = load_vehicle(vehicle_path(self.p['vehicle']))
        except (OSError, ValueError) as e:
            raise param_error(self, 'vehicle', self.p['vehicle'], f'cannot be loaded: {e}') from e
        try:
            effects = parse_effects(self.p['inject'], nominal)
        except ValueError as e:
            raise param_error(self, 'inject', self.p['inject'], f'is refused: {e}') from e
        ignored = [str(e) for e in effects if e.is_sensor]
        if ignored:
            self.get_logger().info(f'sensor effects {ignored} are for sensor_board_node')
        return nominal, plant_effects(effects)

    def _check_motor_faults(self, faults: list[int]) -> None:
        if faults and len(faults) != self.n_jets:
            raise param_error(self, 'motor_faults', faults, f'needs {self.n_jets} values (one per '
                         f'jet {self.jets}) or []')

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        for prm in params:
            if prm.name == 'motor_faults':
                try:
                    self._check_motor_faults(list(prm.value))
                except ValueError as e:
                    return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    @property
    def now_ns(self) -> int:
        """Plant time (ns): the time of the state `x`."""
        return self._t_ns

    # -- stepping ---------------------------------------------------------------------------
    def step(self, t_ns: int) -> None:
        """Integrate up to t_ns in whole internal steps (the remainder waits for the next call),
        publishing the truth when due. The driver function of `Graph.set_driver`."""
        t_ns = int(t_ns)
        if t_ns < self._t_ns:
            self._t_ns = t_ns           # the clock restarted: go on from its time
            return
        if self.steps == 0 and self._on_wall_clock:
            # on the wall clock the plant's time starts at its first step, whatever the set-up
            # took, so its integration grid keeps its driver's phase (its outputs are not
            # late by the phase of its construction time)
            self._t_ns = t_ns - self.dt_ns
        elif (t_ns - self._t_ns) * 1e-9 > MAX_CATCH_UP and self.p['drive'] != 'sim':
            # far behind the clock: jump ahead instead of integrating the backlog in one call.
            # Before the first step the backlog is the set-up time (the plant's time starts
            # at its first step), later an overrun of the machine.
            self._overruns += self.steps > 0
            self._t_ns = t_ns - self.dt_ns
        while self._t_ns + self.dt_ns <= t_ns:
            self._step_once()

    def _step_once(self) -> None:
        t = self._t_ns * 1e-9
        board = self.board
        if board.poll(t):
            rx = board.stats['rx_commands']
            self._cmd_rate.tick(rx - self._rx_commands)
            self._rx_commands = rx
        n, u = self.n_jets, self.u
        duties = board.duties
        u[:n] = duties
        faults = self.p['motor_faults']
        if faults:
            # the board cuts a jet it reports a hard fault on
            u[:n][[bool(f & _HARD_FAULTS) for f in faults]] = 0.0
        self.x = self._integrate(self.x, u, t)
        self._t_ns += self.dt_ns
        self.steps += 1
        t = self._t_ns * 1e-9
        board.tick(t)
        status = board.status_due(t)
        truth = self.steps % self._truth_every == 0
        if status or truth:
            # the pump readings only where a status frame or truth/jets reports them, at the
            # lagged levels (thrusters.effective_level: the level state, or the clipped duty)
            s = self.x[13:13 + n].tolist()
            level = [s[i] if lag else min(max(d, -1.0), 1.0)
                     for i, (lag, d) in enumerate(zip(self._lagged, u[:n].tolist()))]
            self.speed_rpm, self.current_a = self._pump(level)
        if status:
            board.send_status(t, self.speed_rpm, self.current_a,
                              self.vehicle.params.environment.supply_voltage,
                              faults=faults or None)
        if truth:
            self.publish_truth()

    def _integrate(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Vehicle.step(x, u, dt, t): one RK4 step of the numba kernel; raises
        SimulationError (and reports it) on a non-finite input or a diverging state."""
        error = None
        if not all(map(math.isfinite, u.tolist())):
            error = SimulationError('non-finite input', t, x, u)
        else:
            out = np.empty(self.vehicle.n_state)
            fast.rk4_step_nb(x, u, self.dt, *self._kernels, out, *self._work)
            if fast.state_ok_nb(out):
                return out
            error = SimulationError('diverging state after a step', t + self.dt, out, u)
        self.diag.set_status(ERROR, f'simulation diverged: {error}')
        raise error

    def sim_callback(self) -> None:
        """drive sim: one step of sim time per wall timer tick, then /clock."""
        if self._start_wait_until is not None and not self._clock_followers_ready():
            return
        t = self.clock.now_ns + self.dt_ns
        self.step(t)
        self.clock.publish(t)

    def _clock_followers_ready(self) -> bool:
        """drive sim: whether sim time may start (clock_subscribers follow /clock)."""
        return self._may_start(self.clock.follower_count(), self.p['clock_subscribers'], True,
                               'clock_subscribers', 'nodes following /clock')

    def _truth_followers_ready(self) -> bool:
        """drive clock: whether the plant's time may start (truth_subscribers matched, and no
        new subscription to the truth for START_SETTLE s)."""
        now = time.monotonic()
        pubs = (self.odom_pub, self.accel_pub, self.water_pub, self.jets_pub)
        matched = sum(pub.get_subscription_count() for pub in pubs)
        if matched != self._matched:
            self._matched, self._matched_since = matched, now
        return self._may_start(self.odom_pub.get_subscription_count(),
                               self.p['truth_subscribers'],
                               now - self._matched_since >= START_SETTLE, 'truth_subscribers',
                               'subscriptions to truth/odom')

    def _may_start(self, n: int, want: int, settled: bool, param: str, what: str) -> bool:
        """Whether the plant's time may start: `want` (the parameter `param`) of `what` are
        there (n) and `settled`, or the wait has timed out (then with a warning)."""
        if n >= want and settled:
            self.get_logger().info(f'plant time starts: {n} {what}')
        elif time.monotonic() > self._start_wait_until:
            self.get_logger().warning(
                f'plant time starts with {n} of {param} {want} {what} after '
                f'{CLOCK_WAIT_TIMEOUT:g} s: the others will miss its beginning')
        else:
            return False
        self._start_wait_until = None
        return True

    def clock_callback(self) -> None:
        """drive clock: catch up with the node clock, to this tick's due time on the timer's
        schedule (TimerSchedule, as graph.py's driver): stepping to the moment the tick got
        the CPU would keep the phase of the first, late tick, and the truth of time t would go
        out up to a step after t (5.2 ms median measured with the stack as processes)."""
        if self._start_wait_until is not None and not self._truth_followers_ready():
            return
        self.step(self._schedule.due(self.get_clock().now().nanoseconds,
                                     self._clock_timer.time_until_next_call()))

    # -- truth ------------------------------------------------------------------------------
    def _accelerations(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle.accelerations(x, u) into scratch arrays: (nu_dot (6,), thrust (n,)),
        overwritten by the next call."""
        out, T, nu_r, nu_dot, delta, ws = self._scratch
        fast.derivatives_nb(self.x, self.u, *self._kernels, out, T, nu_r, nu_dot, delta, ws)
        return nu_dot, T

    def truth(self) -> dict[str, np.ndarray]:
        """True eta (position, q), nu, nu_r, nu_dot and thrust at the plant time."""
        nu_dot, T = self._accelerations()
        nu_dot, self.thrust = nu_dot.copy(), T.copy()
        q = self.x[3:7]
        nu = self.x[7:13]
        nu_r = nu.copy()
        if self._has_current:
            nu_r[:3] -= quat.rotate_inverse(q, self.vehicle.current)
        return {'position': self.x[0:3], 'q': q, 'nu': nu, 'nu_r': nu_r, 'nu_dot': nu_dot,
                'thrust': self.thrust}

    def _make_messages(self) -> None:
        # Built once and refilled: a message constructor costs ten times the field updates,
        # and publish() serialises at once, so reusing the object is safe.
        frames = Frames.of(self)
        body = frames.base_link_truth
        self._odom = Odometry()
        self._odom.header.frame_id = frames.odom
        self._odom.child_frame_id = body
        self._accel = AccelStamped()
        self._accel.header.frame_id = body
        self._water = TwistStamped()
        self._water.header.frame_id = body
        self._jets = JointState()
        self._jets.name = list(self.jets)

    def publish_truth(self) -> None:
        """Publish truth/odom, truth/accel, truth/water_velocity and truth/jets at the plant
        time (the values of `truth()`, as floats)."""
        nu_dot, T = self._accelerations()
        self.thrust = T.copy()
        x = self.x.tolist()
        nu = x[7:13]
        if self._has_current:
            nu_r = self.x[7:13].copy()
            nu_r[:3] -= quat.rotate_inverse(self.x[3:7], self.vehicle.current)
            nu_r = nu_r.tolist()
        else:
            nu_r = nu
        sec, nanosec = divmod(self._t_ns, 1_000_000_000)
        odom, accel, water, jets = self._odom, self._accel, self._water, self._jets
        for m in (odom, accel, water, jets):
            stamp = m.header.stamp
            stamp.sec, stamp.nanosec = sec, nanosec
        p, o = odom.pose.pose.position, odom.pose.pose.orientation
        p.x, p.y, p.z, o.w, o.x, o.y, o.z = x[0:7]     # ROS order is x, y, z, w: by name
        _fill(odom.twist.twist, nu)
        _fill(accel.accel, nu_dot.tolist())
        _fill(water.twist, nu_r)
        jets.velocity = [v * RPM_TO_RAD_S for v in self.speed_rpm]
        jets.effort = T.tolist()
        self.odom_pub.publish(odom)
        self.accel_pub.publish(accel)
        self.water_pub.publish(water)
        self.jets_pub.publish(jets)
        self._truth_rate.tick()

    # -- diagnostics ------------------------------------------------------------------------
    def _sim_status(self):
        wall = time.perf_counter()
        if wall > self._wall0:
            self._rtf = (self._t_ns - self._sim0) * 1e-9 / (wall - self._wall0)
        self._wall0, self._sim0 = wall, self._t_ns
        depth = -float(self.x[2])
        values = {'sim time (s)': self._t_ns * 1e-9, 'steps': self.steps,
                  'real-time factor': self._rtf, 'depth (m)': depth,
                  'applied duties': ' '.join(f'{d:.4f}' for d in self.u[:self.n_jets]),
                  'overruns': self._overruns, 'inject': ' '.join(map(str, self.effects))}
        if self._overruns:
            return WARN, f'{self._overruns} times behind the clock by > {MAX_CATCH_UP} s', values
        return OK, 'running', values

    def _board_status(self):
        values = self.board.stats
        values['board_state'] = self.board.state.name
        main = self.board.main_state
        values['main_board_state'] = main.name if main is not None else 'none'
        if not self.bus.up:
            return ERROR, f'bus down: {self.bus.last_error}', values
        if self.board.watchdog_tripped:
            return OK, 'watchdog: zero duty (no valid MOTOR_COMMAND)', values
        return OK, 'driving', values

    def destroy_node(self) -> None:
        self.bus.shutdown()
        super().destroy_node()


def add_to_graph(graph: Any, period: float | None = None, **kwargs: Any) -> PlantNode:
    """Add a plant_node to an in-process `Graph` as its driver (drive = external), stepped
    every `period` s (default: the plant's step). Returns the node."""
    overrides = list(kwargs.pop('parameter_overrides', []))
    overrides.append(Parameter('drive', Parameter.Type.STRING, 'external'))
    plant = graph.add(PlantNode, parameter_overrides=overrides, **kwargs)
    graph.set_driver(plant, plant.step, period or plant.dt)
    return plant


def main(args: list[str] | None = None) -> int:
    """Console script: 0 after SIGINT/SIGTERM, 2 when a parameter is refused at start-up."""
    return run_node(PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
