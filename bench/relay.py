"""The stack's sensor-to-CAN path with no work in it: the latency floor of per_node_processes.

    python -m lancelet_ros.bench.relay --ros-args -p role:=NODE -p vehicle:=V ...

`lancelet bench stack` starts one of these in place of each node of `lancelet launch
--realtime` (bench.stack.processes_run(floor=True): the same process names, parameters, start
order, CAN server and recorder). Each publishes what its node publishes on the path from a
truth sample to the MOTOR_COMMAND frame, with the same topics, types and QoS, at the same
times, and computes nothing:
- plant_node: a timer at the plant's step (plant_node's `step`) on the wall clock advances the
  integration grid up to the latest time on the timer's schedule and publishes truth/odom, truth/accel and
  truth/water_velocity (zeros) every truth period (`truth_rate`), stamped on the grid, as
  drive clock does; on CAN it is the motor board (canbus.board) with zero readings: command
  frames in, status and heartbeat frames out at their rates;
- sensor_board_node: pairs the three by stamp and publishes imu/data_raw stamped with it,
  the vehicle file's `link_latency` later, from a one-shot timer (at the IMU's rate);
- estimator_node: estimate/odom for each imu/data_raw, with its stamp;
- main_control_node: at the first estimate of each control period (`rate` of
  main_control_node), motor/duty and control/wrench (the estimate's stamp); the duties change
  at every step, so that the probe can tell one step's frame from the one before;
- motor_driver_node: each duty as a MOTOR_COMMAND frame (canbus.driver), the bus drained at
  the command rate.
The rest of the stack's traffic (diagnostics, magnetometer and pressures, motor/state, TF) is
not mirrored: the floor is the path's, and the stack's latency over it is the nodes' work plus
the load of their other messages.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import AccelStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp, stamp_from_ns
from lancelet_ros.nodes.params import default_of
from lancelet_ros.nodes.run import run_node

TRUTH = (('truth/odom', Odometry), ('truth/accel', AccelStamped),
         ('truth/water_velocity', TwistStamped))


def step_duties(k: int, n_jets: int) -> list[float]:
    """Duties of control step k: every jet's differs from its duty at step k - 1 by at least
    1/40."""
    return [((k + 3 * j) % 40 - 20) / 40.0 for j in range(n_jets)]


class RelayNode(Node):
    """One node of the floor's path; its role is the node it stands in for."""

    def __init__(self, **kwargs):
        super().__init__('relay', automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        role = self.get_parameter('role').value if self.has_parameter('role') else None
        roles = {'plant_node': self._plant, 'sensor_board_node': self._board,
                 'estimator_node': self._estimator, 'main_control_node': self._control,
                 'motor_driver_node': self._driver}
        if role not in roles:
            raise ValueError(f'parameter role: {role!r} is not one of {", ".join(roles)}')
        if self.has_parameter('use_sim_time') and self.get_parameter('use_sim_time').value:
            raise ValueError('parameter use_sim_time: the relays run on the wall clock only')
        from lancelet_ros.model.params import load_vehicle
        self.vehicle = load_vehicle(self.get_parameter('vehicle').value)
        self.clock = self.get_clock()
        roles[role]()

    def _bus(self):
        from lancelet_ros.canbus.bus import open_bus
        return open_bus(self.get_parameter('interface').value,
                        self.get_parameter('channel').value)

    # -- the roles --------------------------------------------------------------------------
    def _plant(self) -> None:
        from lancelet_ros.canbus.board import MotorBoardEmulator
        from lancelet_ros.nodes.plant_node import PARAMS
        n = len(self.vehicle.thrusters)
        self.board = MotorBoardEmulator(self._bus(), n_jets=n)
        dt_ns = round(default_of(PARAMS, 'step') * 1e9)
        every = max(1, round(1e9 / self.get_parameter('truth_rate').value / dt_ns))
        pubs = [(self.create_publisher(kind, topic, qos.SENSOR_PUBLISHER), kind())
                for topic, kind in TRUTH]
        zeros = [0.0] * n
        grid = [None, 0]           # time of the state (ns), steps

        def tick() -> None:
            # up to the latest time on the timer's schedule, as plant_node.clock_callback
            now = self.clock.now().nanoseconds
            if grid[0] is None:
                until = timer.time_until_next_call()
                grid[0] = (now if until is None else min(now, now + until - dt_ns)) - dt_ns
            while grid[0] + dt_ns <= now:
                grid[0] += dt_ns
                grid[1] += 1
                t = grid[0] * 1e-9
                self.board.poll(t)
                self.board.tick(t)
                self.board.send_status(t, zeros, zeros, 0.0)
                if grid[1] % every == 0:
                    stamp = stamp_from_ns(grid[0])
                    for pub, msg in pubs:
                        msg.header.stamp = stamp
                        pub.publish(msg)
        timer = self.create_timer(dt_ns * 1e-9, tick)

    def _board(self) -> None:
        from lancelet_ros.sensors import SensorSuite
        suite = SensorSuite.from_vehicle(self.vehicle, 0)
        latency_ns = round(suite.link_latency * 1e9)
        imu_period_ns = round(1e9 / suite.sensors['gyro'].rate)
        pub = self.create_publisher(Imu, 'imu/data_raw', qos.SENSOR_PUBLISHER)
        msg = Imu()
        parts: dict[int, int] = {}
        queue: list[int] = []
        last = [None]

        def deliver() -> None:
            timer.cancel()
            now = self.clock.now().nanoseconds
            while queue and queue[0] + latency_ns <= now:
                msg.header.stamp = stamp_from_ns(queue.pop(0))
                pub.publish(msg)
            if queue:
                timer.timer_period_ns = max(1, queue[0] + latency_ns - now)
                timer.reset()
        timer = self.create_timer(max(latency_ns, 1) * 1e-9, deliver, autostart=False)

        def collect(m) -> None:
            t = ns_from_stamp(m.header.stamp)
            parts[t] = parts.get(t, 0) + 1
            if parts[t] < len(TRUTH):
                return
            for k in [k for k in parts if k <= t]:
                del parts[k]
            if last[0] is not None and t - last[0] < imu_period_ns:
                return
            last[0] = t
            queue.append(t)
            if timer.is_canceled():
                wait = t + latency_ns - self.clock.now().nanoseconds
                if wait <= 0:
                    deliver()
                else:
                    timer.timer_period_ns = wait
                    timer.reset()
        for topic, kind in TRUTH:
            self.create_subscription(kind, topic, collect, qos.SENSOR_SUBSCRIPTION)

    def _estimator(self) -> None:
        pub = self.create_publisher(Odometry, 'estimate/odom', qos.SENSOR_PUBLISHER)
        msg = Odometry()

        def relay(m) -> None:
            msg.header.stamp = m.header.stamp
            pub.publish(msg)
        self.create_subscription(Imu, 'imu/data_raw', relay, qos.SENSOR_SUBSCRIPTION)

    def _control(self) -> None:
        from lancelet_ros.nodes.main_control_node import PARAMS
        period_ns = round(1e9 / default_of(PARAMS, 'rate'))
        n = len(self.vehicle.thrusters)
        duty_pub = self.create_publisher(Float64MultiArray, 'motor/duty', qos.RELIABLE)
        wrench_pub = self.create_publisher(WrenchStamped, 'control/wrench', qos.RELIABLE)
        duty, wrench = Float64MultiArray(), WrenchStamped()
        last = [None]

        def step(m) -> None:
            k = ns_from_stamp(m.header.stamp) // period_ns
            if last[0] is not None and k <= last[0]:
                return
            last[0] = k
            duty.data = step_duties(k, n)
            duty_pub.publish(duty)
            wrench.header.stamp = m.header.stamp
            wrench_pub.publish(wrench)
        self.create_subscription(Odometry, 'estimate/odom', step, qos.SENSOR_SUBSCRIPTION)

    def _driver(self) -> None:
        from lancelet_ros.canbus.driver import MotorDriver
        from lancelet_ros.nodes.motor_driver_node import PARAMS
        driver = MotorDriver(self._bus(), n_jets=len(self.vehicle.thrusters))

        def now() -> float:
            return self.clock.now().nanoseconds * 1e-9

        def drain() -> None:
            t = now()
            driver.tick(t)
            driver.poll(t)
        self.create_subscription(Float64MultiArray, 'motor/duty',
                                 lambda m: driver.command(m.data, now()), qos.RELIABLE)
        self.create_timer(1.0 / default_of(PARAMS, 'command_rate'), drain)
        # what lancelet launch waits for before it starts the plant (Process.ready)
        self.get_logger().info(f'relay of motor_driver_node on CAN '
                               f'{self.get_parameter("channel").value}')


def main(args: list[str] | None = None) -> int:
    """Console entry: the node is named after its role (`-p role:=NODE`)."""
    argv = list(sys.argv if args is None else args)
    role = next((a.split(':=', 1)[1] for a in argv if a.startswith('role:=')), None)
    if role:
        argv += ['-r', f'__node:={role}']
    return run_node(RelayNode, argv)


if __name__ == '__main__':
    sys.exit(main())
