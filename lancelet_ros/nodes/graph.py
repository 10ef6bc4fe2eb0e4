"""The in-process node graph behind `lancelet sim`: N nodes, one private Context, one executor.

Sim-time mode (default) runs in lock step, as fast as the CPU allows:

    for each tick t = t0 + k * period:
        driver step(t)          the plant integrates to t and publishes its outputs stamped t
        deliver                 every message published so far is taken and its callback run
        clocks <- t, /clock     every node's clock reaches t (and /clock is published)
        timers                  timers due at t fire, in node order; each one's outputs are
                                delivered before the next timer fires

Delivery is the graph's own dispatcher (`dispatch='lockstep'`, the default). It keeps the
middleware: publishers publish through rmw_fastrtps_cpp and subscriptions take from it, as an
executor does. What it leaves out is the wait set, which rclpy rebuilds in Python on every
wait (about 0.65 ms with a node's parameter services and QoS event handlers; lock step needs
several per tick). Instead the graph notes the topic each in-graph publisher writes to, and
takes from that topic's in-graph subscriptions right away: Fast DDS delivers a message from a
writer to a reader of the same process inside `publish`, so nothing is in flight once it
returns (checked at the first run). Timers are the nodes' own rcl timers, asked
`is_timer_ready` once the clocks are set. Service requests are taken and answered every
`service_period`; messages from other processes are taken every tick from the subscriptions
that have outside publishers; client responses, QoS events and guard conditions are served by
the rclpy executor at idle points every `housekeeping_period`. Callback order is fixed by node
order, creation order and publication order, so two runs with the same seed give the same
messages bit for bit. `dispatch='executor'` runs every step with the SingleThreadedExecutor
instead, five times slower or more. Both deliver every message stamped t before the timers due
at t; they differ where a timer and a message meet at one instant: the executor may fire a
timer due at t before the outputs of another timer due at t reach it, the lock step never does
(so a 50 Hz loop synced to a sample taken at t sees that sample).

Real-time mode (`sim_time=False`) is the vehicle's situation: every node on the wall clock,
the driver stepped by a wall timer. With `dispatch='lockstep'` the same dispatcher fires the
due timers, delivers their outputs and sleeps until the next timer is due (about half the CPU
of the executor, which saturates a core with the full stack); with 'executor' the
SingleThreadedExecutor spins normally. On a machine slower than the wall clock the run goes
on: each pass fires every ready timer once, and rcl moves a late timer to its next period in
the future (no burst of catch-up calls, as with rclpy's executor). How late each timer fired
is counted per node (`Graph.timing`, lancelet_ros.nodes.timing): a node with a `diag`
(Diagnostics) reports it on /diagnostics, WARN while ticks are late by a period or more.
The stop request (signal, `stop()`, the deadline) is checked between callbacks, so a run
ends within a tick of it however slow the callbacks are.

    graph = Graph()
    plant = graph.add(PlantNode)                   # context and use_sim_time are injected
    graph.add(SensorBoardNode, vehicle=...)
    graph.set_driver(plant, plant.step, period=0.005)
    stats = graph.run(duration=60.0)               # RunStats(sim_s, wall_s, rtf, ...)
    graph.shutdown()
"""
from __future__ import annotations

import collections
import gc
import inspect
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.cdr import fast_publishers
from lancelet_ros.nodes.diagnostics import OK, WARN
from lancelet_ros.nodes.simtime import ClockPublisher, sim_time_overrides
from lancelet_ros.nodes.timing import TimerLateness, TimerSchedule, node_report, summarise

StepFn = Callable[[int], None]
DISPATCH = ('lockstep', 'executor')
# On the wall clock the rclpy executor never goes idle (timers fall due while it waits), so
# housekeeping runs at most this many of its callbacks at a time.
_REALTIME_HOUSEKEEPING_CALLBACKS = 8
# callbacks a feedback loop runs on after the limit, to name the topics that keep it going
_LOOP_SAMPLE = 200


STOP_REASONS = ('duration', 'SIGINT', 'SIGTERM', 'shutdown', 'error')


