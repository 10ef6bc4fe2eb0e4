"""The in-process node graph behind `lancelet sim`: N nodes, one private Context, one executor.

Sim-time mode (default) runs in lock step, as fast as the CPU allows:

    for each tick t = t0 + k * period:
        driver step(t)          the plant integrates to t and publishes its outputs stamped t
        spin until idle         every message stamped <= t is delivered
        /clock <- t             every node's clock reaches t
        spin until idle         timers due at <= t fire and their outputs are delivered

"Idle" means a zero-timeout wait finds nothing ready: in one process Fast DDS delivers a
message inside `publish`, so nothing is in flight. Each tick's callbacks then run in an order
fixed by construction order, and two runs with the same seed give the same messages bit for bit.
The topics stay real DDS topics, so a recorder, or a node in another process, sees them.

Real-time mode (`sim_time=False`) is the vehicle's situation: every node on the wall clock,
the driver stepped by a wall timer, the executor spinning normally.

    graph = Graph()
    plant = graph.add(PlantNode)                   # context and use_sim_time are injected
    graph.add(SensorBoardNode, vehicle=...)
    graph.set_driver(plant, plant.step, period=0.005)
    stats = graph.run(duration=60.0)               # RunStats(sim_s, wall_s, rtf, ...)
    graph.shutdown()
"""
from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from lancelet_ros.nodes.simtime import ClockPublisher, sim_time_overrides

StepFn = Callable[[int], None]


@dataclass
class RunStats:
    """What a run did: sim seconds, wall seconds, real-time factor, ticks, callbacks."""

    sim_s: float
    wall_s: float
    ticks: int
    callbacks: int
    stopped_by: str  # 'duration', 'signal' or 'shutdown'

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0.0 else float('inf')


