"""motor_driver_node: duty cycles from main_control_node to the motor driver board over CAN.

A thin wrapper over `lancelet_ros.canbus.MotorDriver` (protocol, watchdog, back-off: docs/can.md).

Topics (relative names, so a namespace or remapping moves them):
  in   motor/duty    std_msgs/Float64MultiArray, reliable: one duty fraction per jet, each
                     finite in [-1, 1], in the vehicle file's thruster order. A message of the
                     wrong length, with a NaN/inf or a value outside [-1, 1], is refused: it
                     never reaches the bus, is counted (`duty_refused`) and named on /diagnostics.
  out  motor/state   sensor_msgs/JointState, sensor QoS: name = jet names, velocity = pump speed
                     [rad/s]; position and effort empty: JointState.effort is thrust [N] on
                     every lancelet topic (truth/jets), which the board does not measure; its
                     motor currents [A] are on /diagnostics (`motors`); stamped
                     with the node time of the poll that received the status frames.
  out  motor/faults  std_msgs/UInt8MultiArray, reliable, every bus tick: per jet in thruster
                     order the fault bits that must stop the vehicle: the board's hard faults
                     (canbus.Fault OVERCURRENT 1, UNDERVOLTAGE 2, OVERTEMPERATURE 4, STALL 8)
                     plus STATUS_LOST (128, this node's: the jet reported once, then nothing for
                     `status_timeout`). The board's WATCHDOG_TIMEOUT and COMMAND_ERROR bits are
                     consequences of missing or refused commands, not motor faults: they are on
                     /diagnostics only. 0 everywhere = healthy (main_control's failsafe trips on
                     any set bit).
  out  /diagnostics  `<node>: status` (watchdog, refusals, bus), `CAN link` (frame counts, each
                     malformed-frame kind), `motors` (per-jet readings and every fault bit by
                     name), rates of CAN command frames and motor/state.

Transmission: an accepted duty is sent at once (lowest latency from the control loop to the
bus); a bus timer at `command_rate` polls the status frames, runs the watchdog and the
heartbeat, sends a duty that arrived too soon after the previous frame (at most one frame per
half command period) and repeats the last duty when the control loop is slower than the
command rate. Repeats do not feed the watchdog: `watchdog_timeout` after the last accepted
duty message the driver sends zero duty. All times are the node clock (sim time aware).
"""
from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt8MultiArray

from lancelet_ros.canbus import Fault, MotorDriver
from lancelet_ros.canbus.protocol import FRAME_ERROR_KINDS
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.can_link import CAN_PARAMS, RPM_TO_RAD_S, load_protocol, open_can_bus
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, worst
from lancelet_ros.nodes.params import COMMON_PARAMS, ParamSpec, declare_parameters
from lancelet_ros.nodes.run import param_error, run_node
from lancelet_ros.nodes.simtime import now_stamp
from lancelet_ros.paths import vehicle_path

NODE_NAME = 'motor_driver_node'
DUTY_TOPIC = 'motor/duty'
STATE_TOPIC = 'motor/state'
FAULTS_TOPIC = 'motor/faults'

HARD_FAULTS = Fault.OVERCURRENT | Fault.UNDERVOLTAGE | Fault.OVERTEMPERATURE | Fault.STALL
STATUS_LOST = 128
"""motor/faults bit set by this node (not a DBC bit): a jet's status frames stopped."""
_HARD_FAULT_BITS = int(HARD_FAULTS)

