"""Calibrate a vehicle whose parameters are unpublished on trials of its normal condition,
before its gap is diagnosed (DESIGN.md 7: calibrate before you diagnose).

    doc, info = calibrate('haizhe', ['data/haizhe/reference'], 'haizhe', jobs=2)

1. The vehicle file's `identify:` parameters are identified (lancelet_ros.ident) on every
   other reference trial (at most MAX_FIT of them); a file without that list is taken as it
   is, and every reference trial goes to step 2.
2. The other reference trials are diagnosed with the calibrated model. A normal trial should
   come out `none`: the 95th percentile of their held-out gap becomes `none_gap`, the 95th
   percentile of their best false-alarm candidate's score margin (a plant candidate fitted
   outside the range the other references give its effect) the `significance` a plant
   candidate must beat, and the largest fitted size of each sensor consistency candidate (bias, gain,
   latency of a channel; the highest but one of n) its `sensor_limits` entry, the size a
   fault must exceed, and the range each plant effect's fitted numbers span (widened by half
   of it on each side, `effect_range`) its `effect_ranges` entry; sizes and ranges only over
   the trials where the candidate was significant, so a fault is an effect fitted outside the
   range normal trials give it (an effect no normal trial finds significant has no range).
   The largest disagreement of each channel with what else measures its quantity (the
   consistency checks' gap before any sensor effect) is its `disagreement_limits` entry. So
   the reference trials' own spread (noise, trial-to-trial changes the model does not have)
   sets what counts as a gap. The check trials are diagnosed in `jobs` processes; a check
   trial whose diagnosis fails is left out and named in `info['check_errors']`, and when
   more than half of them fail (e.g. the worker processes could not start) the calibration
   raises CalibrationError instead of returning a model without its thresholds, which the
   cache would keep and every later diagnosis would use with none of them.
3. A raw pressure column that follows the depth channel on the references (|r| > 0.99 once
   each trial's start is taken off, e.g. the Haizhe's `press`) gets its linear relation to
   depth fitted (gap.consistency.PressureRelation), so a depth sensor's fault shows as the
   two disagreeing.

`info` is a plain dict (cached as YAML by gap.cache): fit figures, none_gap, significance,
pressure_relation, the trials used.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.gap.consistency import PressureRelation, tare
from lancelet_ros.gap.diagnose import VISIBLE_CLOSURE
from lancelet_ros.trials.trial_csv import CMD_PREFIX, MEASURED_CHANNELS

MAX_FIT = 40            # reference trials the parameters are identified on
MAX_CHECK = 30          # reference trials diagnosed for none_gap and significance
PERCENTILE = 95.0


class CalibrationError(InputError):
    """Reference trials that cannot calibrate the vehicle (names them and why)."""


def effect_range(values: Sequence[float]) -> list[float]:
    """[lo, hi] a normal trial's fitted number stays in: the references' span, widened by
    half of it on each side (a handful of references never show their whole spread)."""
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = 0.5 * (hi - lo)
    return [lo - pad, hi + pad]


def pressure_relation(logs) -> PressureRelation | None:
    """The linear relation of a raw column to `depth` over reference logs, when one column
    follows depth closely (|r| > 0.99, each trial's tare taken off) and is not a channel of
    the trial CSV."""
    known = set(MEASURED_CHANNELS) | {'t'}
    names = [c for c in logs[0].names if c not in known and not c.startswith(CMD_PREFIX)
             and all(c in log for log in logs)]
    best, best_r = None, 0.99
    D = np.concatenate([np.asarray(log['depth'], float) for log in logs])
    for c in names:
        P = np.concatenate([np.asarray(log[c], float) - tare(log[c]) for log in logs])
        ok = np.isfinite(P) & np.isfinite(D)
        if ok.sum() < 10 or np.std(P[ok]) == 0:
            continue
        r = abs(float(np.corrcoef(P[ok], D[ok])[0, 1]))
        if r > best_r:
            best, best_r = c, r
    return PressureRelation.fit(logs, best) if best else None


def calibrate(vehicle: str, references: Sequence[str], column_map: str | None = None,
              jobs: int = 1, progress=None) -> tuple[dict, dict]:
    """(calibrated vehicle document, info); see the module docstring."""
    import sys

    from lancelet_ros.gap import batch
    from lancelet_ros.gap.diagnose import DiagnoseOptions
    from lancelet_ros.ident.output_error import identify
    from lancelet_ros.ident.parameters import default_parameters
    from lancelet_ros.paths import read_yaml, vehicle_path
    from lancelet_ros.trials.reader import read_trial
    say = progress or (lambda line: print(f'calibrate: {line}', file=sys.stderr, flush=True))
    vpath = vehicle_path(vehicle)
    doc = read_yaml(vpath, 'vehicle file')
    logs = []
    for p in references:
        log = read_trial(p, column_map)
        logs.append(log.without_outliers() if log.outliers else log)
    if len(logs) < 2:
        raise CalibrationError(f'calibration needs at least 2 reference trials, '
                               f'got {len(logs)}')
    params = default_parameters(doc, vpath)
    if params:
        fit_logs, check_logs = logs[0::2][:MAX_FIT], logs[1::2][:MAX_CHECK]
        check_paths = list(references)[1::2][:MAX_CHECK]
    else:                      # nothing to identify: every reference shows the spread
        fit_logs, check_logs = [], logs[:MAX_CHECK]
        check_paths = list(references)[:MAX_CHECK]
    info: dict = {'vehicle': vpath, 'references': len(logs), 'fitted_on': len(fit_logs),
                  'checked_on': len(check_logs), 'params': {}}
    if params:
        say(f'calibrating {len(params)} parameters on {len(fit_logs)} reference trials')
        res = identify(doc, fit_logs, params, source=vpath, validate=check_logs[:10])
        doc = res.doc
        info['params'] = res.to_json()['params']
        info['fit'] = res.fit
        info['validation'] = res.validation
        info['warnings'] = list(res.warnings)
    relation = pressure_relation(logs)
    if relation is not None:
        info['pressure_relation'] = {'column': relation.column, 'a': relation.a,
                                     'b': relation.b}
    # what a normal trial looks like to the diagnosis of the calibrated model (the check
    # trials in `jobs` processes)
    gaps, margins, sensors, plants, disagreement = [], [], {}, {}, {}
    opt = DiagnoseOptions(column_map=column_map, calibration=doc, pressure_relation=relation)
    entries = batch.run([[p] for p in check_paths], vpath, opt, jobs=jobs,
                        progress=lambda line: say(f'checking reference trials: {line}'))
    failed = [e for e in entries if 'error' in e]
    if 2 * len(failed) > len(entries):
        raise CalibrationError(
            f'{len(failed)} of {len(entries)} reference trials could not be diagnosed with '
            f'the calibrated model, so it has no thresholds; first: {failed[0]["error"]}')
    if failed:
        info['check_errors'] = [{'trial': e['trial'], 'error': e['error']} for e in failed]
        say(f'{len(failed)} reference trial(s) left out of the thresholds: '
            + '; '.join(e['error'] for e in failed))
    for i, entry in enumerate(entries):
        if 'error' in entry:
            continue
        gaps.append(entry['verdict']['gap_before'])
        for c in entry['candidates']:
            significant = c['score'] < -DiagnoseOptions.significance
            # a candidate's numbers count only where it was significant on a normal trial
            # (where it could be a false alarm): an unidentified plant effect's wander
            # freely, and a sensor latency whose fit is flat drifts to its bound
            if c['check'] == 'replay' and 'also' not in c and significant:
                for f, v in c['params'].items():
                    plants.setdefault(_key(c), {}).setdefault(f, {})[i] = float(v)
            if c['check'] == 'consistency':
                # how far a healthy channel disagrees with what else measures its quantity
                agree = disagreement.setdefault(c['target'], {})
                agree[i] = max(agree.get(i, 0.0), float(c['gap_before']))
                if significant:
                    key = f'{c["effect"]}:{c["target"]}'
                    v = next(iter(c['params'].values()))
                    neutral = 1.0 if c['effect'] == 'sensor_gain' else 0.0
                    sensors.setdefault(key, []).append(abs(v - neutral))
    for i, entry in enumerate(entries):
        if 'error' not in entry:
            margins.append(_false_alarm_margin(entry, i, plants, opt.min_shrink))
    if gaps:
        info['none_gap'] = float(np.percentile(gaps, PERCENTILE))
        info['significance'] = max(DiagnoseOptions.significance,
                                   float(np.percentile(margins, PERCENTILE)))
        info['reference_gaps'] = {'median': float(np.median(gaps)),
                                  'p95': info['none_gap'], 'n': len(gaps)}
        info['disagreement_limits'] = {
            k: float(np.percentile(list(v.values()), 100.0 - 100.0 / (len(v) + 1)))
            for k, v in disagreement.items()}
        # how far a healthy sensor's consistency fit strays from neutral on these trials
        info['sensor_limits'] = {k: float(np.percentile(v, 100.0 - 100.0 / (len(v) + 1)))
                                 for k, v in sensors.items()}
        # the range each plant effect's fitted numbers span on normal trials
        info['effect_ranges'] = {k: {f: effect_range(list(v.values()))
                                     for f, v in fields.items()}
                                 for k, fields in plants.items()}
    return doc, info


def _key(c: dict) -> str:
    return f'{c["effect"]}:{c["target"]}' if c['target'] else c['effect']


def _false_alarm_margin(entry: dict, i: int, plants: dict, min_shrink: float) -> float:
    """The score margin of reference trial i's best plant candidate that would be a false
    alarm: one that closes min_shrink of the gap and at least VISIBLE_CLOSURE of it (a
    significant candidate that closes next to nothing is a real but negligible
    discrepancy, as the verdict says) and is fitted outside the range the
    other references give its effect (left out: within it, the verdict's own range check
    already calls it normal; a discrepancy every normal trial shares, e.g. a motor lag a
    little off the file's, would otherwise set a threshold no fault could pass)."""
    def normal(c):
        fields = plants.get(_key(c), {})
        for f, v in c['params'].items():
            others = [x for j, x in fields.get(f, {}).items() if j != i]
            if len(others) < 2:
                return False
            lo, hi = effect_range(others)
            if not lo <= v <= hi:
                return False
        return bool(c['params'])

    scores = [c['score'] for c in entry['candidates'] if c['check'] == 'replay'
              and c['shrink'] >= min_shrink and not normal(c)
              and c['gap_before'] - c['gap_after'] >= VISIBLE_CLOSURE]
    return max(0.0, -min(scores)) if scores else 0.0


def options_from(info: dict, **kwargs):
    """DiagnoseOptions with a calibration's none_gap, significance and pressure relation."""
    from lancelet_ros.gap.diagnose import DiagnoseOptions
    rel = info.get('pressure_relation')
    extra = {}
    if info.get('none_gap') is not None and math.isfinite(info['none_gap']):
        extra['none_gap'] = float(info['none_gap'])
    if info.get('significance') is not None:
        extra['significance'] = float(info['significance'])
    if rel:
        extra['pressure_relation'] = PressureRelation(rel['column'], float(rel['a']),
                                                      float(rel['b']))
    if info.get('sensor_limits'):
        extra['sensor_limits'] = {k: float(v) for k, v in info['sensor_limits'].items()}
    if info.get('disagreement_limits'):
        extra['disagreement_limits'] = {k: float(v)
                                        for k, v in info['disagreement_limits'].items()}
    if info.get('effect_ranges'):
        extra['effect_ranges'] = {k: {f: [float(a), float(b)] for f, (a, b) in v.items()}
                                  for k, v in info['effect_ranges'].items()}
    return DiagnoseOptions(**extra, **kwargs)
