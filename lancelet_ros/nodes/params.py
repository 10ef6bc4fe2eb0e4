"""Declarative node parameters: a table, defaults from config/nodes/<node>.yaml, validation.

A node lists its parameters once::

    PARAMS = [
        ParamSpec('rate', 50.0, 'control loop rate (Hz)', range=(1.0, 500.0), read_only=True),
        ParamSpec('interface', 'virtual', 'python-can interface',
                  choices=('virtual', 'socketcan')),
    ]
    self.p = declare_parameters(self, PARAMS)       # dict name -> value, kept current

Values come, later ones winning, from the table, from `config/nodes/<node_name>.yaml`
(`<node_name>: ros__parameters: {...}`, the layout `--ros-args --params-file` also reads), and
from the command line or `parameter_overrides`. Every declared value is checked at start-up
(type, range, choices, finite): a bad one raises ValueError naming the parameter, the value and
where it came from. Later `set_parameters` calls get the same check and are refused with the
reason; read-only parameters (structure: rates, topic layout, bus) cannot change at all.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from lancelet_ros.paths import config_path

_SCALAR_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {bool: ParameterType.PARAMETER_BOOL_ARRAY,
                int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                str: ParameterType.PARAMETER_STRING_ARRAY}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, description (with unit), optional constraints.

    `range` is inclusive (lo, hi), for numbers and element-wise for number lists. `item_type`
    is needed only for a list whose default is empty. `read_only` marks structure that only
    a restart may change.
    """

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False
    choices: tuple[Any, ...] | None = None
    item_type: type | None = None

    def __post_init__(self):
        _ = self.kind  # raises for an unsupported default
        if self.range is not None and not self.range[0] <= self.range[1]:
            raise ValueError(f'parameter {self.name!r}: range must be (lo, hi), got {self.range}')
        problem = check_value(self, self.default)
        if problem:
            raise ValueError(f'parameter {self.name!r}: default {self.default!r} {problem}')

    @property
    def kind(self) -> tuple[type, bool]:
        """(element type, is_list)."""
        d = self.default
        if isinstance(d, (list, tuple)):
            types = {type(x) for x in d} or ({self.item_type} if self.item_type else set())
            if types == {int, float}:
                types = {float}
            if len(types) != 1 or next(iter(types)) not in _ARRAY_TYPES:
                raise ValueError(f'parameter {self.name!r}: a list default needs one element '
                                 f'type of bool/int/float/str (item_type for []), got {d!r}')
            return next(iter(types)), True
        if type(d) not in _SCALAR_TYPES:
            raise ValueError(f'parameter {self.name!r}: unsupported default {d!r}')
        return type(d), False

    @property
    def ros_type(self) -> int:
        t, is_list = self.kind
        return _ARRAY_TYPES[t] if is_list else _SCALAR_TYPES[t]

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, type=self.ros_type,
                                description=self.description, read_only=self.read_only)
        t, is_list = self.kind
        if self.range is not None and not is_list:
            if t is float:
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0)]
            elif t is int:
                d.integer_range = [IntegerRange(
                    from_value=int(self.range[0]), to_value=int(self.range[1]), step=0)]
        constraints = []
        if self.range is not None and is_list:
            constraints.append(f'each element in [{self.range[0]}, {self.range[1]}]')
        if self.choices is not None:
            constraints.append('one of ' + ', '.join(repr(c) for c in self.choices))
        d.additional_constraints = '; '.join(constraints)
        return d


def default_of(specs: Iterable[ParamSpec], name: str) -> Any:
    """The default of parameter `name` among `specs` (a node's PARAMS)."""
    return next(p.default for p in specs if p.name == name)


def check_value(spec: ParamSpec, value: Any) -> str | None:
    """None if `value` is valid for `spec`, else the reason (e.g. 'is outside [0, 1]')."""
    t, is_list = spec.kind
    items = value if is_list else [value]
    if is_list and not isinstance(value, (list, tuple)):
        return f'is not a list of {t.__name__}'
    for x in items:
        if t is float:
            ok = isinstance(x, (int, float)) and not isinstance(x, bool)
        elif t is int:
            ok = isinstance(x, int) and not isinstance(x, bool)
        else:
            ok = isinstance(x, t)
        if not ok:
            return f'has type {type(x).__name__}, expected {t.__name__}'
        if t is float and not math.isfinite(x):
            return 'is not finite'
        if spec.range is not None and t in (int, float) and not (
                spec.range[0] <= x <= spec.range[1]):
            return f'is outside the range [{spec.range[0]}, {spec.range[1]}]'
    if spec.choices is not None and value not in spec.choices:
        return 'is not one of ' + ', '.join(repr(c) for c in spec.choices)
    return None


