"""Column maps: other people's CSV logs into the trial vocabulary, without writing code.

A column map is a YAML file (config/trials/*.yaml, or any path):

    time: {column: t, unit: s}           # s, ms, us or ns; t is counted from the first row
    pwm: {idle: 1100, full: 1900}        # us: default pulse widths of `unit: us` commands
    columns:                             # one entry per target, in the order wanted
      - {source: pwm1, target: cmd_thr1, unit: us}          # duty = (x - idle) / (full - idle)
      - {source: depth, target: depth, unit: m}             # positive down; sign: -1 if up
      - {source: roll, target: roll, unit: deg}
      - {source: w_row, target: p, unit: deg/s}
      - {source: press, target: press}                      # a raw channel, own name, no unit
    outliers:                            # single-sample outlier test (trials/checks.py)
      threshold: 6                       # robust sigmas, for channels given as a list
      channels: [depth, press]           # or {depth: 6, r: 20}

Each entry: `source` (column in the file), `target` (a measured channel of trial_csv.py, a
`cmd_<actuator>`, or any other name for a raw channel), and optional `unit` (of the source;
left out: the values are already in the target's unit, SI or raw), `scale` (1), `offset` (0, in the target's SI unit), `sign` (+1 or -1),
`optional` (false: a missing source column is an error; true: the entry is skipped with a
warning), `idle` and `full` (us, for `unit: us` on a command). The value is

    target = sign * (scale * to_si(source, unit) + offset)

where to_si converts the unit to the target's SI unit (deg -> rad, deg/s -> rad/s, mm -> m,
mbar -> Pa, g -> m/s^2, ...) or a pulse width to a duty fraction. A unit whose dimension is
not the target's (deg for depth) is an error naming the entry and the file. roll and yaw are
wrapped into (-pi, pi] after the conversion.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from lancelet_ros.errors import InputError
from lancelet_ros.trials.checks import DEFAULT_THRESHOLD
from lancelet_ros.trials.trial_csv import CMD_PREFIX, UNITS


class ColumnMapError(InputError):
    """A column map that cannot be used; the message names the file and the entry."""


# unit -> (dimension, factor to SI)
_UNITS = {
    '1': ('1', 1.0), 'none': ('1', 1.0), 'counts': ('1', 1.0), 'duty': ('1', 1.0),
    'rad': ('rad', 1.0), 'deg': ('rad', math.pi / 180.0),
    'rad/s': ('rad/s', 1.0), 'deg/s': ('rad/s', math.pi / 180.0),
    'm': ('m', 1.0), 'cm': ('m', 0.01), 'mm': ('m', 0.001),
    'm/s': ('m/s', 1.0), 'cm/s': ('m/s', 0.01), 'knot': ('m/s', 1852.0 / 3600.0),
    'm/s^2': ('m/s^2', 1.0), 'g': ('m/s^2', 9.80665),
    'Pa': ('Pa', 1.0), 'hPa': ('Pa', 100.0), 'mbar': ('Pa', 100.0), 'kPa': ('Pa', 1000.0),
    'bar': ('Pa', 1e5), 'psi': ('Pa', 6894.757293168),
    'V': ('V', 1.0), 'mV': ('V', 1e-3),
    'T': ('T', 1.0), 'mT': ('T', 1e-3), 'uT': ('T', 1e-6), 'nT': ('T', 1e-9),
    'gauss': ('T', 1e-4),
    's': ('s', 1.0), 'ms': ('s', 1e-3), 'us': ('s', 1e-6), 'ns': ('s', 1e-9),
}
TIME_UNITS = ('s', 'ms', 'us', 'ns')
_ENTRY_KEYS = {'source', 'target', 'unit', 'scale', 'offset', 'sign', 'optional', 'idle',
               'full'}
_TOP_KEYS = {'description', 'time', 'pwm', 'columns', 'outliers'}


@dataclass(frozen=True)
class Entry:
    """One target column: target = sign * (scale * to_si(source) + offset)."""
    source: str
    target: str
    unit: str | None = None         # None: already in the target's unit
    scale: float = 1.0
    offset: float = 0.0
    sign: float = 1.0
    optional: bool = False
    idle: float | None = None       # us: pulse width of duty 0 (unit us, command target)
    full: float | None = None       # us: pulse width of duty 1

    @property
    def is_pwm(self) -> bool:
        return self.unit == 'us' and self.target.startswith(CMD_PREFIX)

    def convert(self, x):
        """Source values (array) -> target values in SI."""
        if self.is_pwm:
            si = (x - self.idle) / (self.full - self.idle)
        elif self.unit is None:
            si = x
        else:
            si = x * _UNITS[self.unit][1]
        y = self.sign * (self.scale * si + self.offset)
        if self.target in ('roll', 'yaw'):
            y = (y + math.pi) % (2.0 * math.pi) - math.pi
        return y


@dataclass(frozen=True)
class ColumnMap:
    """A parsed column map (see the module doc); `source` names its file."""
    entries: tuple[Entry, ...]
    time_column: str = 't'
    time_unit: str = 's'
    outliers: dict[str, float] = field(default_factory=dict)
    source: str = '<dict>'
    description: str = ''

    @property
    def targets(self) -> list[str]:
        return [e.target for e in self.entries]

    @property
    def time_scale(self) -> float:
        """s per unit of the time column."""
        return _UNITS[self.time_unit][1]

    @property
    def required_sources(self) -> list[str]:
        return [self.time_column] + [e.source for e in self.entries if not e.optional]


def load_column_map(path: str) -> ColumnMap:
    """A column map from a YAML file: a path, or a bare name in config/trials/."""
    import os

    from lancelet_ros.paths import config_path, read_yaml
    if not os.path.exists(path) and os.sep not in path:
        name = path if path.endswith('.yaml') else path + '.yaml'
        path = config_path('trials', name)
    doc = read_yaml(path, 'column map', ColumnMapError)
    return column_map_from_dict(doc, source=path)


def column_map_from_dict(doc, source: str = '<dict>') -> ColumnMap:
    """Validate a column map document; every error names `source` and the entry."""
    def fail(where: str, what: str):
        return ColumnMapError(f'{source}: {where}: {what}')

    if not isinstance(doc, Mapping):
        raise ColumnMapError(f'{source}: a column map is a YAML mapping')
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise fail(', '.join(unknown), f'unknown key(s) (have: {", ".join(sorted(_TOP_KEYS))})')
    time = doc.get('time', {'column': 't', 'unit': 's'})
    if not isinstance(time, Mapping) or 'column' not in time:
        raise fail('time', 'needs {column: NAME, unit: s|ms|us|ns}')
    time_unit = str(time.get('unit', 's'))
    if time_unit not in TIME_UNITS:
        raise fail('time.unit', f'must be one of {", ".join(TIME_UNITS)}, got {time_unit!r}')
    pwm = doc.get('pwm', {}) or {}
    if not isinstance(pwm, Mapping) or set(pwm) - {'idle', 'full'}:
        raise fail('pwm', 'must be {idle: US, full: US}')
    cols = doc.get('columns')
    if not isinstance(cols, list) or not cols:
        raise fail('columns', 'must be a non-empty list of {source, target, ...} entries')
    entries, seen = [], {}
    for k, item in enumerate(cols):
        where = f'columns[{k}]'
        if not isinstance(item, Mapping) or 'source' not in item or 'target' not in item:
            raise fail(where, 'needs `source` and `target`')
        where = f'columns[{k}] ({item["source"]} -> {item["target"]})'
        bad = sorted(set(item) - _ENTRY_KEYS)
        if bad:
            raise fail(where, f'unknown key(s) {", ".join(bad)} '
                              f'(have: {", ".join(sorted(_ENTRY_KEYS))})')
        e = _entry(item, pwm, where, fail)
        if e.target in seen:
            raise fail(where, f'target `{e.target}` already comes from columns[{seen[e.target]}]')
        if e.target == 't':
            raise fail(where, 'the time column is given under `time:`, not as a target')
        seen[e.target] = k
        entries.append(e)
    outliers = _outliers(doc.get('outliers'), set(seen), fail)
    return ColumnMap(entries=tuple(entries), time_column=str(time['column']),
                     time_unit=time_unit, outliers=outliers, source=source,
                     description=str(doc.get('description', '')))


def _number(item, key, default, where, fail) -> float:
    return _finite(item.get(key, default), key, where, fail)


def _finite(v, key, where, fail) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise fail(where, f'{key} must be a number, got {v!r}') from None
    if not math.isfinite(v):
        raise fail(where, f'{key} must be finite, got {v!r}')
    return v


def _entry(item, pwm, where, fail) -> Entry:
    source, target = str(item['source']), str(item['target'])
    unit = item.get('unit')
    unit = None if unit is None else str(unit)
    if unit is not None and unit not in _UNITS:
        raise fail(where, f'unknown unit {unit!r} (have: {", ".join(_UNITS)})')
    dim = _UNITS[unit][0] if unit is not None else None
    is_cmd = target.startswith(CMD_PREFIX)
    if unit is None:
        ok, want = True, ''
    elif is_cmd:
        if len(target) == len(CMD_PREFIX):
            raise fail(where, f'a command target is {CMD_PREFIX}<actuator>')
        ok = dim in ('1', 'rad') or unit == 'us'      # duty, fin angle, or a pulse width
        want = 'duty (no unit), a pulse width (us) or a fin angle (deg, rad)'
    elif target in UNITS:
        ok = dim == UNITS[target]
        want = UNITS[target]
    else:
        ok, want = True, ''           # a raw channel: any unit, converted to its SI
    if not ok:
        raise fail(where, f'unit {unit!r} does not convert to {want}')
    sign = _number(item, 'sign', 1.0, where, fail)
    if sign not in (1.0, -1.0):
        raise fail(where, f'sign must be +1 or -1, got {item.get("sign")!r}')
    scale = _number(item, 'scale', 1.0, where, fail)
    if scale == 0.0:
        raise fail(where, 'scale must not be 0')
    idle = full = None
    if is_cmd and unit == 'us':
        idle, full = item.get('idle', pwm.get('idle')), item.get('full', pwm.get('full'))
        if idle is None or full is None:
            raise fail(where, 'a pulse width command needs `idle` and `full` (us), in the '
                              'entry or under `pwm:`')
        idle, full = _finite(idle, 'idle', where, fail), _finite(full, 'full', where, fail)
        if full == idle:
            raise fail(where, f'full ({full:g} us) must differ from idle ({idle:g} us)')
    elif 'idle' in item or 'full' in item:
        raise fail(where, '`idle`/`full` are for a pulse width (unit us) command target')
    optional = item.get('optional', False)
    if not isinstance(optional, bool):
        raise fail(where, f'optional must be true or false, got {optional!r}')
    return Entry(source=source, target=target, unit=unit, scale=scale,
                 offset=_number(item, 'offset', 0.0, where, fail), sign=sign,
                 optional=optional, idle=idle, full=full)


def _outliers(spec, targets: set[str], fail) -> dict[str, float]:
    if spec is None:
        return {}
    if not isinstance(spec, Mapping) or set(spec) - {'threshold', 'channels'}:
        raise fail('outliers', 'must be {threshold: SIGMAS, channels: [NAME, ...]} or '
                               '{channels: {NAME: SIGMAS}}')
    default = _number(spec, 'threshold', DEFAULT_THRESHOLD, 'outliers', fail)
    chans = spec.get('channels', [])
    if isinstance(chans, Mapping):
        out = {str(c): _number(chans, c, default, f'outliers.channels.{c}', fail)
               for c in chans}
    elif isinstance(chans, list):
        out = {str(c): default for c in chans}
    else:
        raise fail('outliers.channels', 'must be a list of names or a {name: sigmas} mapping')
    for c, v in out.items():
        if c not in targets:
            raise fail(f'outliers.channels.{c}', f'not a target of this map (have: '
                                                 f'{", ".join(sorted(targets))})')
        if not v > 0:
            raise fail(f'outliers.channels.{c}', f'threshold must be > 0, got {v}')
    return out
