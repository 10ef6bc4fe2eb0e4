"""How far any label-free detector can tell one Haizhe trial from normal: the dev conditions
against the spread of the reference trials, on summary features of the logs.

`lancelet bench haizhe-spread [--haizhe DIR] [--json OUT]`

A ceiling for the gap diagnosis's per-trial target on this data, with no model in it: each
trial is reduced to its dive rate (1-3 and 3-6 s after the collective step), its roll and
pitch change from before the step, and its yaw rate (1-3, 3-6, 6 s-end), each with its
linear trend on the step's command level taken out (fitted on reference/). A trial is
abnormal when it lies farther from the reference trials than 95% of them lie from the others
(leave-one-out): by the Mahalanobis distance to their mean, and by the mean distance to its
5 nearest references (features in reference standard deviations). The folders' labels only
count the result per condition; no threshold sees them. `detected` per condition is the
fraction called abnormal (a diagnosis that names the fault must at least detect it);
`false_alarms` is the references' (5% by construction).
"""
from __future__ import annotations

import glob
import os

import numpy as np
from lancelet_ros.bench.gap import HAIZHE

WINDOWS = ((1.0, 3.0), (3.0, 6.0), (6.0, 1e9))       # s after the step
NEIGHBOURS = 5
PERCENTILE = 95.0


def add_arguments(parser) -> None:
    parser.add_argument('--haizhe', default=HAIZHE, help='Haizhe data folder (reference/, '
                                                         'dev/)')


def features(log) -> tuple[float, np.ndarray]:
    """(command level after the step, the feature vector) of one trial log."""
    c = log.columns
    t = np.asarray(c['t'])
    cmd = np.mean([np.asarray(c[k]) for k in c if k.startswith('cmd_')], axis=0)
    k = int(np.argmax(np.abs(cmd - cmd[0]) > 1e-9))
    if k == 0:
        raise ValueError(f'{log.source}: no command step')
    ts = t[k]
    out = []
    for i, (a, b) in enumerate(WINDOWS):
        m = (t > ts + a) & (t < ts + b)
        if m.sum() < 5:
            raise ValueError(f'{log.source}: too short for the window {a:g}-{b:g} s')
        if i < 2:
            out.append(np.polyfit(t[m], np.asarray(c['depth'])[m], 1)[0])
        for ch in ('roll', 'pitch'):
            x = np.asarray(c[ch])
            out.append(np.mean(x[m]) - np.mean(x[:k]))
        out.append(np.mean(np.asarray(c['r'])[m]))
    return float(np.mean(cmd[k:])), np.array(out)


def _distances(X: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Mahalanobis distance to the mean of R, mean distance to the NEIGHBOURS nearest rows
    of R in R's standard deviations) of each row of X."""
    d = X - R.mean(0)
    maha = np.sqrt(np.sum(d * np.linalg.solve(np.cov(R.T), d.T).T, axis=1))
    near = np.sort(np.linalg.norm((R[None] - X[:, None]) / R.std(0), axis=2), 1)
    return maha, near[:, :NEIGHBOURS].mean(1)


def run(args) -> dict:
    from lancelet_ros.trials.reader import read_trial

    def load(paths):
        level, X = [], []
        for p in paths:
            log = read_trial(p, 'haizhe')
            log = log.without_outliers() if log.outliers else log
            a, x = features(log)
            level.append(a)
            X.append(x)
        return np.array(level), np.array(X)

    ref_level, R = load(sorted(glob.glob(os.path.join(args.haizhe, 'reference', '*.csv'))))
    # the trend of each feature on the command level, from the references
    A = np.c_[np.ones(len(R)), ref_level - ref_level.mean()]
    coef = np.linalg.lstsq(A, R, rcond=None)[0]

    def detrended(level, X):
        return X - np.c_[np.ones(len(X)), level - ref_level.mean()] @ coef

    R = detrended(ref_level, R)
    # each reference against the others
    maha, knn = np.array([[v[0] for v in _distances(R[i:i + 1], np.delete(R, i, 0))]
                          for i in range(len(R))]).T
    limits = {'mahalanobis': float(np.percentile(maha, PERCENTILE)),
              'neighbours': float(np.percentile(knn, PERCENTILE))}
    out = {'references': len(R), 'features': int(R.shape[1]), 'limits': limits,
           'false_alarms': {'mahalanobis': float(np.mean(maha > limits['mahalanobis'])),
                            'neighbours': float(np.mean(knn > limits['neighbours']))},
           'detected': {}}
    for folder in sorted(glob.glob(os.path.join(args.haizhe, 'dev', '*'))):
        paths = sorted(glob.glob(os.path.join(folder, '*.csv')))
        if not paths:
            continue
        m, k = _distances(detrended(*load(paths)), R)
        out['detected'][os.path.basename(folder)] = {
            'trials': len(paths), 'mahalanobis': float(np.mean(m > limits['mahalanobis'])),
            'neighbours': float(np.mean(k > limits['neighbours']))}
    return out