PARAMS = [
    ParamSpec('vehicle', 'lancelet_4jet', 'vehicle file (name in config/vehicles or a path): '
              'jet names and count', read_only=True),
    ParamSpec('jet_names', [], "jet names in thruster order; [] = the vehicle file's",
              item_type=str, read_only=True),
    ParamSpec('n_jets', 0, 'number of jets (3 or 4); 0 = as many as jet_names / the vehicle',
              range=(0, 4), read_only=True),
    ParamSpec('watchdog_timeout', 0.2, 'zero duty when no valid motor/duty arrived for this '
              'long (s)', range=(0.01, 10.0)),
    ParamSpec('command_rate', 50.0, 'MOTOR_COMMAND frame rate and bus timer rate (Hz); the '
              'DBC cycle time is 20 ms', range=(1.0, 1000.0), read_only=True),
    ParamSpec('status_timeout', 0.1, 'a jet whose status frames stop for this long is '
              'reported STATUS_LOST (s)', range=(0.01, 10.0)),
    *CAN_PARAMS,
]


def jet_names(node: Node, p: dict[str, Any]) -> list[str]:
    """Jet names from `jet_names`, else the vehicle file; checked against `n_jets`."""
    names = list(p['jet_names'])
    if not names:
        try:
            params = load_vehicle(vehicle_path(p['vehicle']))
        except (OSError, ValueError) as e:
            raise param_error(node, 'vehicle', p['vehicle'], f'cannot be loaded: {e}') from e
        names = [t.name for t in params.thrusters]
    if len(set(names)) != len(names) or not all(names):
        raise param_error(node, 'jet_names', names, 'must be distinct non-empty names')
    if len(names) not in (3, 4):
        raise param_error(node, 'jet_names' if p['jet_names'] else 'vehicle', names,
                           f'gives {len(names)} jets; the motor board drives 3 or 4')
    if p['n_jets'] not in (0, len(names)):
        raise param_error(node, 'n_jets', p['n_jets'], f'differs from the {len(names)} jets '
                           f'{names}')
    return names


def fault_list(bits: int) -> str:
    """Fault bits as names ('' for none), STATUS_LOST included."""
    names = [f.name for f in Fault if f and bits & f]
    if bits & STATUS_LOST:
        names.append('STATUS_LOST')
    return ', '.join(names)


