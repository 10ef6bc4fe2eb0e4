"""The trial CSV and the truth CSV (DESIGN.md section 6): column names, writing, reading.

trial.csv: `t`, one `cmd_<actuator>` per actuator (duty fraction for thrusters, rad for fins),
then the measured channels in SI: depth (m, down, from the static port), roll, pitch, yaw (rad,
ZYX), p, q, r (rad/s, gyro), u (m/s through the water, pitot), ax, ay, az (m/s^2, specific
force), mx, my, mz (T), p_static, p_pitot (Pa), voltage (V, supply).
truth.csv: `t, x, y, z, depth, qw, qx, qy, qz, roll, pitch, yaw, u, v, w, p, q, r` (ENU
position of the CB, body->ENU quaternion, body velocities) then `thrust_<thruster>` (N).

`read_csv` is the parser under every trial log (trials/reader.py adds the column maps, the
MCAP recordings, NaN rows and outliers): it names the missing column, the row and column of a
bad value, and tolerates a truncated last line (a log cut off when the vehicle lost power)
with a warning. An empty cell reads as NaN (a missing value, as pandas writes it).
"""
from __future__ import annotations

import csv
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.errors import InputError

MEASURED_CHANNELS = ('depth', 'roll', 'pitch', 'yaw', 'p', 'q', 'r', 'u', 'ax', 'ay', 'az',
                     'mx', 'my', 'mz', 'p_static', 'p_pitot', 'voltage')
TRUTH_STATE_COLUMNS = ('t', 'x', 'y', 'z', 'depth', 'qw', 'qx', 'qy', 'qz', 'roll', 'pitch',
                       'yaw', 'u', 'v', 'w', 'p', 'q', 'r')
UNITS = {'t': 's', 'depth': 'm', 'roll': 'rad', 'pitch': 'rad', 'yaw': 'rad', 'p': 'rad/s',
         'q': 'rad/s', 'r': 'rad/s', 'u': 'm/s', 'v': 'm/s', 'w': 'm/s', 'ax': 'm/s^2',
         'ay': 'm/s^2', 'az': 'm/s^2', 'mx': 'T', 'my': 'T', 'mz': 'T', 'p_static': 'Pa',
         'p_pitot': 'Pa', 'voltage': 'V', 'x': 'm', 'y': 'm', 'z': 'm'}
CMD_PREFIX = 'cmd_'
THRUST_PREFIX = 'thrust_'
_FMT = '%.10g'


class TrialFileError(InputError):
    """A trial or truth file that cannot be read; the message names the file and the fault."""


def trial_columns(actuators: Sequence[str]) -> list[str]:
    return ['t'] + [CMD_PREFIX + a for a in actuators] + list(MEASURED_CHANNELS)


def truth_columns(thrusters: Sequence[str]) -> list[str]:
    return list(TRUTH_STATE_COLUMNS) + [THRUST_PREFIX + n for n in thrusters]


@dataclass
class TrialLog:
    """Columns of a CSV by name, each a float array of the same length.

    `warnings`: what the reader found and did (a dropped truncated line, skipped NaN rows,
    outliers), one sentence each naming the file. `nan_rows`: rows skipped because a column
    in use was NaN. `outliers`: channel -> times (s, values of `t`) of the single-sample
    outliers found (trials/checks.py), still in the data: `without_outliers()` returns a copy
    with them replaced by interpolation.
    """
    columns: dict[str, np.ndarray]
    source: str = '<memory>'
    warnings: list[str] = field(default_factory=list)
    nan_rows: int = 0
    outliers: dict[str, list[float]] = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.columns['t']

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    @property
    def actuators(self) -> list[str]:
        """Actuator names from the `cmd_*` columns, in file order."""
        return [c[len(CMD_PREFIX):] for c in self.columns if c.startswith(CMD_PREFIX)]

    @property
    def commands(self) -> np.ndarray:
        """(N, n_actuators) commands in the order of `actuators`."""
        return np.column_stack([self.columns[CMD_PREFIX + a] for a in self.actuators])

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f'{self.source}: no column `{name}` (have: '
                           f'{", ".join(self.columns)})') from None

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def without_outliers(self) -> TrialLog:
        """A copy with each reported outlier replaced by linear interpolation in t between the
        channel's neighbouring good samples (roll and yaw unwrapped first); `outliers` empty,
        a warning saying what was replaced."""
        from lancelet_ros.trials.checks import interpolate_over
        columns = {k: v.copy() for k, v in self.columns.items()}
        done = []
        for name, times in self.outliers.items():
            if times:
                bad = np.isin(self.t, np.asarray(times, dtype=float))
                columns[name] = interpolate_over(self.t, columns[name], bad, name)
                done.append(f'{len(times)} in `{name}`')
        notes = list(self.warnings)
        if done:
            notes.append(f'{self.source}: replaced outliers by interpolation: '
                         f'{", ".join(done)}')
        return TrialLog(columns, source=self.source, warnings=notes, nan_rows=self.nan_rows)


