"""Identification parameters: numbers of a vehicle file named by their dotted key path.

    hydrodynamics.scales.drag         a key of a mapping
    mass.r_G.2                        an index into a list
    thrusters.defaults.time_constant  every thruster unit that takes the default
    thrusters.units.jet2.gain         one unit of a list of named mappings, by its `name`
    sensors.gyro.bias.0               a sensor's bias (a scalar bias is widened to its axes)
    coefficients.Z_ww                 a hydrodynamic term by name (the `coefficients:` section)

A value is set on a deep copy of the raw YAML document, which `vehicle_from_dict` then
validates, so an identified vehicle is exactly what the loader makes of the file
`write_vehicle_file` writes. A key the file may leave out (`mass.buoyancy_offset`, a thruster
unit's `gain`, a sensor's `bias`, ...) reads as the loader's default and is created when set;
any other path that does not exist is a ParameterError naming it.
"""
from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from lancelet_ros.errors import InputError
from lancelet_ros.model.params import VehicleParams, vehicle_from_dict


class ParameterError(InputError):
    """A parameter path that does not name a number of the vehicle file (names the path)."""


# keys the loader (lancelet_ros.model.params) fills in when a file leaves them out, with the
# value it uses; '*' matches any one key
_OPTIONAL: dict[tuple[str, ...], Any] = {
    ('mass', 'buoyancy_offset'): 0.0,
    ('hydrodynamics', 'scales'): {},
    ('hydrodynamics', 'scales', 'drag'): 1.0,
    ('hydrodynamics', 'scales', 'added_mass'): 1.0,
    ('hydrodynamics', 'crossflow'): {},
    ('hydrodynamics', 'crossflow', 'C_dc'): 1.1,
    ('hydrodynamics', 'body_lift'): {},
    ('hydrodynamics', 'body_lift', 'C_ydbeta_per_deg_per_ld'): 0.003,
    ('hydrodynamics', 'roll'): {},
    ('hydrodynamics', 'roll', 'K_pp'): 0.0,
    ('hydrodynamics', 'trim_speed'): 1.0,
    ('thrusters', 'defaults'): {},
    ('environment',): {},
    ('environment', 'current'): [0.0, 0.0, 0.0],
    ('sensors', '*', 'scale_error'): 0.0,
    ('sensors', '*', 'bias_random_walk'): 0.0,
}
_THRUSTER_DEFAULTS = {'deadband': 0.0, 'gain': 1.0, 'reaction_torque': 0.0}
_SENSOR_AXES = {'gyro': 3, 'accelerometer': 3, 'magnetometer': 3, 'static_port': 1,
                'pitot_port': 1}


def parse_path(path: str) -> tuple[str, ...]:
    """The keys of a dotted path; ParameterError for an empty one or an empty key."""
    if not isinstance(path, str) or not path.strip():
        raise ParameterError(f'parameter path must be a dotted key path, got {path!r}')
    keys = tuple(k.strip() for k in path.strip().split('.'))
    if any(not k for k in keys):
        raise ParameterError(f'parameter `{path}`: empty key in the path')
    return keys


def _optional(keys: tuple[str, ...]) -> tuple[bool, Any]:
    for pattern, value in _OPTIONAL.items():
        if len(pattern) == len(keys) and all(p in ('*', k) for p, k in zip(pattern, keys)):
            return True, value
    return False, None