class Graph:
    """A private rclpy Context, its nodes, a SingleThreadedExecutor and the sim clock driver.

    `fast_clock` (sim time only) hands /clock to the in-process nodes' time sources directly
    instead of through one /clock subscription each; /clock is still published for recorders
    and other processes. It saves one callback per node per tick and gives the same results.
    """

    def __init__(self, sim_time: bool = True, fast_clock: bool = False,
                 domain_id: int | None = None, max_callbacks_per_tick: int = 100_000):
        self.sim_time = sim_time
        self.fast_clock = fast_clock and sim_time
        self.max_callbacks_per_tick = max_callbacks_per_tick
        self.context = Context()
        init_kwargs: dict = {'context': self.context,
                             'signal_handler_options': SignalHandlerOptions.NO}
        if domain_id is not None:
            init_kwargs['domain_id'] = domain_id
        rclpy.init(**init_kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []
        self.clock: ClockPublisher | None = None
        self._driver: Node | None = None
        self._step: StepFn | None = None
        self._period_ns = 0
        self._stop = threading.Event()
        self._time_sources: list = []
        self._callbacks = 0

    # building -----------------------------------------------------------------------------
    def node_kwargs(self, **kwargs: Any) -> dict:
        """Keyword arguments for a Node constructor in this graph (context, use_sim_time)."""
        overrides = list(kwargs.pop('parameter_overrides', []))
        if not any(p.name == 'use_sim_time' for p in overrides):
            overrides += sim_time_overrides(self.sim_time)
        return {'context': self.context, 'parameter_overrides': overrides, **kwargs}

    def add(self, node_or_factory: Any, *args: Any, **kwargs: Any) -> Node:
        """Add a node, or build one with `factory(*args, **node_kwargs(**kwargs))` and add it."""
        if isinstance(node_or_factory, Node):
            node = node_or_factory
            if node.context is not self.context:
                raise ValueError(f'node {node.get_name()!r} belongs to another Context')
        else:
            node = node_or_factory(*args, **self.node_kwargs(**kwargs))
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def set_driver(self, node: Node, step: StepFn, period: float) -> None:
        """The node that advances the world: `step(t_ns)` brings it to t_ns and publishes.

        In sim-time mode the graph calls it every `period` s of sim time and publishes /clock
        from `node`; in real-time mode a wall timer on `node` calls it with the wall time.
        """
        if not period > 0.0:
            raise ValueError(f'driver period must be > 0 s, got {period}')
        if node not in self.nodes:
            raise ValueError(f'driver {node.get_name()!r} must be added to the graph first')
        self._driver, self._step = node, step
        self._period_ns = round(period * 1e9)
        if self.sim_time:
            self.clock = ClockPublisher(node)
        else:
            node.create_timer(period, lambda: step(node.get_clock().now().nanoseconds))

    # spinning -----------------------------------------------------------------------------
    def spin_until_idle(self) -> int:
        """Run callbacks until a zero-timeout wait finds none ready; returns how many ran."""
        n = 0
        batch = 0
        while True:
            try:
                handler, _, _ = self.executor.wait_for_ready_callbacks(timeout_sec=0.0)
            except TimeoutException:
                # rclpy ends every zero-timeout batch with a timeout, even after work: idle
                # only when a fresh wait found nothing (callbacks may have readied timers)
                if batch == 0:
                    return n
                batch = 0
                continue
            handler()
            if handler.exception() is not None:
                raise handler.exception()
            n += 1
            batch += 1
            self._callbacks += 1
            if n > self.max_callbacks_per_tick:
                raise RuntimeError(f'more than {self.max_callbacks_per_tick} callbacks without '
                                   'going idle: a wall-clock timer or a feedback loop?')

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 5.0) -> bool:
        """Spin (wall clock) until predicate() is true or `timeout` s pass; returns predicate()."""
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return predicate()
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True

    def unmatched(self) -> list[str]:
        """Publishers in the graph with fewer matched subscriptions than the graph has."""
        subs: dict = {}
        for n in self.nodes:
            for s in n.subscriptions:
                subs[s.topic_name] = subs.get(s.topic_name, 0) + 1
        out = []
        for n in self.nodes:
            for p in n.publishers:
                want = subs.get(p.topic_name, 0)
                if p.get_subscription_count() < want:
                    out.append(f'{n.get_name()} -> {p.topic_name} '
                               f'({p.get_subscription_count()} of {want} subscriptions)')
        return out

    def wait_for_discovery(self, timeout: float = 5.0) -> None:
        """Block until every in-graph publisher has matched every in-graph subscription of its
        topic; raises RuntimeError naming the ones that did not (QoS mismatch?)."""
        if not self.spin_until(lambda: not self.unmatched(), timeout):
            raise RuntimeError(f'discovery incomplete after {timeout:.1f} s: '
                               + '; '.join(self.unmatched()))

    def _use_fast_clock(self) -> None:
        # The nodes keep use_sim_time = true; only the transport of /clock into them changes.
        self._time_sources = []
        for n in self.nodes:
            ts = getattr(n, '_time_source', None)
            if n is not self._driver and ts is not None and ts.ros_time_is_active:
                ts.detach_node()
                self._time_sources.append(ts)

    def run(self, duration: float, on_tick: Callable[[int], None] | None = None) -> RunStats:
        """Run for `duration` s (sim time, or wall time in real-time mode).

        SIGINT and SIGTERM stop the run after the current tick (when called from the main
        thread), so the caller can finish its recording; `stop()` does the same from code.
        """
        if self._step is None:
            raise RuntimeError('set_driver() must be called before run()')
        if not duration > 0.0:
            raise ValueError(f'duration must be > 0 s, got {duration}')
        self.wait_for_discovery()
        self._stop.clear()
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, lambda *_: self._stop.set())
        try:
            if self.sim_time:
                return self._run_sim(duration, on_tick)
            return self._run_realtime(duration, on_tick)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def stop(self) -> None:
        self._stop.set()

    def _run_sim(self, duration: float, on_tick) -> RunStats:
        if self.fast_clock and not self._time_sources:
            self._use_fast_clock()
        t0 = self.clock.now_ns
        end = t0 + round(duration * 1e9)
        t = t0
        ticks, cb0 = 0, self._callbacks
        w0 = time.perf_counter()
        stopped_by = 'duration'
        while t < end:
            if self._stop.is_set():
                stopped_by = 'signal'
                break
            if not self.context.ok():
                stopped_by = 'shutdown'
                break
            t = min(t + self._period_ns, end)
            self._step(t)
            self.spin_until_idle()
            msg = self.clock.publish(t)
            for ts in self._time_sources:
                ts.clock_callback(msg)
            self.spin_until_idle()
            ticks += 1
            if on_tick is not None:
                on_tick(t)
        wall = time.perf_counter() - w0
        return RunStats((t - t0) * 1e-9, wall, ticks, self._callbacks - cb0, stopped_by)

    def _run_realtime(self, duration: float, on_tick) -> RunStats:
        w0 = time.perf_counter()
        deadline = time.monotonic() + duration
        stopped_by = 'duration'
        while True:
            if self._stop.is_set():
                stopped_by = 'signal'
                break
            if not self.context.ok():
                stopped_by = 'shutdown'
                break
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.1))
            if on_tick is not None:
                on_tick(self._driver.get_clock().now().nanoseconds)
        wall = time.perf_counter() - w0
        return RunStats(wall, wall, 0, 0, stopped_by)

    # teardown -----------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Destroy the nodes, the executor and the context (idempotent)."""
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.nodes = []
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> Graph:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