class MotorDriverNode(Node):
    """motor/duty -> MOTOR_COMMAND frames; MOTOR_STATUS frames -> motor/state, motor/faults."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMS + COMMON_PARAMS)
        self.jets = jet_names(self, self.p)
        self.n_jets = len(self.jets)
        protocol = load_protocol(self, self.p)
        self.period = 1.0 / self.p['command_rate']
        self.bus = open_can_bus(self, self.p)
        self.driver = MotorDriver(self.bus, protocol, n_jets=self.n_jets,
                                  watchdog_timeout=self.p['watchdog_timeout'])
        self._pending: tuple[float, ...] | None = None
        self._last_tx: float | None = None
        self._last_duty_rx: float | None = None
        self._last_refusal = ''
        self._seen_status = [False] * self.n_jets
        self._status_count = 0
        self._tx_count = 0
        self._status_key: tuple | None = None

        self.diag = Diagnostics(self, self.p['diagnostics_period'], hardware_id='motor_board')
        self.diag.count('duty_refused', 0)
        self.diag.count('duty_accepted', 0)
        self._tx_rate = self.diag.add_frequency('CAN command frames', self.p['command_rate'])
        self._state_rate = self.diag.add_frequency(
            STATE_TOPIC, min(self.p['command_rate'], 1.0 / protocol.status_period))
        self.diag.add_task('CAN link', self._link_status)
        self.diag.add_task('motors', self._motor_status)

        # built once and refilled (publish serialises at once): a new message costs more
        # than the fields it carries
        self._state_msg = JointState(name=list(self.jets))
        self._faults_msg = UInt8MultiArray()
        self._faults_msg.layout.dim = [MultiArrayDimension(label='jets', size=self.n_jets,
                                                           stride=self.n_jets)]
        self.state_pub = self.create_publisher(JointState, STATE_TOPIC, qos.SENSOR_PUBLISHER)
        self.faults_pub = self.create_publisher(UInt8MultiArray, FAULTS_TOPIC, qos.RELIABLE)
        self.create_subscription(Float64MultiArray, DUTY_TOPIC, self.duty_callback, qos.RELIABLE)
        self.create_timer(self.period, self.bus_callback)
        self._flush = self.create_timer(0.5 * self.period, self.flush_callback)
        self._flush.cancel()                  # armed by duty_callback when it holds a duty
        self.get_logger().info(f'{self.n_jets} jets {self.jets} on CAN {self.bus.description}, '
                               f'commands at {self.p["command_rate"]:g} Hz, watchdog '
                               f'{self.p["watchdog_timeout"]:g} s')

    # -- time -------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- callbacks --------------------------------------------------------------------------
    def duty_callback(self, msg: Float64MultiArray) -> None:
        """Validate a duty command; send it now, or at the next bus tick if a frame just left."""
        now = self._now()
        try:
            duties = self.driver.protocol.check_duties(msg.data)
            if len(duties) != self.n_jets:
                raise ValueError(f'expected {self.n_jets} duties ({", ".join(self.jets)}), '
                                 f'got {len(duties)}')
        except ValueError as e:
            n = self.diag.count('duty_refused')
            self._last_refusal = f'refused motor/duty {list(msg.data)}: {e}'
            self.get_logger().warning(f'{self._last_refusal} ({n} refused so far)',
                                      throttle_duration_sec=1.0)
            return
        self.diag.count('duty_accepted')
        self._last_duty_rx = now
        last = self._last_tx
        if last is not None and 0.0 <= now - last < 0.5 * self.period:
            # rate limit: frames at least half a period apart. The latest duty goes out when
            # that half period is over (a one-shot timer), not at the next bus tick: a loop at
            # the command rate whose steps fall within half a period after the tick would
            # otherwise wait for the tick at every step once one frame had left from it
            self._pending = duties
            if self._flush.is_canceled():
                self._flush.timer_period_ns = max(1, round((last + 0.5 * self.period - now)
                                                           * 1e9))
                self._flush.reset()
            return
        self._pending = None
        self._command(duties, now)

    def flush_callback(self) -> None:
        """One shot, half a period after the last frame: send the duty held by the rate limit."""
        self._flush.cancel()
        if self._pending is not None and not self.driver.watchdog_active:
            self._command(self._pending, self._now())
        self._pending = None

    def bus_callback(self) -> None:
        """Bus upkeep, watchdog, heartbeat, repeated duty, status in, state out."""
        now = self._now()
        if self._last_tx is not None and now < self._last_tx:
            self._last_tx = None         # sim time restarted
        self.driver.tick(now)
        if self._pending is not None and not self.driver.watchdog_active:
            if now - self._last_tx >= 0.5 * self.period:
                self._flush.cancel()
                self._command(self._pending, now)
                self._pending = None
        elif (self._last_tx is None or now - self._last_tx >= 1.5 * self.period) \
                and self.driver.repeat(now):
            # the control loop is slower than the command rate: the frame stays cyclic
            self._last_tx = now
        if self.driver.watchdog_active:
            self._pending = None
        if self.driver.poll(now):
            self._publish_state()
        faults = self.fault_bits(now)
        self._publish_faults(faults)
        self._count_tx()
        self._set_status(now, faults)

    # -- internals --------------------------------------------------------------------------
    def _command(self, duties: tuple[float, ...], now: float) -> None:
        if self.driver.command(duties, now):
            self._last_tx = now

    def _count_tx(self) -> None:
        count = self.driver.count
        total = count('tx_commands') + count('tx_repeats') + count('tx_zero_commands')
        self._tx_rate.tick(total - self._tx_count)
        self._tx_count = total

    def _publish_state(self) -> None:
        s = self.driver.count('rx_status')
        if s == self._status_count:
            return                      # frames arrived, but no status among them
        self._status_count = s
        motors = self.driver.motor_state
        for m in motors:
            if m.stamp is not None:
                self._seen_status[m.jet] = True
        msg = self._state_msg
        msg.header.stamp = now_stamp(self)
        msg.velocity = [m.speed_rpm * RPM_TO_RAD_S for m in motors]
        self.state_pub.publish(msg)
        self._state_rate.tick()

    def fault_bits(self, now: float) -> list[int]:
        """motor/faults payload: hard fault bits per jet, STATUS_LOST for a silent jet."""
        out = []
        for m in self.driver.motor_state:
            bits = int(m.faults) & _HARD_FAULT_BITS           # plain ints: IntFlag & is slow
            if self._seen_status[m.jet] and m.age(now) > self.p['status_timeout']:
                bits |= STATUS_LOST
            out.append(bits)
        return out

    def _publish_faults(self, faults: list[int]) -> None:
        msg = self._faults_msg
        msg.data = faults
        self.faults_pub.publish(msg)

    def _set_status(self, now: float, faults: list[int]) -> None:
        """The node status from the tick's state; `faults`: fault_bits(now)."""
        level, words = OK, []
        if self.driver.watchdog_active:
            had = self._last_duty_rx is not None
            level = worst(level, WARN if had else OK)
            words.append('watchdog: zero duty, motor/duty stopped' if had
                         else 'idle: no motor/duty yet')
        if not self.bus.up:
            level = worst(level, ERROR)
            words.append(f'CAN bus down ({self.bus.last_error}), reopening')
        if any(faults):
            level = worst(level, ERROR)
            words.append('motor fault: ' + '; '.join(
                f'{j}: {fault_list(b)}' for j, b in zip(self.jets, faults) if b))
        if self._last_refusal:
            words.append(self._last_refusal)
        # the status changes far more seldom than the bus ticks: set it only when it does
        key = (level, tuple(words), self.driver.watchdog_active, self.driver.duties)
        if key == self._status_key:
            return
        self._status_key = key
        self.diag.set_status(level, '; '.join(words) or 'driving',
                             watchdog_active=self.driver.watchdog_active,
                             duties=' '.join(f'{d:.4f}' for d in self.driver.duties))

    def _link_status(self):
        s = self.driver.stats
        malformed = sum(s[f'rx_{kind}'] for kind in FRAME_ERROR_KINDS)
        values = dict(s)
        values['rx_malformed'] = malformed
        board = self.driver.board_state
        values['board_state'] = board.name if board is not None else 'none'
        values['board_heartbeat_age'] = self.driver.board_heartbeat_age(self._now())
        if not self.bus.up:
            return ERROR, f'bus down: {self.bus.last_error}', values
        if board is None:
            return WARN, 'no heartbeat from the motor board', values
        if malformed:
            return OK, f'{malformed} malformed frames ignored (last: {s["last_frame_error"]})', \
                values
        return OK, 'ok', values

    def _motor_status(self):
        now = self._now()
        values: dict[str, object] = {}
        level = OK
        bits = self.fault_bits(now)
        for name, m, b in zip(self.jets, self.driver.motor_state, bits):
            values[f'{name} speed (rpm)'] = m.speed_rpm
            values[f'{name} current (A)'] = m.current_a
            values[f'{name} voltage (V)'] = m.voltage_v
            values[f'{name} faults'] = fault_list(int(m.faults) | b) or 'none'
            values[f'{name} status age (s)'] = m.age(now)
            if b:
                level = ERROR
        msg = 'motor fault' if level == ERROR else 'ok' if all(self._seen_status) \
            else 'waiting for status frames'
        return level, msg, values

    def destroy_node(self) -> None:
        """Stop the motors (one zero-duty frame, best effort), release the bus, destroy."""
        if self.bus.up:
            self.driver.command((0.0,) * self.n_jets, self._now())
        self.bus.shutdown()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script: 0 after SIGINT/SIGTERM, 2 when a parameter is refused at start-up."""
    return run_node(MotorDriverNode, args)


if __name__ == '__main__':
    sys.exit(main())