@dataclass
class RunStats:
    """What a run did: sim seconds, wall seconds, real-time factor, ticks, callbacks.

    `stopped_by` is one of STOP_REASONS or the reason given to `Graph.stop` (e.g.
    'mission done'); `ticks_after_stop` counts driver ticks between the stop request and the
    end of the run (0 or 1 when the request is honoured at once); `timing` is the real-time
    lateness summary (lancelet_ros.nodes.timing.summarise), None on sim time.
    """

    sim_s: float
    wall_s: float
    ticks: int
    callbacks: int
    stopped_by: str
    ticks_after_stop: int = 0
    timing: dict | None = None

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0.0 else float('inf')


class GraphRunError(RuntimeError):
    """A run that ended in an error (a feedback loop, a callback that raised); `stats` holds
    what the run did up to then, so the caller can still write its files."""

    def __init__(self, message: str, stats: RunStats):
        super().__init__(message)
        self.stats = stats


class _GraphExecutor(SingleThreadedExecutor):
    """The rclpy executor, told by its nodes when they create or destroy an entity (rclpy
    calls `wake` then), so the lock-step dispatcher knows when to refresh its lists."""

    def __init__(self, context: Context, on_change: Callable[[], None]):
        self._on_change = on_change
        super().__init__(context=context)

    def wake(self) -> None:
        self._on_change()
        super().wake()


