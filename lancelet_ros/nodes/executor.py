"""The executor a node process spins: rclpy's SingleThreadedExecutor without its per-wait cost.

rclpy's executor rebuilds its wait set in Python before every wait: it gathers every entity of
every node, enters each handle's context, sizes and fills a new rcl wait set, then after the
wait asks each QoS event handler whether it is ready and wraps each callback in a Task, whose
end triggers the executor's guard condition, so the next wait returns at once for one more
rebuild. With a node's parameter services and event handlers that is a good part of a node
process's CPU: the stack as processes (`lancelet bench stack`, per_node_processes) used 0.84 to
0.92 CPUs with this executor against 1.09 to 1.21 with rclpy's (back to back, same machine).

`LeanExecutor` keeps the entity lists (and the rcl wait set sized for them) until a node
creates or destroys an entity (rclpy then calls `wake`), refills the wait set from them and
runs the ready subscriptions and timers itself: take the message, call the callback, as the
rclpy executor does for a synchronous callback. Everything else it leaves to rclpy's own
path, which it hands the turn to with a zero timeout: services (the parameter services), clients,
guard conditions (a trigger the lean wait took is triggered again first), QoS events, tasks
and `async def` callbacks (rclpy runs each as a task that holds its callback group until the
coroutine ends; a coroutine a plain callback returns becomes an rclpy task too). Callbacks of
one node run one at a time in the spinning thread, as with SingleThreadedExecutor.

    executor = LeanExecutor()
    executor.add_node(node)
    executor.spin()
"""
from __future__ import annotations

import inspect
import itertools
from dataclasses import dataclass, field
from typing import Any

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec


@dataclass
class _Entities:
    """What the lean wait waits on, read from the nodes when they last changed."""
    subscriptions: list = field(default_factory=list)
    timers: list = field(default_factory=list)
    services: list = field(default_factory=list)
    clients: list = field(default_factory=list)
    guards: list = field(default_factory=list)
    waitables: list = field(default_factory=list)
    # subscriptions and timers with `async def` callbacks: waited on here, run by rclpy's
    # path, as a task that holds its callback group until the coroutine ends (a mutually
    # exclusive group's other callbacks wait for it, as with SingleThreadedExecutor)
    async_subscriptions: list = field(default_factory=list)
    async_timers: list = field(default_factory=list)
    wait_set: Any = None


