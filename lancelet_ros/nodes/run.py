"""What every node module shares: the Jazzy `main()` and the error that names a parameter.

    def main(args: list[str] | None = None) -> int:
        return run_node(MyNode, args)

    if __name__ == '__main__':
        sys.exit(main())
"""
from __future__ import annotations

import os
import sys
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node


def param_error(node: Node, name: str, value: Any, why: str) -> ValueError:
    """ValueError "parameter 'name' of node 'node': value why", for a value refused at start-up
    (run_node turns it into exit status 2 with this message)."""
    return ValueError(f'parameter {name!r} of node {node.get_name()!r}: {value!r} {why}')


NO_CLOCK_HINT_AFTER = 5.0   # s of wall time on sim time without a /clock before the hint


def warn_without_clock(node: Node, after: float = NO_CLOCK_HINT_AFTER) -> None:
    """On sim time, log once if no /clock came within `after` s of wall time: the node's
    timers wait for it, so it would otherwise stay silent with no hint why."""
    def check() -> None:
        timer.cancel()
        if node.get_parameter('use_sim_time').value and \
                node.get_clock().now().nanoseconds == 0:
            node.get_logger().warning(
                f'no /clock after {after:g} s: this node runs on sim time (use_sim_time true, '
                'the default of config/nodes) and its timers wait for plant_node\'s /clock. '
                'Start plant_node (or `lancelet launch`), or pass -p use_sim_time:=false for '
                'the wall clock')
    timer = node.create_timer(after, check, clock=Clock(clock_type=ClockType.STEADY_TIME))


def run_node(factory: type[Node], args: list[str] | None = None) -> int:
    """The Jazzy main(): init, construct, spin until SIGINT/SIGTERM, destroy, shut down.

    Returns 0 after a signal (or an external shutdown), and 2 when the node refuses a
    parameter at start-up (a ValueError from its constructor, printed as one line on stderr).
    Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except ValueError as e:
            print(f'{factory.__name__}: {e}', file=sys.stderr, flush=True)
            return 2
        warn_without_clock(node)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT/SIGTERM shut the context down from rclpy's signal thread while spin was
        # between its ok() check and building the wait set: the signal's clean exit
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