class _Lockstep:
    """Takes messages and fires timers of the graph's nodes without a wait set.

    `pending` is the FIFO of topics, one entry per publication since the last delivery;
    `deliver` takes one message from each in-graph subscription of each entry and runs its
    callback, which may publish again. `fire_timers` runs the ready timers in node order.
    """

    def __init__(self, graph: Graph):
        self._graph = graph
        self.pending: collections.deque[str] = collections.deque()
        self.stale = True
        self.callbacks = 0
        self._subs: dict[str, list[Subscription]] = {}
        self._timers: list = []
        self._lateness: list[TimerLateness] = []
        self._external: list[Subscription] = []
        self._services: list = []
        self.tasks_waiting = False

    def refresh(self) -> None:
        """Re-read every node's subscriptions, timers and publishers."""
        self.stale = False
        subs: dict[str, list[Subscription]] = {}
        timers, services, lateness = [], [], []
        for node in self._graph.nodes:
            for sub in node.subscriptions:
                subs.setdefault(sub.topic_name, []).append(sub)
            timers.extend(node.timers)
            lateness.extend(self._graph.lateness_of(tmr, node) for tmr in node.timers)
            services.extend(node.services)
            for pub in node.publishers:
                if getattr(pub.publish, 'lockstep', None) is not self:
                    self._note_topic(pub)
        self._subs = subs
        self._timers = timers
        self._lateness = lateness
        self._services = services

    def _note_topic(self, pub: Any) -> None:
        # The message still goes through the publisher's rmw publish; the graph only learns
        # which topic now has data for its subscriptions.
        publish, note, topic = pub.publish, self.pending.append, pub.topic_name

        def publish_and_note(msg: Any) -> None:
            publish(msg)
            note(topic)

        publish_and_note.lockstep = self
        pub.publish = publish_and_note

    def _spawn(self, result: Any) -> None:
        # an async callback returned its coroutine: the rclpy executor runs it (end of tick)
        if inspect.iscoroutine(result):
            self._graph.executor.create_task(result)
            self.tasks_waiting = True

    def serve_services(self) -> int:
        """Answer the requests waiting at the graph's services (parameter services too), as
        the executor does: take, call, send the response. Returns requests served."""
        if self.stale:
            self.refresh()
        n = 0
        for srv in self._services:
            while True:
                try:
                    taken = srv.handle.service_take_request(srv.srv_type.Request)
                except InvalidHandle:
                    self.stale = True
                    break
                if taken is None or taken[1] is None:
                    break
                request, header = taken
                response = srv.callback(request, srv.srv_type.Response())
                if inspect.iscoroutine(response):
                    raise RuntimeError(f'service {srv.srv_name}: async service callbacks are '
                                       "not supported in lock step (use dispatch='executor')")
                srv.send_response(response, header)
                n += 1
        self.callbacks += n
        return n + (self.deliver() if n else 0)

    def take_all(self) -> int:
        """Take everything queued in every in-graph subscription (messages from outside the
        graph, or published before the dispatcher noted the topic); returns callbacks run."""
        if self.stale:
            self.refresh()
        self.pending.clear()
        external = self._external
        self._external = [sub for subs in self._subs.values() for sub in subs]
        try:
            return self.poll_external()
        finally:
            self._external = external

    def find_external(self) -> None:
        """Note the subscriptions that also match publishers outside the graph (another
        process or Context): `poll_external` takes from them every tick."""
        if self.stale:
            self.refresh()
        inside: dict[str, int] = {}
        for node in self._graph.nodes:
            for pub in node.publishers:
                inside[pub.topic_name] = inside.get(pub.topic_name, 0) + 1
        self._external = [sub for topic, subs in self._subs.items() for sub in subs
                          if sub.get_publisher_count() > inside.get(topic, 0)]
        if self._external:
            self._graph.note_twins()

    def poll_external(self) -> int:
        """Take whatever came from outside the graph into the subscriptions that have such
        publishers; returns callbacks run (none when nothing outside publishes)."""
        n = 0
        for sub in self._external:
            while True:
                try:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    self.stale = True
                    break
                if taken is None:
                    break
                if sub._callback_type is Subscription.CallbackType.MessageOnly:
                    r = sub.callback(taken[0])
                else:
                    r = sub.callback(*taken)
                if r is not None:
                    self._spawn(r)
                n += 1
        self.callbacks += n
        return n + (self.deliver() if n else 0)

    def deliver(self) -> int:
        """Deliver every pending publication, and whatever the callbacks publish in turn.

        One take per subscription per noted publication: Fast DDS has put exactly that
        message into each matched in-graph reader inside `publish` (none if the QoS does not
        match), so nothing is left behind and no take comes back empty.
        """
        pending, n = self.pending, 0
        limit = self._graph.max_callbacks_per_tick
        message_only = Subscription.CallbackType.MessageOnly
        tally: collections.Counter | None = None
        while pending:
            if self.stale:
                self.refresh()
            topic = pending.popleft()
            if tally is not None:
                tally[topic] += 1
            for sub in self._subs.get(topic, ()):
                try:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    self.stale = True   # destroyed by a callback: skip it from now on
                    continue
                if taken is None:
                    continue
                if sub._callback_type is message_only:
                    r = sub.callback(taken[0])
                else:
                    r = sub.callback(*taken)
                if r is not None:
                    self._spawn(r)
                n += 1
            if n > limit:
                if tally is None:
                    # go on a little to see which topics keep the loop going
                    tally, limit = collections.Counter(), n + _LOOP_SAMPLE
                    continue
                self.callbacks += n
                raise RuntimeError(
                    f'more than {self._graph.max_callbacks_per_tick} callbacks without going '
                    'idle: a feedback loop between subscriptions? Publications in its last '
                    f'{_LOOP_SAMPLE} callbacks: ' + self._loop_callbacks(tally))
        self.callbacks += n
        return n

    def _loop_callbacks(self, tally: collections.Counter) -> str:
        """'topic x N (node, node)' for the busiest topics of a feedback loop."""
        names = {id(sub): node.get_name() for node in self._graph.nodes
                 for sub in node.subscriptions}
        parts = []
        for topic, count in tally.most_common(4):
            takers = ', '.join(names.get(id(s), '?') for s in self._subs.get(topic, ()))
            parts.append(f'{topic} x {count} (to {takers or "no subscription"})')
        return '; '.join(parts)

    def fire_due(self) -> int:
        """Wall clock: fire each ready timer once, in node order, delivering its outputs
        before the next, and record how late it fired. A timer that is ready again right away
        (the machine is behind) waits for the next pass; rcl has moved it to its next future
        period, so it never bursts. Stops early when the run is asked to stop. Returns
        callbacks run."""
        if self.stale:
            self.refresh()
        total, stop, run_start_ns = 0, self._graph._stop, self._graph.run_start_ns
        for tmr, lateness in zip(self._timers, self._lateness):
            if stop.is_set():
                break
            try:
                handle = tmr.handle
                if not handle.is_timer_ready():
                    continue
                late_ns = -handle.time_until_next_call()
                handle.call_timer()
            except InvalidHandle:
                self.stale = True
                continue
            now_ns = time.monotonic_ns()
            # a timer due before the run began is late only by the time since (set-up is
            # not an overrun)
            lateness.record(min(late_ns, now_ns - run_start_ns), now_ns)
            r = tmr.callback()
            if r is not None:
                self._spawn(r)
            self.callbacks += 1
            total += 1 + self.deliver()
        return total

    def fire_timers(self) -> int:
        """Sim time: fire every ready timer in node order, delivering each one's outputs
        before the next.

        Then again for the timers that fired (a period shorter than the tick is due more than
        once), and for all of them after an entity change (a callback created a timer): within
        a tick the time stands still, so a timer found not ready stays so. Returns callbacks.
        (On the wall clock time does not stand still: `fire_due` fires each timer once.)
        """
        if self.stale:
            self.refresh()
        candidates, total = self._timers, 0
        while candidates:
            fired = []
            for tmr in candidates:
                try:
                    handle = tmr.handle
                    if not handle.is_timer_ready():
                        continue
                    handle.call_timer()
                except InvalidHandle:
                    self.stale = True
                    continue
                r = tmr.callback()
                if r is not None:
                    self._spawn(r)
                self.callbacks += 1
                total += 1 + self.deliver()
                fired.append(tmr)
            if self.stale:
                self.refresh()
                candidates = self._timers
            else:
                candidates = fired
            if total > self._graph.max_callbacks_per_tick:
                raise RuntimeError(f'more than {self._graph.max_callbacks_per_tick} callbacks '
                                   'in one tick: a timer faster than the clock tick?')
        return total