def _flatten(d: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML mappings -> ROS dotted names ('bus': {'channel': x} -> 'bus.channel')."""
    out = {}
    for k, v in d.items():
        name = f'{prefix}{k}'
        if isinstance(v, dict):
            out.update(_flatten(v, name + '.'))
        else:
            out[name] = v
    return out


def node_config_path(node_name: str) -> str:
    """config/nodes/<node_name>.yaml (source tree or share/lancelet_ros/config)."""
    return config_path('nodes', f'{node_name}.yaml')


def load_node_yaml(node_name: str, path: str | None = None) -> dict[str, Any]:
    """The `ros__parameters` of `node_name` (or of '/**') in a params file, flattened.

    `path` defaults to `node_config_path(node_name)`; a missing default file means no
    overrides, a missing explicit file is an error.
    """
    explicit = path is not None
    path = path or node_config_path(node_name)
    if not os.path.exists(path):
        if explicit:
            raise FileNotFoundError(f'parameter file {path} does not exist')
        return {}
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, dict):
        # a config error, not a caller's type error: ValueError like every other bad file
        raise ValueError(f'{path}: expected <node_name>: ros__parameters: ...')  # noqa: TRY004
    values: dict[str, Any] = {}
    for key in ('/**', node_name, '/' + node_name):
        if key in doc:
            section = doc[key]
            if not isinstance(section, dict) or 'ros__parameters' not in section:
                raise ValueError(f'{path}: {key!r} must contain ros__parameters')
            values.update(_flatten(section['ros__parameters'] or {}))
    return values


def _declare_args(spec: ParamSpec, value: Any) -> tuple:
    """(value, descriptor) for declare_parameter. rclpy takes the type of an empty list for a
    byte array, so an empty list default is declared dynamically typed; check_value still holds
    its elements to item_type."""
    t, is_list = spec.kind
    descriptor = spec.descriptor()
    if not is_list:
        return (float(value) if t is float else value), descriptor
    value = [t(x) for x in value]
    if not value:
        descriptor.dynamic_typing = True
    return value, descriptor


def _use_sim_time_from_file(node: Node, value: Any, path: str) -> None:
    """`use_sim_time` of the node's params file: rclpy declared it in Node.__init__ from the
    command line and `parameter_overrides` only, so it is set here, unless one of those gave
    it (they win over the file, as for every other parameter)."""
    if not isinstance(value, bool):
        # a config error like every other bad value in the file: ValueError
        raise ValueError(f"parameter 'use_sim_time' of node {node.get_name()!r}: "  # noqa: TRY004
                         f'{value!r} (from {path}) has type {type(value).__name__}, expected bool')
    # rclpy keeps the command line's and parameter_overrides' values in this dict
    if 'use_sim_time' in getattr(node, '_parameter_overrides', {}):
        return
    if node.get_parameter('use_sim_time').value != value:
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, value)])


def _as_declared_type(spec: ParamSpec, value: Any) -> Any:
    """An integer for a double parameter (YAML `1`, `-p kp_acc:=1`) is the double the user
    meant, wherever it comes from; anything else is left for check_value to judge."""
    t, is_list = spec.kind
    if t is not float:
        return value
    if not is_list:
        return float(value) if isinstance(value, int) and not isinstance(value, bool) else value
    if isinstance(value, (list, tuple)):
        return [float(x) if isinstance(x, int) and not isinstance(x, bool) else x
                for x in value]
    return value


def params_files(argv: Sequence[str]) -> list[str]:
    """The `--params-file FILE` arguments inside the `--ros-args` sections of `argv`."""
    files, in_ros, i = [], False, 0
    while i < len(argv):
        a = argv[i]
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a == '--params-file' and i + 1 < len(argv):
            files.append(argv[i + 1])
            i += 1
        i += 1
    return files


def _override_source(name: str) -> str:
    """Where a command-line value of parameter `name` came from: the --params-file(s) of this
    process holding the key in some node's section, else the command line or overrides."""
    holding = []
    for path in params_files(sys.argv):
        try:
            with open(path) as f:
                doc = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError):
            continue
        if isinstance(doc, dict) and any(
                isinstance(sec, dict) and isinstance(sec.get('ros__parameters'), dict)
                and name in _flatten(sec['ros__parameters']) for sec in doc.values()):
            holding.append(path)
    return ', '.join(holding) if holding else 'the command line / parameter_overrides'