def write_csv(path: str, columns: Mapping[str, np.ndarray],
              order: Iterable[str] | None = None) -> str:
    """Write named columns (equal lengths) as CSV with a header row; returns the path."""
    names = list(order) if order is not None else list(columns)
    missing = [n for n in names if n not in columns]
    if missing:
        raise ValueError(f'{path}: no data for column(s) {", ".join(missing)}')
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    np.savetxt(path, data, fmt=_FMT, delimiter=',', header=','.join(names), comments='')
    return path


def read_csv(path: str, required: Sequence[str] = ('t',)) -> TrialLog:
    """Read a numeric CSV with a header row into a TrialLog.

    Raises TrialFileError naming the file and: no header or no data row, a missing required
    column, a duplicated column, a row with the wrong number of values, a value that is not a
    number (row and column), or `t` not increasing. A last line cut short (fewer values than
    the header, or a value that does not parse with no final newline after it) is dropped with
    a warning. NaN (written `nan` or left empty) is kept: trials/reader.py skips those rows.
    """
    try:
        with open(path, newline='') as f:
            text = f.read()
    except FileNotFoundError:
        raise FileNotFoundError(f'trial file not found: {path}') from None
    rows = list(csv.reader(text.splitlines()))
    if not rows or not any(c.strip() for c in rows[0]):
        raise TrialFileError(f'{path}: empty file, expected a header row')
    header = [c.strip() for c in rows[0]]
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise TrialFileError(f'{path}: column(s) {", ".join(dup)} appear more than once')
    missing = [c for c in required if c not in header]
    if missing:
        raise TrialFileError(f'{path}: missing column(s) {", ".join(missing)} '
                             f'(have: {", ".join(header)})')
    body = rows[1:]
    while body and not any(c.strip() for c in body[-1]):
        body.pop()      # trailing blank lines
    notes = []
    data = np.empty((len(body), len(header)))
    n_ok = len(body)
    for i, row in enumerate(body):
        line = i + 2    # 1-based, the header is line 1
        last = i == len(body) - 1
        try:
            if len(row) != len(header):
                raise TrialFileError(f'{path}: line {line} has {len(row)} values, '
                                     f'the header has {len(header)}')
            for j, cell in enumerate(row):
                try:
                    data[i, j] = float(cell) if cell.strip() else np.nan
                except ValueError:
                    raise TrialFileError(f'{path}: line {line}, column `{header[j]}`: '
                                         f'not a number: {cell!r}') from None
        except TrialFileError as e:
            short = len(row) < len(header)
            if last and (short or not text.endswith(('\n', '\r'))):
                notes.append(f'{path}: last line {line} is truncated ({e}); dropped it')
                warnings.warn(notes[-1], stacklevel=2)
                n_ok = i
                break
            raise
    data = data[:n_ok]
    if n_ok == 0:
        raise TrialFileError(f'{path}: no data rows after the header'
                             + (f' ({notes[-1]})' if notes else ''))
    log = TrialLog({c: data[:, j].copy() for j, c in enumerate(header)}, source=path,
                   warnings=notes)
    if 't' in log.columns and len(log) > 1:
        bad = np.flatnonzero(np.diff(log.t) <= 0.0)
        if bad.size:
            raise TrialFileError(f'{path}: line {bad[0] + 3}: `t` must increase, '
                                 f'{log.t[bad[0] + 1]!r} follows {log.t[bad[0]]!r}')
    return log


def read_trial_csv(path: str, channels: Sequence[str] = ('depth', 'roll', 'pitch', 'yaw',
                                                         'p', 'q', 'r', 'u')) -> TrialLog:
    """A trial CSV: `t`, at least one `cmd_*` column and the required measured `channels`."""
    log = read_csv(path, required=('t',) + tuple(channels))
    if not log.actuators:
        raise TrialFileError(f'{path}: no `cmd_<actuator>` column (have: '
                             f'{", ".join(log.names)})')
    return log


def read_truth_csv(path: str) -> TrialLog:
    """A truth CSV: the state columns of TRUTH_STATE_COLUMNS, then `thrust_*`."""
    return read_csv(path, required=TRUTH_STATE_COLUMNS)