def _allowed(entity: Any) -> bool:
    return entity.callback_group.can_execute(entity)


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor whose wait set is built once per change of the nodes' entities
    (see the module docstring)."""

    def __init__(self, *, context: Any = None) -> None:
        super().__init__(context=context)
        self._entities: _Entities | None = None

    def wake(self) -> None:
        # rclpy calls this when a node of the executor creates or destroys an entity
        self._entities = None
        super().wake()

    def add_node(self, node: Any) -> bool:
        self._entities = None
        return super().add_node(node)

    def remove_node(self, node: Any) -> None:
        self._entities = None
        super().remove_node(node)

    def _collect(self) -> _Entities:
        e = _Entities()
        for node in self.get_nodes():
            # what a callback group refuses stays out (the recorder's timer takes its
            # subscriptions itself); nothing runs between here and the wait, so a group's
            # answer now is its answer for the wait
            for sub in filter(_allowed, node.subscriptions):
                (e.async_subscriptions if inspect.iscoroutinefunction(sub.callback)
                 else e.subscriptions).append(sub)
            for tmr in filter(_allowed, node.timers):
                (e.async_timers if inspect.iscoroutinefunction(tmr.callback)
                 else e.timers).append(tmr)
            e.services.extend(filter(_allowed, node.services))
            e.clients.extend(filter(_allowed, node.clients))
            e.guards.extend(filter(_allowed, node.guards))
            e.waitables.extend(filter(_allowed, node.waitables))
        e.guards.append(self._sigint_gc)    # triggered with the context's shutdown
        events = 0
        subs = len(e.subscriptions) + len(e.async_subscriptions)
        guards, timers = len(e.guards) + 1, len(e.timers) + len(e.async_timers)     # + own
        clients, services = len(e.clients), len(e.services)
        for w in e.waitables:
            n = w.get_num_entities()
            subs, guards, timers = (subs + n.num_subscriptions, guards + n.num_guard_conditions,
                                    timers + n.num_timers)
            clients, services = clients + n.num_clients, services + n.num_services
            events += n.num_events
        e.wait_set = _rclpy.WaitSet(subs, guards, timers, clients, services, events,
                                    self._context.handle)
        return e

    def spin_once(self, timeout_sec: float | None = None) -> None:
        with self._tasks_lock:
            # rclpy's path leaves the Task of each callback it ran here until its next wait
            self._tasks = [t for t in self._tasks if not t[0].done()]
            tasks = bool(self._tasks)
        if tasks or self._entities is None:
            # rclpy's path runs tasks; after a change it also serves what triggered `wake`
            self._entities = self._collect() if not tasks else None
            super().spin_once(0.0 if self._entities is not None else timeout_sec)
            return
        try:
            self._lean_once(self._entities, timeout_sec)
        except InvalidHandle:
            self._entities = None   # destroyed under us: rebuild from the nodes

    def _lean_once(self, e: _Entities, timeout_sec: float | None) -> None:
        ws = e.wait_set
        ws.clear_entities()
        for sub in itertools.chain(e.subscriptions, e.async_subscriptions):
            ws.add_subscription(sub.handle)
        for cli in e.clients:
            ws.add_client(cli.handle)
        for srv in e.services:
            ws.add_service(srv.handle)
        for tmr in itertools.chain(e.timers, e.async_timers):
            ws.add_timer(tmr.handle)
        for gc in e.guards:
            ws.add_guard_condition(gc.handle)
        # the executor's own guard, triggered by `wake` (the lists are rebuilt then), by
        # `create_task` (pending tasks send the turn to rclpy's path) and after every callback
        # rclpy's path runs (nothing to do): it only ends the wait here
        ws.add_guard_condition(self._guard.handle)
        for w in e.waitables:
            w.add_to_wait_set(ws)
        ws.wait(timeout_sec_to_nsec(timeout_sec))
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()

        others = False
        guards_ready = ws.get_ready_entities('guard_condition')
        for gc in e.guards:
            if gc.handle.pointer in guards_ready:
                gc.trigger()        # for rclpy's path, whose wait this one took it from
                others = True
        others = others or bool(ws.get_ready_entities('service')) or \
            bool(ws.get_ready_entities('client')) or any(w.is_ready(ws) for w in e.waitables)
        timers_ready = ws.get_ready_entities('timer')
        subs_ready = ws.get_ready_entities('subscription')
        others = others or any(a.handle.pointer in subs_ready for a in e.async_subscriptions) \
            or any(a.handle.pointer in timers_ready for a in e.async_timers)

        if timers_ready:
            for tmr in e.timers:
                if tmr.handle.pointer in timers_ready and tmr.handle.is_timer_ready():
                    tmr.handle.call_timer()
                    self._spawn(tmr.callback())
        if subs_ready:
            message_only = Subscription.CallbackType.MessageOnly
            for sub in e.subscriptions:
                if sub.handle.pointer in subs_ready:
                    msg_info = self._take_subscription_now(sub)
                    if msg_info is None:
                        continue
                    if sub._callback_type is message_only:
                        self._spawn(sub.callback(msg_info[0]))
                    else:
                        self._spawn(sub.callback(*msg_info))
        if others:
            super().spin_once(0.0)

    @staticmethod
    def _take_subscription_now(sub: Subscription) -> Any:
        # run_node finds the topic of a take that failed by this frame's `sub` (as in rclpy's
        # _take_subscription); the callback runs outside it
        return sub.handle.take_message(sub.msg_type, sub.raw)

    def _spawn(self, result: Any) -> None:
        if inspect.iscoroutine(result):
            self.create_task(result)