def declare_parameters(node: Node, specs: Sequence[ParamSpec],
                       params_file: str | None = None) -> dict[str, Any]:
    """Declare `specs` on `node`, validate them, refuse bad later changes.

    Returns a dict name -> value that stays current when parameters are changed at run time.
    Raises ValueError naming the parameter, the value and its source for an invalid value, and
    for a key that is not in the table (a typo must not pass silently), whether it is in the
    package's file, a `--params-file` or a `-p` (rclpy itself would ignore the last two).
    """
    specs = list(specs)
    by_name = {s.name: s for s in specs}
    if len(by_name) != len(specs):
        raise ValueError(f'node {node.get_name()!r}: duplicate parameter names in the table')
    path = params_file or node_config_path(node.get_name())
    file_values = load_node_yaml(node.get_name(), params_file)
    known = set(by_name) | {'use_sim_time'}
    unknown = sorted(set(file_values) - known)
    if unknown:
        raise ValueError(f'{path}: unknown parameter(s) {", ".join(unknown)} for node '
                         f'{node.get_name()!r} (known: {", ".join(sorted(by_name))})')
    if 'use_sim_time' in file_values:
        _use_sim_time_from_file(node, file_values['use_sim_time'], path)
    # --params-file and -p values (rcl applied the files' sections that match this node):
    # held to the same table as the package's own file
    overrides = dict(getattr(node, '_parameter_overrides', {}))
    rclpy_own = set(getattr(node, '_parameters', {}))     # use_sim_time, type description
    stray = sorted(n for n in overrides if n not in known and n not in rclpy_own
                   and not n.startswith('qos_overrides.'))
    if stray:
        where = ', '.join(f'{n!r} (from {_override_source(n)})' for n in stray)
        raise ValueError(f'unknown parameter(s) {where} for node {node.get_name()!r} '
                         f'(known: {", ".join(sorted(by_name))})')
    values: dict[str, Any] = {}
    for spec in specs:
        value, source = spec.default, 'default'
        if spec.name in file_values:
            value, source = _as_declared_type(spec, file_values[spec.name]), path
        if spec.name in overrides:
            value = _as_declared_type(spec, overrides[spec.name].value)
            source = _override_source(spec.name)
        if spec.kind[1] and isinstance(value, tuple):
            value = list(value)
        problem = check_value(spec, value)
        if problem:
            raise ValueError(f'parameter {spec.name!r} of node {node.get_name()!r}: '
                             f'{value!r} (from {source}) {problem}')
        try:
            # the override is already in `value`, converted to the declared type
            p = node.declare_parameter(spec.name, *_declare_args(spec, value),
                                       ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException) as e:
            raise ValueError(f'parameter {spec.name!r} of node {node.get_name()!r}: '
                             f'{value!r} (from {source}) refused: {e}') from e
        final = p.value
        if isinstance(final, tuple) or (spec.kind[1] and not isinstance(final, list)):
            final = list(final)
        values[spec.name] = final

    def on_set(params: list[Parameter]) -> SetParametersResult:
        for prm in params:
            spec = by_name.get(prm.name)
            if spec is None:
                continue
            v = prm.value
            if spec.kind[1] and v is not None and not isinstance(v, list):
                v = list(v)
            problem = check_value(spec, v)
            if problem:
                return SetParametersResult(successful=False,
                                           reason=f'{prm.name}: {v!r} {problem}')
        return SetParametersResult(successful=True)

    def after_set(params: list[Parameter]) -> None:
        for prm in params:
            if prm.name in by_name:
                v = prm.value
                values[prm.name] = list(v) if by_name[prm.name].kind[1] else v

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    return values


def params_yaml(node_name: str, specs: Iterable[ParamSpec]) -> str:
    """A params file with every default and its description as a comment (for config/nodes)."""
    lines = [f'{node_name}:', '  ros__parameters:']
    for s in specs:
        lines.append(f'    # {s.description}')
        lines.append(f'    {s.name}: {yaml.safe_dump(s.default, default_flow_style=True).strip()}'
                     .replace('\n...', ''))
    return '\n'.join(lines) + '\n'


COMMON_PARAMS = [
    ParamSpec('diagnostics_period', 1.0, "period of the node's /diagnostics status (s)",
              range=(0.01, 60.0)),
    ParamSpec('frame_prefix', '', "prefix of every frame id the node writes and of its "
              "/diagnostics names (e.g. 'auv1/'); empty: from the node's namespace ('/auv1' -> "
              "'auv1/'), none at the root (nodes.frames)", read_only=True),
]
"""Parameters every lancelet node declares (after its own table): `PARAMS + COMMON_PARAMS`."""
