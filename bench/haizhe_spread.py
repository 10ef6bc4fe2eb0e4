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


def _leave_one_out(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Mahalanobis, nearest-neighbour) distance of each reference from the others."""
    n = len(R)
    maha = np.empty(n)
    for i in range(n):
        others = np.delete(R, i, 0)
        d = R[i] - others.mean(0)
        maha[i] = np.sqrt(d @ np.linalg.solve(np.cov(others.T), d))
    s = R.std(0)
    D = np.linalg.norm((R[None] - R[:, None]) / s, axis=2)
    np.fill_diagonal(D, np.inf)
    return maha, np.sort(D, 1)[:, :NEIGHBOURS].mean(1)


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
    maha, knn = _leave_one_out(R)
    limits = {'mahalanobis': float(np.percentile(maha, PERCENTILE)),
              'neighbours': float(np.percentile(knn, PERCENTILE))}
    mean, cov_inv, s = R.mean(0), np.linalg.inv(np.cov(R.T)), R.std(0)
    out = {'references': len(R), 'features': int(R.shape[1]), 'limits': limits,
           'false_alarms': {'mahalanobis': float(np.mean(maha > limits['mahalanobis'])),
                            'neighbours': float(np.mean(knn > limits['neighbours']))},
           'detected': {}}
    for folder in sorted(glob.glob(os.path.join(args.haizhe, 'dev', '*'))):
        paths = sorted(glob.glob(os.path.join(folder, '*.csv')))
        if not paths:
            continue
        X = detrended(*load(paths))
        d = X - mean
        m = np.sqrt(np.einsum('ij,jk,ik->i', d, cov_inv, d))
        D = np.sort(np.linalg.norm((R[None] - X[:, None]) / s, axis=2), 1)
        k = D[:, :NEIGHBOURS].mean(1)
        out['detected'][os.path.basename(folder)] = {
            'trials': len(X), 'mahalanobis': float(np.mean(m > limits['mahalanobis'])),
            'neighbours': float(np.mean(k > limits['neighbours']))}
    return out