def _derived_default(keys: tuple[str, ...], doc: dict, source: str) -> tuple[bool, Any]:
    """Defaults the loader derives from the rest of the file (buoyancy, hull coefficients)."""
    if keys == ('mass', 'buoyancy'):
        from lancelet_ros.model.restoring import weight_and_buoyancy
        p = vehicle_from_dict(doc, source)
        return True, weight_and_buoyancy(p)[1]
    if keys == ('environment', 'supply_voltage'):
        return True, vehicle_from_dict(doc, source).thrusters[0].nominal_voltage
    if len(keys) == 2 and keys[0] == 'coefficients':
        # the model's own value of the term, which an override would replace (the first
        # column of `lancelet model coefficients`)
        from lancelet_ros.model.derivatives import derivative_table
        from lancelet_ros.model.terms import NAMES
        from lancelet_ros.model.vehicle import Vehicle
        if keys[1] not in NAMES:
            raise ParameterError(f'parameter `{".".join(keys)}`: no hydrodynamic term '
                                 f'`{keys[1]}` (known: {", ".join(NAMES)})')
        table = derivative_table(Vehicle(vehicle_from_dict(doc, source)).hydro)['total']
        if keys[1] not in table:
            raise ParameterError(f'parameter `{".".join(keys)}`: the derivative table has '
                                 f'no `{keys[1]}` to start from; give it in the file')
        return True, table[keys[1]]
    if keys == ('coefficients',):
        return True, {}
    return False, None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _locate(doc: dict, keys: tuple[str, ...], source: str) -> tuple[Any, Any]:
    """(container, key) of the leaf in `doc`, creating the optional keys on the way (so call
    it on a copy). ParameterError naming the path where it does not exist."""
    path = '.'.join(keys)
    node: Any = doc
    for i, key in enumerate(keys):
        here = '.'.join(keys[:i]) or '<top level>'
        last = i == len(keys) - 1
        if isinstance(node, dict):
            if key not in node or (node[key] is None and not last):
                value = _missing(doc, node, keys, i, source)
                node[key] = value
            if last:
                return node, key
            node = node[key]
        elif isinstance(node, list):
            idx = _list_index(node, key, path, here)
            if last:
                return node, idx
            node = node[idx]
        elif _is_number(node) and i == len(keys) - 1 and keys[0] == 'sensors' and len(keys) == 4:
            # a scalar sensor bias (broadcast to the axes): widen it to a list first
            dim = _SENSOR_AXES.get(keys[1], 3)
            parent = _locate(doc, keys[:-1], source)
            parent[0][parent[1]] = [float(node)] * dim
            return _locate(doc, keys, source)
        else:
            raise ParameterError(f'parameter `{path}`: `{here}` is {node!r}, it has no key '
                                 f'`{key}` ({source})')
    raise AssertionError('unreachable')


def _list_index(node: list, key: str, path: str, here: str) -> int:
    if key.lstrip('-').isdigit():
        idx = int(key)
        if not -len(node) <= idx < len(node):
            raise ParameterError(f'parameter `{path}`: index {idx} is out of range for '
                                 f'`{here}` ({len(node)} items)')
        return idx % len(node)
    names = [item.get('name') for item in node if isinstance(item, dict)]
    if key in names:
        return names.index(key)
    have = ', '.join(str(n) for n in names if n is not None) or f'{len(node)} unnamed items'
    raise ParameterError(f'parameter `{path}`: `{here}` has no item named `{key}` '
                         f'(have: {have})')


def _missing(doc: dict, node: dict, keys: tuple[str, ...], i: int, source: str) -> Any:
    """The value the loader uses for the absent key keys[i] of `node` (ParameterError if the
    key is not optional)."""
    sub = keys[:i + 1]
    path = '.'.join(keys)
    # a thruster unit takes what it does not say from thrusters.defaults, then the loader's
    if len(sub) == 4 and sub[:2] == ('thrusters', 'units'):
        defaults = (doc.get('thrusters') or {}).get('defaults') or {}
        if sub[3] in defaults:
            return copy.deepcopy(defaults[sub[3]])
        if sub[3] in _THRUSTER_DEFAULTS:
            return _THRUSTER_DEFAULTS[sub[3]]
    if len(sub) == 3 and sub[:2] == ('thrusters', 'defaults') and sub[2] in _THRUSTER_DEFAULTS:
        return _THRUSTER_DEFAULTS[sub[2]]
    if len(sub) == 3 and sub[0] == 'sensors' and sub[2] == 'bias' and sub[1] in _SENSOR_AXES:
        dim = _SENSOR_AXES[sub[1]]
        return 0.0 if dim == 1 else [0.0] * dim
    ok, value = _optional(sub)
    if ok:
        return copy.deepcopy(value)
    ok, value = _derived_default(sub, doc, source)
    if ok:
        return value
    here = '.'.join(keys[:i]) or '<top level>'
    have = ', '.join(str(k) for k in node) or 'nothing'
    raise ParameterError(f'parameter `{path}`: no key `{keys[i]}` in `{here}` of {source} '
                         f'(have: {have})')


def _number_at(work: dict, path: str, source: str) -> tuple[Any, Any]:
    container, key = _locate(work, parse_path(path), source)
    value = container[key]
    if not _is_number(value) or not math.isfinite(float(value)):
        what = 'null' if value is None else repr(value)
        raise ParameterError(f'parameter `{path}`: is {what} in {source}, not a number '
                             '(give the file a number there to identify it)')
    return container, key


