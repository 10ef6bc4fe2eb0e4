"""The five onboard and plant nodes in one in-process `Graph`, for `lancelet sim` and benches.

    plant_node --truth/odom, truth/accel--> sensor_board_node --imu/*, pressure/*-->
    estimator_node --estimate/odom, estimate/water_velocity--> main_control_node
    main_control_node --motor/duty--> motor_driver_node
    motor_driver_node ==CAN (python-can virtual bus, one private channel)==> plant_node
    plant_node --/clock (sim time)--> everyone;  recorder: every topic -> MCAP

The plant publishes its truth at the sensor board's fastest sensor rate (`truth_rate_for`:
100 Hz on lancelet_4jet, every sample of every sensor has its truth sample; the plant still
integrates at its 5 ms step): faster truth would only be taken and recorded, never sampled.

    with Graph(sim_time=True) as g:
        stack = build_stack(g, vehicle='lancelet_4jet', mission='default', seed=0,
                            record='out/trial.mcap')
        g.run(60.0)
        stack.close()          # finishes the MCAP file

The recording carries a `lancelet_sim` metadata record (the vehicle file's text, the seed, the
mission, the plant's start time): `lancelet_ros.trials` reads it back into the trial CSV's
columns without rclpy (`trials.recording`, `trials.reader.read_trial`).
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

from lancelet_ros.nodes.description import tf_available
from lancelet_ros.nodes.estimator_node import EstimatorNode
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.main_control_node import MainControlNode
from lancelet_ros.nodes.motor_driver_node import MotorDriverNode
from lancelet_ros.nodes.params import default_of
from lancelet_ros.nodes.plant_node import PARAMS as PLANT_PARAMS
from lancelet_ros.nodes.plant_node import add_to_graph
from lancelet_ros.nodes.recorder import RecorderNode
from lancelet_ros.nodes.sensor_board_node import SensorBoardNode
from lancelet_ros.paths import vehicle_path
from lancelet_ros.trials.recording import METADATA_NAME, sim_metadata

_channels = itertools.count()

# the topics every run of the stack has (the recorder must have found them all)
STACK_TOPICS = ('/clock', '/diagnostics', 'truth/odom', 'truth/accel', 'truth/water_velocity',
                'truth/jets', 'imu/data_raw', 'imu/mag', 'pressure/static', 'pressure/pitot',
                'imu/data', 'estimate/odom', 'estimate/water_velocity', 'motor/duty',
                'control/wrench', 'motor/state',
                'motor/faults') + (('/tf',) if tf_available() else ())   # odom -> base_link


def _params(values: Mapping[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


@dataclass
class Stack:
    """The nodes of one run (recorder None when not recording)."""
    plant: Node
    sensor_board: Node
    estimator: Node
    main_control: MainControlNode
    motor_driver: Node
    recorder: RecorderNode | None
    channel: str

    @property
    def nodes(self) -> list[Node]:
        return [n for n in (self.plant, self.sensor_board, self.estimator, self.main_control,
                            self.motor_driver, self.recorder) if n is not None]

    def close(self) -> None:
        """Finish the recording (idempotent); the graph destroys the nodes."""
        if self.recorder is not None:
            self.recorder.close()


def truth_rate_for(vehicle: str, step: float | None = None) -> float | None:
    """The fastest rate (Hz) of the sensors on the board of `vehicle` (a name or a path) when
    it is a whole number of plant steps (`step`, s; default plant_node's), else None."""
    from lancelet_ros.model.params import load_vehicle

    if step is None:
        step = default_of(PLANT_PARAMS, 'step')
    sensors = load_vehicle(vehicle).sensors
    rates = [float(spec['rate']) for name, spec in sensors.items()
             if name not in ('link_latency', 'attitude') and isinstance(spec, Mapping)
             and 'rate' in spec]
    if not rates:
        return None
    per_truth = 1.0 / (max(rates) * step)
    return max(rates) if abs(per_truth - round(per_truth)) < 1e-6 and per_truth >= 1 else None


def build_stack(graph: Graph, vehicle: str = 'lancelet_4jet', mission: str = 'default',
                seed: int = 0, record: str | None = None, channel: str | None = None,
                overrides: Mapping[str, Mapping[str, Any]] | None = None,
                namespace: str = '') -> Stack:
    """Add plant, sensor board, estimator, main control and motor driver (and a recorder
    writing `record`) to `graph`, the plant as its driver; CAN on a private virtual channel;
    truth at `truth_rate_for(vehicle)` unless overridden.

    `vehicle`: a name in config/vehicles or a path; `mission`: a name in config/missions, a
    path, or '' for none. `overrides`: node name -> {parameter: value}, applied last.
    `namespace` (e.g. '/auv1'): every node in it, so its topics, frames (`auv1/base_link`) and
    /diagnostics names are the vehicle's own; several stacks can share one graph that way.
    """
    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    unknown = sorted(set(overrides) - {'plant_node', 'sensor_board_node', 'estimator_node',
                                       'main_control_node', 'motor_driver_node', 'recorder'})
    if unknown:
        raise ValueError(f'overrides for unknown node(s) {", ".join(unknown)}')
    channel = channel or f'lancelet-sim-{os.getpid()}-{next(_channels)}'
    can = {'interface': 'virtual', 'channel': channel}

    def ov(node: str, base: Mapping[str, Any]) -> list[Parameter]:
        return _params({**base, **overrides.get(node, {})})

    plant_base: dict[str, Any] = {'vehicle': vehicle, **can}
    truth_rate = truth_rate_for(vehicle, overrides.get('plant_node', {}).get('step'))
    if truth_rate is not None:
        plant_base['truth_rate'] = truth_rate
    ns = {'namespace': namespace} if namespace else {}
    plant = add_to_graph(graph, parameter_overrides=ov('plant_node', plant_base), **ns)
    board = graph.add(SensorBoardNode, parameter_overrides=ov(
        'sensor_board_node', {'vehicle': vehicle, 'seed': int(seed)}), **ns)
    estimator = graph.add(EstimatorNode, parameter_overrides=ov('estimator_node',
                                                                {'vehicle': vehicle}), **ns)
    control = graph.add(MainControlNode, parameter_overrides=ov(
        'main_control_node', {'vehicle': vehicle, 'mission': mission}), **ns)
    driver = graph.add(MotorDriverNode, parameter_overrides=ov('motor_driver_node',
                                                               {'vehicle': vehicle, **can}), **ns)
    recorder = None
    if record is not None:
        recorder = graph.add(RecorderNode, parameter_overrides=ov(
            'recorder', {'path': str(record), 'discovery_period': 0.0}), **ns)
        vpath = vehicle_path(vehicle)
        recorder.writer.add_metadata(METADATA_NAME, sim_metadata(
            vpath, _read_text(vpath), seed, mission, plant.now_ns))
        # every publisher of the stack exists now: subscribe once, before the first tick
        # (no /clock on the wall clock)
        expected = [t for t in STACK_TOPICS if graph.sim_time or t != '/clock']
        graph.spin_until(lambda: not _missing(recorder, expected), timeout=5.0)
        missing = _missing(recorder, expected)
        if missing:
            raise RuntimeError(f'recorder did not discover {", ".join(missing)}')
    return Stack(plant, board, estimator, control, driver, recorder, channel)


def _read_text(path: str) -> str:
    with open(path) as f:
        return f.read()


def _missing(recorder: RecorderNode, expected: Iterable[str]) -> list[str]:
    recorder.discover()
    have = set(recorder.writer.topics)
    return [t for t in expected if ('/' + t if not t.startswith('/') else t) not in have]
