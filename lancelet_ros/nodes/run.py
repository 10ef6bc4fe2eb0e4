"""What every node module shares: the Jazzy `main()` and the error that names a parameter.

    def main(args: list[str] | None = None) -> int:
        return run_node(MyNode, args)

    if __name__ == '__main__':
        sys.exit(main())
"""
from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
from types import FrameType, TracebackType
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from lancelet_ros.nodes.cdr import fast_publishers
from lancelet_ros.nodes.executor import LeanExecutor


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


class _SignalsWithoutRaising:
    """SIGINT and SIGTERM at the Python level while a node spins: the first one does not raise.

    rclpy's own handler (installed by rclpy.init over these, and chaining to them) shuts the
    context down from its signal thread, which ends spin cleanly between callbacks. Python's
    default SIGINT handler would in addition raise KeyboardInterrupt wherever the main thread
    is; inside rclpy's take_message, which runs the message class's Python constructor to
    convert a taken message, that exception is swallowed and replaced by pybind11's
    "RuntimeError: Unable to convert call argument '0' to Python object": a node stopped by a
    signal then died with a traceback and exit status 1 (once in `lancelet launch`, on its stop
    after other benchmarks had loaded the machine). A second signal raises KeyboardInterrupt, for
    a node that did not stop on the first.
    """

    def __init__(self) -> None:
        self.count = 0
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.count > 1:
            raise KeyboardInterrupt

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handler)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


_TAKE_FRAMES = ('_take_subscription', '_take_subscription_now')


def taken_subscription(e: BaseException) -> tuple[str, str] | None:
    """(topic, message type) of the subscription whose take raised `e`, where an executor was
    taking a message (rclpy's `_take_subscription` frame in the traceback, or LeanExecutor's
    `_take_subscription_now`), else None."""
    tb: TracebackType | None = e.__traceback__
    while tb is not None:
        frame = tb.tb_frame
        sub = frame.f_locals.get('sub') if frame.f_code.co_name in _TAKE_FRAMES \
            else None
        if sub is not None and hasattr(sub, 'topic_name'):
            t = sub.msg_type
            return sub.topic_name, f'{t.__module__.split(".")[0]}/msg/{t.__name__}'
        tb = tb.tb_next
    return None


def _take_failure(node: Node, topic: str, msg_type: str, e: BaseException) -> str:
    """One line naming the topic, its type here and every type published on it."""
    try:
        pubs = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name} ({i.topic_type})'
                       for i in node.get_publishers_info_by_topic(topic)})
    except Exception:  # noqa: BLE001 - the context may be gone: the message without them
        pubs = []
    return (f'{node.get_name()}: a message on {topic} could not be taken as {msg_type} '
            f'({type(e).__name__}: {e}); publishers of {topic}: {", ".join(pubs) or "none seen"}')


STACKS_SIGNAL = signal.SIGUSR1


def run_node(factory: type[Node], args: list[str] | None = None) -> int:
    """The Jazzy main(): init, construct, spin until SIGINT/SIGTERM, destroy, shut down.

    Returns 0 after a signal (or an external shutdown), 2 when the node refuses a parameter at
    start-up (a ValueError from its constructor, printed as one line on stderr), and 1 when a
    message taken on a topic cannot be converted (one line naming the topic, its type and the
    types its publishers give it; Fast DDS delivers no message of another type, so this is not
    a foreign graph's same-named topic). A signal never surfaces as a traceback: see
    _SignalsWithoutRaising. Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE
    says otherwise.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # every thread's Python stack on stderr at SIGUSR1: a launcher about to kill a process
    # that outlived its stop timeout asks for it first, so the log says where it hung
    # (cli.launch.Launch.stop)
    faulthandler.register(STACKS_SIGNAL, all_threads=True)
    # the modules imported so far live as long as the process: out of the collector's sight,
    # as Graph.run does (done before the node exists, so no peer waits on it). A full
    # collection over them took 67 and 85 ms in the sensor board's and the estimator's
    # processes, a few control steps' worth of latency and jitter
    gc.collect()
    gc.freeze()
    signals = _SignalsWithoutRaising()
    signals.install()             # before rclpy.init, whose handler chains to these
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except ValueError as e:
            print(f'{factory.__name__}: {e}', file=sys.stderr, flush=True)
            return 2
        warn_without_clock(node)
        fast_publishers(node)
        executor = LeanExecutor()
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            executor.shutdown(timeout_sec=0.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT/SIGTERM shut the context down from rclpy's signal thread while spin was
        # between its ok() check and building the wait set: the signal's clean exit
        if rclpy.ok():
            raise
    except RuntimeError as e:
        where = taken_subscription(e)
        if where is None:
            raise
        if signals.count > 1:
            return 0              # a second signal's KeyboardInterrupt, inside the take
        print(_take_failure(node, *where, e), file=sys.stderr, flush=True)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        signals.restore()
        gc.unfreeze()
    return 0