class Graph:
    """A private rclpy Context, its nodes, an executor and the sim clock driver.

    `fast_clock` (sim time only, default) hands the sim time to the in-process nodes' time
    sources directly instead of through one /clock subscription each; /clock is still
    published for recorders and other processes. It saves one callback per node per tick and
    gives the same results. `dispatch` is 'lockstep' (default, see the module docstring) or
    'executor'. In lock step, service requests (parameter services included) are answered
    every `service_period` s, and every `housekeeping_period` s the rclpy executor serves
    the rest (client responses, QoS events, guard conditions) and the graph looks for
    publishers outside it (s of sim time, or of wall time in real-time mode).
    """

    def __init__(self, sim_time: bool = True, fast_clock: bool = True,
                 domain_id: int | None = None, max_callbacks_per_tick: int = 100_000,
                 dispatch: str = 'lockstep', service_period: float = 0.1,
                 housekeeping_period: float = 1.0):
        if dispatch not in DISPATCH:
            raise ValueError(f'dispatch must be one of {", ".join(DISPATCH)}, got {dispatch!r}')
        for name, value in (('service_period', service_period),
                            ('housekeeping_period', housekeeping_period)):
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0 s, got {value}')
        self.service_period = service_period
        self.sim_time = sim_time
        self.fast_clock = fast_clock and sim_time
        self.dispatch = dispatch
        self.housekeeping_period = housekeeping_period
        self.max_callbacks_per_tick = max_callbacks_per_tick
        self.context = Context()
        init_kwargs: dict = {'context': self.context,
                             'signal_handler_options': SignalHandlerOptions.NO}
        if domain_id is not None:
            init_kwargs['domain_id'] = domain_id
        rclpy.init(**init_kwargs)
        self.nodes: list[Node] = []
        self._lockstep = _Lockstep(self)
        self.executor = _GraphExecutor(self.context, self._entities_changed)
        self.clock: ClockPublisher | None = None
        self._driver: Node | None = None
        self._step: StepFn | None = None
        self._period_ns = 0
        self._stop = threading.Event()
        self._stop_reason = 'shutdown'
        self._ticks = 0                 # driver ticks of the current run
        self._w0 = time.perf_counter()  # wall time at the start of the current run
        self.run_start_ns = time.monotonic_ns()
        self._sim_elapsed = 0.0         # sim s of the current run so far
        self._stop_tick = 0             # ... when the stop was asked for
        self.timing: dict[Any, TimerLateness] = {}   # timer -> its lateness (wall clock)
        self._timing_nodes: set[str] = set()         # nodes whose /diagnostics report it
        self._time_sources: list = []
        self._callbacks = 0
        self.synchronous_delivery: bool | None = None   # checked at the first lock-step run
        self.name_clashes: set[str] = set()   # nodes another node on the domain is named as

    def _entities_changed(self) -> None:
        self._lockstep.stale = True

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
        fast_publishers(node)
        self.executor.add_node(node)
        self.nodes.append(node)
        self._lockstep.stale = True
        if self._time_sources:
            self._use_fast_clock()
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
            timer, schedule = None, TimerSchedule(self._period_ns)

            def driver_tick() -> None:
                # step to this tick's due time on the timer's schedule (TimerSchedule), not to
                # the moment the tick got the CPU
                self._ticks += 1
                until = timer.time_until_next_call() if timer is not None else None
                self._step(schedule.due(node.get_clock().now().nanoseconds, until))
            timer = node.create_timer(period, driver_tick)

    def lateness_of(self, timer: Any, node: Node) -> TimerLateness:
        """The lateness record of one of the graph's timers (made on first use)."""
        tl = self.timing.get(timer)
        if tl is None:
            tl = self.timing[timer] = TimerLateness(node.get_name(), timer.timer_period_ns)
        return tl

    def timing_summary(self) -> dict:
        """Late ticks, skipped ticks and worst lateness of the timers, per node (wall clock):
        lancelet_ros.nodes.timing.summarise."""
        return summarise([tl for tl in self.timing.values() if tl.ticks])

    def _report_timing(self) -> None:
        # each node with a Diagnostics (`node.diag`) gets a 'timing' status
        for node in self.nodes:
            diag = getattr(node, 'diag', None)
            name = node.get_name()
            if diag is None or not hasattr(diag, 'add_task') or name in self._timing_nodes:
                continue
            self._timing_nodes.add(name)

            def status(name=name):
                late, message, values = node_report(
                    [tl for tl in self.timing.values() if tl.node == name])
                return (WARN if late else OK), message, values
            diag.add_task('timing', status)

    # spinning -----------------------------------------------------------------------------
    def spin_until_idle(self, limit: int | None = None) -> int:
        """Run callbacks with the rclpy executor until a zero-timeout wait finds none ready
        (or `limit` ran: on the wall clock, timers keep becoming ready); returns how many."""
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
            if limit is not None and n >= limit:
                return n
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

    def twins(self) -> list[str]:
        """Fully qualified names of this graph's nodes that another node on the ROS domain
        also has: a second stack in the same namespace (another `lancelet sim` on the same
        domain), whose messages then mix with this one's."""
        if not self.nodes:
            return []
        seen = collections.Counter(f'{ns.rstrip("/")}/{name}' for name, ns
                                   in self.nodes[0].get_node_names_and_namespaces())
        return sorted(n.get_fully_qualified_name() for n in self.nodes
                      if seen[n.get_fully_qualified_name()] > 1)

    def note_twins(self) -> None:
        """Add the graph's twins (`twins`) to `name_clashes` and log the new ones once: the
        lock step looks whenever it finds publishers outside the graph on its topics."""
        new = [t for t in self.twins() if t not in self.name_clashes]
        if new:
            self.name_clashes.update(new)
            (self._driver or self.nodes[0]).get_logger().error(
                f'another node named {", ".join(new)} is on ROS domain '
                f'{self.context.get_domain_id()}: its messages mix with this graph\'s (a second '
                'run on the same domain and namespace: give each its own domain id or '
                'namespace; a run killed in the last ~20 s lingers in DDS discovery that long)')

    def wait_for_discovery(self, timeout: float = 5.0) -> None:
        """Block until every in-graph publisher has matched every in-graph subscription of its
        topic; raises RuntimeError naming the ones that did not (QoS mismatch?)."""
        if not self.spin_until(lambda: not self.unmatched(), timeout):
            raise RuntimeError(f'discovery incomplete after {timeout:.1f} s: '
                               + '; '.join(self.unmatched()))

    def _check_synchronous_delivery(self, probes: int = 20) -> bool:
        """Whether a message published in this process is in the reader once `publish`
        returns (Fast DDS intra-process delivery, on by default). A profile that turns it off
        sends in-process messages through shared memory, asynchronously: lock step then cannot
        know when a tick is over (`_lockstep_ready` falls back to the executor)."""
        node = self._driver or self.nodes[0]
        topic = '/_lancelet_graph/delivery_probe'   # hidden topic, gone after the check
        pub = node.create_publisher(Clock, topic, qos.RELIABLE)
        sub = node.create_subscription(Clock, topic, lambda msg: None, qos.RELIABLE)
        try:
            if not self.spin_until(lambda: pub.get_subscription_count() > 0, timeout=2.0):
                ok = False
            else:
                ok = True
                for _ in range(probes):
                    pub.publish(Clock())
                    ok = ok and sub.handle.take_message(Clock, True) is not None
                while sub.handle.take_message(Clock, True) is not None:
                    pass
        finally:
            node.destroy_subscription(sub)
            node.destroy_publisher(pub)
        return ok

    def _set_clocks(self, msg: Any) -> None:
        # What TimeSource.clock_callback does, with one Time for every clock of the graph
        # (rclpy 7.1's TimeSource keeps its clocks in _associated_clocks; else the public path)
        now = self.clock.time
        for ts in self._time_sources:
            clocks = getattr(ts, '_associated_clocks', None)
            if clocks is None:
                if msg is not None:
                    ts.clock_callback(msg)
                continue
            ts._last_time_set = now
            for clock in clocks:
                clock.set_ros_time_override(now)

    def _use_fast_clock(self) -> None:
        # The nodes keep use_sim_time = true; only the transport of /clock into them changes.
        for n in self.nodes:
            ts = getattr(n, '_time_source', None)
            if (ts is not None and ts.ros_time_is_active and ts not in self._time_sources):
                ts.detach_node()
                self._time_sources.append(ts)
                for clock in getattr(ts, '_associated_clocks', ()):
                    self._fast_now(ts, clock)
        if self.clock is not None and self._time_sources:
            self._set_clocks(None)

    def _fast_now(self, ts: Any, clock: Any) -> None:
        # clock.now() of a clock the graph sets is the graph's sim time, which the graph holds
        # as one rclpy Time per tick: the same value without a call into rcl and a new Time
        # (about 5 us; the recorder alone asks for the time once per message).
        if getattr(clock.now, 'graph', None) is self:
            return
        on_rcl, graph = clock.now, self

        def now() -> Any:
            return graph.clock.time if ts.ros_time_is_active else on_rcl()

        now.graph = self
        clock.now = now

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
        self._ticks = self._stop_tick = 0
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(
                    sig, lambda signum, _: self.stop(signal.Signals(signum).name))
        # Everything built so far (nodes, messages, the model) lives as long as the run: out of
        # the collector's sight, full collections in the loop stay short (wall-clock jitter).
        gc.collect()
        gc.freeze()
        self._w0 = time.perf_counter()
        self.run_start_ns = time.monotonic_ns()
        try:
            if self.sim_time:
                return self._run_sim(duration, on_tick)
            return self._run_realtime(duration, on_tick)
        except (KeyboardInterrupt, GraphRunError):
            raise
        except Exception as e:
            wall = time.perf_counter() - self._w0
            sim = wall if not self.sim_time else self._sim_elapsed
            stats = RunStats(sim, wall, self._ticks, self._lockstep.callbacks + self._callbacks,
                             'error', max(0, self._ticks - self._stop_tick)
                             if self._stop.is_set() else 0,
                             None if self.sim_time else self.timing_summary())
            raise GraphRunError(f'{type(e).__name__}: {e}', stats) from e
        finally:
            gc.unfreeze()
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def stop(self, reason: str = 'stopped') -> None:
        """End the run after the current callback; `reason` becomes `RunStats.stopped_by`
        (the first reason given wins)."""
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop_tick = self._ticks
            self._stop.set()

    def _halted(self) -> str | None:
        """Why a run must end now (the stop reason, or 'shutdown'), or None to go on."""
        if self._stop.is_set():
            return self._stop_reason
        if not self.context.ok():
            return 'shutdown'
        return None

    def _after_stop(self) -> int:
        return self._ticks - self._stop_tick if self._stop.is_set() else 0

    def _lockstep_ready(self) -> bool:
        """Lock step's premise, checked at the first run: in-process delivery is done when
        `publish` returns. If it is not (Fast DDS intra-process delivery off in a
        FASTDDS_DEFAULT_PROFILES_FILE?), the graph falls back to the rclpy executor, which
        waits for messages instead of assuming them, and says so."""
        if self.synchronous_delivery is None:
            self.synchronous_delivery = self._check_synchronous_delivery()
            if not self.synchronous_delivery:
                self.dispatch = 'executor'
                (self._driver or self.nodes[0]).get_logger().warning(
                    'in-process messages are not delivered inside publish (Fast DDS '
                    'intra-process delivery off in a FASTDDS_DEFAULT_PROFILES_FILE?): lock '
                    "step cannot know when a tick is over, running with dispatch='executor'")
        return self.dispatch == 'lockstep'

    def _run_sim(self, duration: float, on_tick) -> RunStats:
        if self.fast_clock:
            self._use_fast_clock()
        lockstep = self.dispatch == 'lockstep' and self._lockstep_ready()
        ls = self._lockstep
        cb_ls0 = ls.callbacks
        if lockstep:
            self.spin_until_idle()      # services and events waiting since the set-up
            ls.take_all()
            ls.find_external()
        t0 = self.clock.now_ns
        end = t0 + round(duration * 1e9)
        housekeeping_ns = round(self.housekeeping_period * 1e9)
        next_housekeeping = t0 + housekeeping_ns
        service_ns = round(self.service_period * 1e9)
        next_service = t0 + service_ns
        t = t0
        self._sim_elapsed = 0.0
        cb0 = self._callbacks
        w0 = time.perf_counter()
        stopped_by = 'duration'
        while t < end:
            halted = self._halted()
            if halted:
                stopped_by = halted
                break
            t = min(t + self._period_ns, end)
            self._step(t)
            if lockstep:
                if ls._external:
                    ls.poll_external()
                ls.deliver()
            else:
                self.spin_until_idle()
            msg = self.clock.publish(t)
            if self._time_sources:
                self._set_clocks(msg)
            if lockstep:
                ls.deliver()
                ls.fire_timers()
                if t >= next_service:
                    next_service += service_ns
                    ls.serve_services()
                if t >= next_housekeeping or ls.tasks_waiting:
                    if t >= next_housekeeping:
                        next_housekeeping += housekeeping_ns
                    ls.tasks_waiting = False
                    self.spin_until_idle()
                    ls.find_external()
            else:
                self.spin_until_idle()
            self._ticks += 1
            self._sim_elapsed = (t - t0) * 1e-9
            if on_tick is not None:
                on_tick(t)
        wall = time.perf_counter() - w0
        callbacks = self._callbacks - cb0 + ls.callbacks - cb_ls0
        return RunStats((t - t0) * 1e-9, wall, self._ticks, callbacks, stopped_by,
                        self._after_stop())

    def _run_realtime(self, duration: float, on_tick) -> RunStats:
        self._report_timing()
        if self.dispatch == 'lockstep' and self._lockstep_ready():
            return self._run_realtime_lockstep(duration, on_tick)
        w0 = time.perf_counter()
        deadline = time.monotonic() + duration
        stopped_by = 'duration'
        while True:
            halted = self._halted()
            if halted:
                stopped_by = halted
                break
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.1))
            if on_tick is not None:
                on_tick(self._driver.get_clock().now().nanoseconds)
        wall = time.perf_counter() - w0
        return RunStats(wall, wall, self._ticks, 0, stopped_by, self._after_stop())

    def _run_realtime_lockstep(self, duration: float, on_tick) -> RunStats:
        # The same dispatcher on the wall clock: fire the due timers once each (the driver's
        # among them), deliver, sleep until the next timer is due. Messages from other
        # processes are taken on each wake-up, services and housekeeping on their periods.
        # Every step is bounded, so the stop request and the deadline are seen within a pass.
        ls = self._lockstep
        cb0 = ls.callbacks + self._callbacks
        w0 = time.perf_counter()
        deadline = time.monotonic() + duration
        ls.take_all()
        ls.find_external()
        # housekeeping goes through the rclpy executor, which fires ready timers too: it runs
        # right after the pass that fired them, so it finds few (at most a bounded number)
        next_housekeeping = next_service = time.monotonic()
        stopped_by = 'duration'
        while True:
            halted = self._halted()
            if halted:
                stopped_by = halted
                break
            if time.monotonic() >= deadline:
                break
            if ls._external:
                ls.poll_external()
            ls.deliver()
            if ls.fire_due() and on_tick is not None:
                on_tick(self._driver.get_clock().now().nanoseconds)
            now = time.monotonic()
            if now >= next_service:
                next_service = now + self.service_period
                ls.serve_services()
            if now >= next_housekeeping or ls.tasks_waiting:
                next_housekeeping = now + self.housekeeping_period
                ls.tasks_waiting = False
                self.spin_until_idle(limit=_REALTIME_HOUSEKEEPING_CALLBACKS)
                ls.find_external()
            waits = (tmr.handle.time_until_next_call() for tmr in ls._timers)
            wait_ns = min((w for w in waits if w is not None), default=50_000_000)
            wait = min(wait_ns * 1e-9, 0.05, deadline - time.monotonic(),
                       next_housekeeping - time.monotonic(), next_service - time.monotonic())
            if wait > 0.0 and not self._stop.is_set():
                time.sleep(wait)
        wall = time.perf_counter() - w0
        return RunStats(wall, wall, self._ticks, ls.callbacks + self._callbacks - cb0,
                        stopped_by, self._after_stop(), self.timing_summary())

    def profile(self, duration: float) -> dict:
        """Run like `run(duration)` with every callback timed: where the wall time goes.

        Returns {'rtf', 'sim_s', 'wall_s', 'callbacks_per_sim_s', 'costs': {entity:
        {'calls_per_sim_s', 'us_per_call', 'ms_per_sim_s', 'publish_ms_per_sim_s'}},
        'graph_ms_per_sim_s'}. An entity is 'driver step', '<node> timer <period> s' or
        '<node> sub <topic>'; its cost includes the messages it builds and publishes, of which
        `publish_ms_per_sim_s` is in the publishers' publish (serialization and the rmw: what
        the middleware needs anyway, the rest is the node's own work). 'graph_ms_per_sim_s' is
        the rest: taking messages (deserialization), dispatch, clocks, housekeeping. For
        `lancelet bench stack` and for node authors looking for their share.
        """
        spent: dict[str, list] = {}           # entity -> [calls, s, s in publish]
        clock = time.perf_counter
        running: list[list] = []              # the cell of the callback running now

        def timed(name: str, fn: Callable, with_info: bool) -> Callable:
            cell = spent.setdefault(name, [0, 0.0, 0.0])

            def one(*args: Any) -> Any:
                t = clock()
                running.append(cell)
                try:
                    return fn(*args)
                finally:
                    running.pop()
                    cell[0] += 1
                    cell[1] += clock() - t

            if with_info:   # keep the arity rclpy inspects to pass the MessageInfo
                return lambda msg, info: one(msg, info)
            return lambda *args: one(*args)

        restore = []
        for node in self.nodes:
            for sub in node.subscriptions:
                restore.append((sub, sub.callback))
                sub.callback = timed(f'{node.get_name()} sub {sub.topic_name}', sub.callback,
                                     sub._callback_type is not
                                     Subscription.CallbackType.MessageOnly)
            for tmr in node.timers:
                restore.append((tmr, tmr.callback))
                tmr.callback = timed(f'{node.get_name()} timer {tmr.timer_period_ns * 1e-9:g} s',
                                     tmr.callback, False)

        def timed_publish(publish: Callable) -> Callable:
            def publish_timed(msg: Any) -> None:
                t = clock()
                try:
                    publish(msg)
                finally:
                    if running:
                        running[-1][2] += clock() - t

            # the lock step's wrapper stays recognised (refresh must not wrap it again)
            publish_timed.lockstep = getattr(publish, 'lockstep', None)
            return publish_timed

        if self.dispatch == 'lockstep' and self._lockstep.stale:
            self._lockstep.refresh()          # every publisher wrapped before it is timed
        publishers = []
        for node in self.nodes:
            for pub in node.publishers:
                publishers.append((pub, pub.publish))
                pub.publish = timed_publish(pub.publish)
        step = self._step
        if step is not None:
            self._step = timed('driver step', step, False)
        try:
            stats = self.run(duration)
        finally:
            self._step = step
            for entity, callback in restore:
                entity.callback = callback
            for pub, publish in publishers:
                pub.publish = publish
        sim = stats.sim_s or float('nan')
        costs = {name: {'calls_per_sim_s': n / sim, 'us_per_call': 1e6 * t / n if n else 0.0,
                        'ms_per_sim_s': 1e3 * t / sim, 'publish_ms_per_sim_s': 1e3 * tp / sim}
                 for name, (n, t, tp) in sorted(spent.items(), key=lambda kv: -kv[1][1])}
        return {'rtf': stats.rtf, 'sim_s': stats.sim_s, 'wall_s': stats.wall_s,
                'callbacks_per_sim_s': stats.callbacks / sim, 'costs': costs,
                'graph_ms_per_sim_s': 1e3 * (stats.wall_s - sum(t for _, t, _ in spent.values()))
                / sim}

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