def get_value(doc: dict, path: str, source: str = '<dict>') -> float:
    """The number at `path` (the loader's default where the file leaves an optional key out)."""
    try:
        value = _leaf(doc, _resolve(doc, path))
    except (KeyError, TypeError, ParameterError):
        value = None
    if _is_number(value) and math.isfinite(float(value)):
        return float(value)             # there as it is: no copy to create keys in
    container, key = _number_at(copy.deepcopy(doc), path, source)
    return float(container[key])


def set_values(doc: dict, values: Mapping[str, float], source: str = '<dict>') -> dict:
    """A deep copy of `doc` with each path set to its value (optional keys created)."""
    work = copy.deepcopy(doc)
    for path, value in values.items():
        container, key = _number_at(work, path, source)
        container[key] = float(value)
    return work


class ValueSetter:
    """`set_values` of one document for many values of the same paths (an identification
    builds a vehicle per finite difference and per step): the optional keys are created once,
    in a private deep copy, and each call copies only the mappings and lists on the paths
    whose value differs from that copy's. The documents returned share everything else with
    it and with each other: read them (vehicle_from_dict does), do not change them."""

    def __init__(self, doc: dict, paths: Sequence[str], source: str = '<dict>'):
        self.base = copy.deepcopy(doc)
        self.paths = list(paths)
        for path in self.paths:         # create the optional keys, widen scalar biases
            _number_at(self.base, path, source)
        self._chains = [_resolve(self.base, path) for path in self.paths]
        self.values = [float(_leaf(self.base, chain)) for chain in self._chains]

    def __call__(self, values: Sequence[float]) -> dict:
        out = dict(self.base)
        copies = {id(self.base): out}           # base container -> its copy in `out`
        for chain, value, base_value in zip(self._chains, values, self.values):
            if float(value) == base_value:
                continue
            old, new = self.base, out
            for key in chain[:-1]:
                child = old[key]
                mine = copies.get(id(child))
                if mine is None:
                    mine = copies[id(child)] = type(child)(child)
                    new[key] = mine
                old, new = child, mine
            new[chain[-1]] = float(value)
        return out


def _resolve(doc: dict, path: str) -> list:
    """The keys and list indices from the top of `doc` to the leaf at an existing path."""
    keys, node, out = parse_path(path), doc, []
    for i, key in enumerate(keys):
        if isinstance(node, list):
            key = _list_index(node, key, path, '.'.join(keys[:i]))
        out.append(key)
        node = node[key]
    return out


def _leaf(doc: dict, chain: list) -> Any:
    for key in chain:
        doc = doc[key]
    return doc


def set_subtree(doc: dict, path: str, value: Any, source: str = '<dict>') -> dict:
    """A deep copy of `doc` with the value at `path` replaced by `value` (any YAML value:
    a whole thrust curve, say); the path must exist or be an optional key."""
    work = copy.deepcopy(doc)
    container, key = _locate(work, parse_path(path), source)
    container[key] = copy.deepcopy(value)
    return work


def vehicle_with(doc: dict, values: Mapping[str, float], source: str = '<dict>'
                 ) -> VehicleParams:
    """`vehicle_from_dict` of the document with the values set."""
    return vehicle_from_dict(set_values(doc, values, source), source)


def check_parameters(doc: dict, paths: Iterable[str], source: str = '<dict>') -> list[str]:
    """The paths, each checked to name a number (ParameterError otherwise); no duplicates."""
    out: list[str] = []
    for path in paths:
        path = '.'.join(parse_path(path))
        if path in out:
            raise ParameterError(f'parameter `{path}` is given twice')
        get_value(doc, path, source)
        out.append(path)
    if not out:
        raise ParameterError('no parameters to identify: give --params or an `identify:` '
                             f'list in the vehicle file ({source})')
    return out


def default_parameters(doc: dict, source: str = '<dict>') -> list[str]:
    """The vehicle file's own top-level `identify:` list (empty when it has none)."""
    value = doc.get('identify')
    if value is None:
        return []
    if isinstance(value, str):
        value = [v for v in value.replace(',', ' ').split()]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ParameterError(f'{source}: `identify` must be a list of parameter paths, got '
                             f'{value!r}')
    return list(value)


def split_names(text: str | Sequence[str] | None) -> list[str]:
    """`--params a,b c` -> ['a', 'b', 'c']."""
    if text is None:
        return []
    parts = [text] if isinstance(text, str) else list(text)
    return [p for part in parts for p in part.replace(',', ' ').split()]
