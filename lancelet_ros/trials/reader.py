"""One reader for every trial log: the trial CSV, `lancelet sim` recordings, other CSVs.

    log = read_trial('out/trial.csv')                          # trial CSV (trial_csv.py)
    log = read_trial('out/trial.mcap')                         # a `lancelet sim` recording
    log = read_trial('Normal_3.csv', column_map='haizhe')      # config/trials/haizhe.yaml
    logs = read_trials(['runs/', 'extra.csv'], column_map=...) # files and folders

Every source gives the trial CSV's vocabulary: `t` (s), `cmd_<actuator>` columns, the
measured channels in SI (depth m down, roll/pitch/yaw rad ZYX, p/q/r rad/s, ax/ay/az m/s^2,
...; body FLU, earth ENU) and, from a column map, raw channels under their own names. `t` is
the file's for a trial CSV and a recording (s from the run's start, as in truth.csv); from a
column map it counts from 0 at the first row kept.

What is checked (TrialFileError, a ValueError, naming the file): an empty file, or one with
no data row (also after a truncated last line was dropped); a missing column (named, with the
map entry that wanted it); `t` not increasing (the line); fewer than 2 rows. What is reported,
never silently dropped or kept: a truncated last line (dropped, warning), NaN rows (skipped,
`nan_rows` and a warning naming the lines), single-sample outliers (`outliers`: channel ->
times, and a warning; the data keep them, `without_outliers()` interpolates over them).
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping

import numpy as np

from lancelet_ros.trials.checks import channel_outliers, check_time, drop_nan_rows
from lancelet_ros.trials.column_map import ColumnMap, column_map_from_dict, load_column_map
from lancelet_ros.trials.trial_csv import TrialFileError, TrialLog, read_csv, read_trial_csv

# single-sample outlier test on a trial CSV or a recording: the pressure depth and its port
DEFAULT_OUTLIERS = {'depth': 6.0, 'p_static': 6.0}
TRIAL_EXTENSIONS = ('.csv', '.mcap')


def read_trial(path: str | os.PathLike, column_map: str | ColumnMap | Mapping | None = None,
               *, vehicle=None) -> TrialLog:
    """A trial log from a trial CSV, a `lancelet sim` MCAP recording (by its extension), or
    any CSV through `column_map` (a ColumnMap, a YAML path, a name in config/trials/, or the
    parsed YAML). `vehicle` (VehicleParams, name or path) is for a recording without its
    `lancelet_sim` metadata. See the module doc for the checks."""
    path = os.fspath(path)
    if path.endswith('.mcap'):
        if column_map is not None:
            raise TrialFileError(f'{path}: an MCAP recording is read without a column map '
                                 '(column maps are for CSV files)')
        from lancelet_ros.trials.recording import trial_from_recording
        log, _truth = trial_from_recording(path, vehicle)
        return _checked(log.columns, np.arange(len(log)) + 1, path, log.warnings,
                        DEFAULT_OUTLIERS, 'row')
    if column_map is None:
        try:
            log = read_trial_csv(path)
        except TrialFileError as e:
            if 'missing column' in str(e) or '`cmd_<actuator>`' in str(e):
                raise TrialFileError(f'{e}; a CSV in another layout is read through a column '
                                     'map (config/trials/)') from None
            raise
        return _checked(log.columns, np.arange(len(log)) + 2, path, log.warnings,
                        DEFAULT_OUTLIERS)
    return _read_mapped(path, _column_map(column_map))


def read_trials(paths: str | os.PathLike | Iterable[str | os.PathLike],
                column_map: str | ColumnMap | Mapping | None = None, *,
                vehicle=None) -> list[TrialLog]:
    """Trial logs of files and folders, in the order given, each folder's files sorted by
    name. A folder contributes its *.csv and *.mcap files except `truth.csv` and an X.mcap
    beside an X.csv (`lancelet sim` writes both from one run: it is read once, as the CSV)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    cmap = None if column_map is None else _column_map(column_map)
    files = []
    for p in map(os.fspath, paths):
        if os.path.isdir(p):
            found = _folder_trials(p)
            if not found:
                raise TrialFileError(f'{p}: no trial file (*.csv, *.mcap) in this folder')
            files += found
        elif os.path.exists(p):
            files.append(p)
        else:
            raise FileNotFoundError(f'trial file not found: {p}')
    if not files:
        raise ValueError('no trial file given')
    return [read_trial(f, cmap, vehicle=vehicle) for f in files]


def _folder_trials(folder: str) -> list[str]:
    names = sorted(n for n in os.listdir(folder) if n.endswith(TRIAL_EXTENSIONS)
                   and os.path.isfile(os.path.join(folder, n)))
    csv_stems = {n[:-4] for n in names if n.endswith('.csv')}
    keep = [n for n in names if n != 'truth.csv'
            and not (n.endswith('.mcap') and n[:-5] in csv_stems)]
    return [os.path.join(folder, n) for n in keep]


def _column_map(column_map) -> ColumnMap:
    if isinstance(column_map, ColumnMap):
        return column_map
    if isinstance(column_map, Mapping):
        return column_map_from_dict(column_map)
    return load_column_map(os.fspath(column_map))


def _read_mapped(path: str, cmap: ColumnMap) -> TrialLog:
    raw = read_csv(path, required=())
    notes = list(raw.warnings)
    missing = [(e.source, e.target) for e in cmap.entries
               if not e.optional and e.source not in raw]
    if cmap.time_column not in raw:
        missing.insert(0, (cmap.time_column, 'time'))
    if missing:
        wanted = ', '.join(f'{s} (for {t})' for s, t in missing)
        raise TrialFileError(f'{path}: missing column(s) {wanted} that column map '
                             f'{cmap.source} reads (have: {", ".join(raw.names)})')
    columns = {'t': raw[cmap.time_column] * cmap.time_scale}
    for e in cmap.entries:
        if e.source not in raw:
            notes.append(f'{path}: no column `{e.source}`: optional `{e.target}` of column '
                         f'map {cmap.source} left out')
            continue
        columns[e.target] = e.convert(raw[e.source])
    log = _checked(columns, np.arange(len(raw)) + 2, path, notes, {}, shift_time=True)
    # the outlier test on the converted, NaN-free, time-shifted columns
    found, onotes = channel_outliers(log.t, log.columns, cmap.outliers, path)
    log.outliers.update(found)
    log.warnings.extend(onotes)
    return log


def _checked(columns: dict[str, np.ndarray], lines: np.ndarray, source: str,
             notes: list[str], outliers: dict[str, float], what: str = 'line',
             shift_time: bool = False) -> TrialLog:
    """NaN rows skipped and counted, time checked, outliers found: the TrialLog."""
    columns, lines, n_nan, nan_notes = drop_nan_rows(columns, lines, source, what)
    t = columns['t']
    check_time(t, lines, source, TrialFileError, what)
    if t.size < 2:
        raise TrialFileError(f'{source}: one data row ({what} {int(lines[0])}): a trial log '
                             'needs at least 2')
    if shift_time:
        columns['t'] = t - t[0]
    found, out_notes = channel_outliers(columns['t'], columns, outliers, source)
    return TrialLog(columns, source=source, warnings=list(notes) + nan_notes + out_notes,
                    nan_rows=n_nan, outliers=found)
