"""`lancelet model compose --report DIR`: the verification of the standard reference model method
on the Lancelet configurations A1B1, A2B1, A1B2, A2B2 (thesis 5.6, tables 5.8 and 5.9,
figures 5.6 to 5.9), with synthetic trials in place of the tank.

    geometry:   compose(config) from the sections alone         DIR/vehicles/CFG_geometry.yaml
    truth:      geometry + the hidden per-section corrections of
                config/synthetic_truth/lancelet_sections.yaml   DIR/vehicles/CFG_truth.yaml
    trials:     zigzag 60 s + surge 20 s of the truth (the reference: zigzag 120 s + surge),
                through the sensor models and the
                onboard attitude filter (trials.runner)          DIR/trials/CFG/*/trial.csv
    reference:  A1B1 identified (lancelet_ros.ident, the nine hull terms, from the geometry
                vehicle) on its own trials, seeds apart from A1B1's    DIR/reference/vehicle.yaml
    predicted:  compose(config, reference=that file)             DIR/vehicles/CFG_predicted.yaml
    identified: each configuration identified on its own trials
    figures:    a held-out zigzag's commands replayed open loop through the predicted,
                identified and geometry vehicles against the truth's trajectory

This module (not lancelet_ros/modular/) is the only reader of the synthetic truth besides the
tests. report.json is {CONFIG: {COEFFICIENT: {"predicted", "geometry", "identified"}}} with the
coefficients of lancelet_ros.modular.axes (the mean of the two planes); details.json has the
per-plane values, standard errors, the truth, the offsets and the trajectory errors.
"""
from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable

import numpy as np
import yaml

from lancelet_ros.modular.axes import KINDS, PLANES, TERMS, NormalForceCoefficients
from lancelet_ros.modular.compose import (
    Composition,
    coefficient_terms,
    compose,
    write_vehicle,
)

CONFIGS = {'A1B1': ['A1', 'M1', 'B1'], 'A2B1': ['A2', 'M1', 'B1'],
           'A1B2': ['A1', 'M1', 'B2'], 'A2B2': ['A2', 'M1', 'B2']}
REFERENCE = 'A1B1'
TRIALS = (('zigzag', 60.0), ('surge', 20.0))
# the reference configuration gets the longer campaign (it is identified once, thoroughly;
# the others only to check the prediction): its identification error is carried into every
# prediction
REFERENCE_TRIALS = (('zigzag', 120.0), ('surge', 20.0))
HELD_OUT = ('zigzag', 30.0)          # the trajectory figures' commands
REPLAY_WINDOW = 15.0                 # s of open-loop replay scored and drawn
CHANNELS = ('u', 'yaw', 'pitch', 'r', 'q', 'depth')
TRUTH_FILE = ('synthetic_truth', 'lancelet_sections.yaml')


def truth_path() -> str:
    from lancelet_ros.paths import config_path
    return config_path(*TRUTH_FILE)


def truth_corrections(comp: Composition, truth: dict) -> NormalForceCoefficients:
    """The hidden corrections of a composed vehicle, about its CB (the file's header)."""
    d = comp.family.d
    total = NormalForceCoefficients()
    hull = [p for p in comp.placements if p.section.is_hull]
    for p in hull:
        e = (truth.get('sections') or {}).get(p.name)
        if not e:
            continue
        nf = e.get('normal_force') or {}
        here = NormalForceCoefficients(C_N_alpha=float(nf.get('C_N_alpha', 0.0)))
        corr = here.moved(-float(nf.get('at', 0.0)) / d) + NormalForceCoefficients(
            C_m_q=float(e.get('C_m_q', 0.0)), C_A0=float(e.get('C_A0', 0.0)))
        total = total + corr.moved(p.x_joint / d)
    joints = len(hull) - 1
    return total + NormalForceCoefficients(
        C_A0=joints * float((truth.get('joint') or {}).get('C_A0', 0.0)))


def _with_coefficients(comp: Composition, coefs: NormalForceCoefficients, name: str,
                       note: str) -> Composition:
    """A copy of comp's document with other hull coefficients (both planes)."""
    import copy
    out = copy.copy(comp)
    out.coefficients = {p: coefs for p in PLANES}
    doc = copy.deepcopy(comp.doc)
    doc['name'] = name
    doc['description'] = note
    doc['coefficients'] = coefficient_terms(out.coefficients, comp.family)
    doc['modular'] = dict(doc['modular'], method='synthetic truth',
                          coefficients={p: coefs.as_dict() for p in PLANES})
    out.doc = doc
    return out


def _plane_coefficients(terms: dict, rho: float, d: float) -> dict[str, NormalForceCoefficients]:
    return {p: NormalForceCoefficients.from_derivatives(terms, rho, d, p) for p in PLANES}


def _mean(c: dict[str, NormalForceCoefficients]) -> NormalForceCoefficients:
    a, b = c['vertical'], c['horizontal']
    return NormalForceCoefficients(*(0.5 * (x + y) for x, y in
                                     zip(a.as_dict().values(), b.as_dict().values())))


def _stderr(res, rho: float, d: float) -> dict[str, float]:
    """Standard error of each plane-mean coefficient (the planes' terms taken independent)."""
    se = {n.split('.', 1)[1]: s for n, s in zip(res.names, res.stderr)}
    q = 0.5 * rho * math.pi * d * d / 4.0
    scale = {'C_N_alpha': q, 'C_N_q': q * d, 'C_m_alpha': q * d, 'C_m_q': q * d * d,
             'C_A0': q}
    pairs = {'C_N_alpha': ('Z_uw', 'Y_uv'), 'C_N_q': ('Z_uq', 'Y_ur'),
             'C_m_alpha': ('M_uw', 'N_uv'), 'C_m_q': ('M_uq', 'N_ur'), 'C_A0': ('X_uu',)}
    out = {}
    for k, names in pairs.items():
        v = [se[n] ** 2 for n in names]
        out[k] = math.sqrt(sum(v)) / len(v) / scale[k]
    return out


def _trials(params, cfg: str, seed: int, out_dir: str, which=TRIALS):
    from lancelet_ros.trials.runner import run_trial, write_trial
    from lancelet_ros.trials.trial_csv import TrialLog
    logs, results = [], []
    for k, (man, dur) in enumerate(which):
        r = run_trial(params, man, duration=dur, seed=seed + k, rate=50.0)
        folder = os.path.join(out_dir, f'{man}_seed{seed + k}')
        write_trial(r, folder, plot=False)
        logs.append(TrialLog(dict(r.trial), source=os.path.join(folder, 'trial.csv')))
        results.append(r)
    return logs, results


def _identify(doc: dict, source: str, logs, out_dir: str):
    from lancelet_ros.ident.output_error import identify
    from lancelet_ros.ident.report import write_outputs
    res = identify(doc, logs, [f'coefficients.{t}' for t in TERMS], source=source)
    write_outputs(res, source, out_dir, [t.source for t in logs], plot=False)
    return res


def _replay(params, result, window: float) -> dict[str, np.ndarray]:
    """The held-out trial's commands through `params` open loop from its first true state."""
    from lancelet_ros.model import quaternion as Q
    from lancelet_ros.model.types import SimulationError
    from lancelet_ros.model.vehicle import Vehicle
    from lancelet_ros.trials.trial_csv import CMD_PREFIX
    v = Vehicle(params)
    tr = result.truth
    t = tr['t']
    n = int(np.searchsorted(t, window)) + 1
    U = np.column_stack([result.trial[CMD_PREFIX + a][:n] for a in v.actuators])
    dt_log = float(t[1] - t[0])
    sub = max(1, round(dt_log / 0.005))
    x0 = v.initial_state(position=(float(tr['x'][0]), float(tr['y'][0]), float(tr['z'][0])),
                         nu=[float(tr[c][0]) for c in ('u', 'v', 'w', 'p', 'q', 'r')])
    x0[3:7] = [tr['qw'][0], tr['qx'][0], tr['qy'][0], tr['qz'][0]]
    out = {'t': t[:n]}
    try:
        traj = v.simulate(x0, np.repeat(U[:-1], sub, axis=0), dt_log / sub)
    except SimulationError as e:           # a diverging replay is a result, not a crash
        out['error'] = str(e)
        return out
    X = traj.x[::sub]
    rpy = Q.to_euler(X[:, 3:7])
    out.update({'u': X[:, 7], 'q': X[:, 11], 'r': X[:, 12], 'depth': -X[:, 2],
                'roll': rpy[:, 0], 'pitch': rpy[:, 1], 'yaw': np.unwrap(rpy[:, 2])})
    return out


def _nrms(truth: dict, model: dict, n: int) -> dict[str, float | None]:
    out = {}
    for c in CHANNELS:
        if c not in model:
            out[c] = None
            continue
        y = np.unwrap(truth[c][:n]) if c == 'yaw' else truth[c][:n]
        e = model[c][:n] - y
        span = float(np.sqrt(np.mean((y - y[0]) ** 2))) or 1.0
        out[c] = float(np.sqrt(np.mean(e**2)) / span)
    return out


def run_report(out_dir: str, seed: int = 1, library: str | None = None,
               truth_file: str | None = None, plot: bool = True,
               progress: Callable[[str], None] | None = None) -> dict:
    """Run the experiment into out_dir; returns the report.json document."""
    from lancelet_ros.model.params import vehicle_from_dict
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    tpath = truth_file or truth_path()
    with open(tpath) as f:
        truth = yaml.safe_load(f)
    vdir = os.path.join(out_dir, 'vehicles')
    os.makedirs(vdir, exist_ok=True)
    geo, tru, files = {}, {}, {}
    for k, (cfg, names) in enumerate(CONFIGS.items()):
        g = compose(names, library=library, name=f'lancelet_{cfg}_geometry')
        geo[cfg] = g
        files[cfg] = write_vehicle(g, os.path.join(vdir, f'{cfg}_geometry.yaml'))
        T = _with_coefficients(g, g.coefficients['vertical'] + truth_corrections(g, truth),
                               f'lancelet_{cfg}_truth',
                               f'SYNTHETIC TRUTH of {cfg} (geometry + hidden corrections of '
                               f'{os.path.basename(tpath)}): the report trials only')
        tru[cfg] = T
        write_vehicle(T, os.path.join(vdir, f'{cfg}_truth.yaml'))
    fam = geo[REFERENCE].family
    rho, d = fam.rho, fam.d
    timings = {'compose_s': time.perf_counter() - t0}

    # the reference: A1B1 identified on trials of its own (other seeds than A1B1's)
    t1 = time.perf_counter()
    say(f'reference {REFERENCE}: trials and identification')
    tdir = os.path.join(out_dir, 'trials')
    ref_params = vehicle_from_dict(tru[REFERENCE].doc, f'{REFERENCE} truth')
    ref_logs, _ = _trials(ref_params, REFERENCE, seed + 1000,
                          os.path.join(tdir, f'{REFERENCE}_reference'), REFERENCE_TRIALS)
    ref_res = _identify(geo[REFERENCE].doc, files[REFERENCE], ref_logs,
                        os.path.join(out_dir, 'reference'))
    ref_file = os.path.join(out_dir, 'reference', 'vehicle.yaml')
    timings['reference_s'] = time.perf_counter() - t1

    report, details = {}, {'configs': {}, 'reference': {
        'config': REFERENCE, 'file': ref_file,
        'identified': {n.split('.', 1)[1]: float(v) for n, v in zip(ref_res.names,
                                                                     ref_res.estimate)}}}
    replays = {}
    for k, (cfg, names) in enumerate(CONFIGS.items()):
        t2 = time.perf_counter()
        say(f'{cfg}: prediction, trials, identification')
        pred = compose(names, reference=ref_file, library=library,
                       name=f'lancelet_{cfg}_predicted')
        write_vehicle(pred, os.path.join(vdir, f'{cfg}_predicted.yaml'))
        params = vehicle_from_dict(tru[cfg].doc, f'{cfg} truth')
        logs, _ = _trials(params, cfg, seed + 10 * k, os.path.join(tdir, cfg))
        res = _identify(geo[cfg].doc, files[cfg], logs, os.path.join(out_dir, 'identified',
                                                                     cfg))
        ident_terms = {n.split('.', 1)[1]: float(v) for n, v in zip(res.names, res.estimate)}
        ident = _plane_coefficients(ident_terms, rho, d)
        im, pm, gm = _mean(ident), _mean(pred.coefficients), _mean(geo[cfg].coefficients)
        tm = tru[cfg].coefficients['vertical']
        report[cfg] = {c: {'predicted': getattr(pm, c), 'geometry': getattr(gm, c),
                           'identified': getattr(im, c)} for c in KINDS}
        # figures 5.6-5.9: a held-out zigzag replayed open loop
        _, held = _trials(params, cfg, seed + 10 * k + 500, os.path.join(tdir, cfg),
                          which=(HELD_OUT,))
        id_params = vehicle_from_dict(res.doc, f'{cfg} identified')
        models = {'identified': id_params, 'predicted': vehicle_from_dict(pred.doc, cfg),
                  'geometry': vehicle_from_dict(geo[cfg].doc, cfg)}
        rep = {m: _replay(p, held[0], REPLAY_WINDOW) for m, p in models.items()}
        n = len(rep['identified']['t'])
        replays[cfg] = (held[0].truth, rep)
        details['configs'][cfg] = {
            'sections': names,
            'truth': tm.as_dict(),
            'identified_stderr': _stderr(res, rho, d),
            'identified_planes': {p: c.as_dict() for p, c in ident.items()},
            'predicted_planes': {p: c.as_dict() for p, c in pred.coefficients.items()},
            'offsets': [{'role': o.role, 'section': o.section, 'replaced': o.replaced,
                         **o.offset.as_dict()} for o in pred.offsets],
            'identification': {'converged': res.converged, 'iterations': res.iterations,
                               'warnings': res.fit_warnings,
                               'stderr': {n.split('.', 1)[1]: float(s)
                                          for n, s in zip(res.names, res.stderr)}},
            'replay_nrms': {m: _nrms(held[0].truth, r, n) for m, r in rep.items()},
            'replay_errors': {m: r['error'] for m, r in rep.items() if 'error' in r},
            'seconds': time.perf_counter() - t2,
        }
    timings['total_s'] = time.perf_counter() - t0
    details['timings'] = timings
    details['truth_file'] = tpath
    _write_json(os.path.join(out_dir, 'report.json'), report)
    _write_json(os.path.join(out_dir, 'details.json'), details)
    figs = _plots(out_dir, report, replays) if plot else {}
    _write_markdown(os.path.join(out_dir, 'report.md'), report, details, figs)
    return report


def _write_json(path: str, doc) -> None:
    with open(path, 'w') as f:
        json.dump(doc, f, indent=2)
        f.write('\n')


def relative_errors(report: dict) -> dict:
    """{cfg: {coef: (predicted error, geometry error)}} relative to the identified value."""
    out = {}
    for cfg, coefs in report.items():
        out[cfg] = {c: ((v['predicted'] - v['identified']) / abs(v['identified']),
                        (v['geometry'] - v['identified']) / abs(v['identified']))
                    for c, v in coefs.items()}
    return out


def _plots(out_dir: str, report: dict, replays: dict) -> dict[str, str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figs = {}
    colours = {'identified': 'tab:blue', 'predicted': 'tab:orange', 'geometry': 'tab:gray'}
    units = {'u': 'm/s', 'yaw': 'rad', 'pitch': 'rad', 'r': 'rad/s', 'q': 'rad/s', 'depth': 'm'}
    for cfg, (truth, rep) in replays.items():
        fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
        n = len(rep['identified']['t'])
        t = truth['t'][:n]
        for ax, c in zip(axes.ravel(), CHANNELS):
            y = np.unwrap(truth[c][:n]) if c == 'yaw' else truth[c][:n]
            ax.plot(t, y, 'k', lw=2.0, label='synthetic trial (truth)')
            for m, r in rep.items():
                if c in r:
                    ax.plot(r['t'], r[c], color=colours[m], lw=1.2,
                            ls='--' if m == 'geometry' else '-', label=m)
            ax.set_ylabel(f'{c} ({units[c]})')
            ax.grid(alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel('t (s)')
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f'{cfg}: held-out zigzag commands, open loop')
        fig.subplots_adjust(left=0.08, right=0.98, top=0.93, bottom=0.07, hspace=0.25,
                            wspace=0.25)
        name = f'trajectories_{cfg}.png'
        fig.savefig(os.path.join(out_dir, name), dpi=90)
        plt.close(fig)
        figs[cfg] = name
    err = relative_errors(report)
    fig, axes = plt.subplots(1, len(KINDS), figsize=(14, 3.6))
    x = np.arange(len(err))
    for ax, c in zip(axes, KINDS):
        p = [100 * err[cfg][c][0] for cfg in err]
        g = [100 * err[cfg][c][1] for cfg in err]
        ax.bar(x - 0.2, p, 0.4, color='tab:orange', label='predicted')
        ax.bar(x + 0.2, g, 0.4, color='tab:gray', label='geometry')
        ax.axhspan(-10, 10, color='tab:green', alpha=0.1)
        ax.axhline(0.0, color='k', lw=0.8)
        ax.set_xticks(x)
        ax.set_xticklabels(list(err), fontsize=8)
        ax.set_title(c, fontsize=9)
        ax.set_ylabel('% of identified', fontsize=8)
    axes[0].legend(fontsize=7)
    fig.subplots_adjust(left=0.05, right=0.99, top=0.88, bottom=0.12, wspace=0.45)
    fig.savefig(os.path.join(out_dir, 'errors.png'), dpi=90)
    plt.close(fig)
    figs['errors'] = 'errors.png'
    return figs


def _write_markdown(path: str, report: dict, details: dict, figs: dict) -> None:
    err = relative_errors(report)
    L = ['# Standard reference model method: Lancelet configurations (thesis 5.6)', '',
         (f'Reference: {REFERENCE}, identified from its own synthetic trials '
         f'(`{os.path.relpath(details["reference"]["file"], os.path.dirname(path))}`). '
         'Each configuration: hull coefficients (normal-force axes, about its CB, '
         'A_f = pi d^2/4, d; mean of the vertical and horizontal planes) predicted by the '
         'method, estimated from the sections\' geometry alone, and identified from '
         'synthetic trials of that configuration (zigzag 60 s + surge 20 s). The truth behind '
         'the trials is the geometry with hidden per-section corrections '
         f'(`{os.path.basename(details["truth_file"])}`), which neither the method nor the '
         'identification reads.'), '',
         '## Table 5.8: predicted, geometry, identified', '',
         ('| config | coefficient | predicted | geometry | identified (+- s.e.) | truth | '
          'predicted err | geometry err |'),
         '|---|---|---|---|---|---|---|---|']
    for cfg, coefs in report.items():
        dc = details['configs'][cfg]
        for c, v in coefs.items():
            pe, ge = err[cfg][c]
            flag = '' if abs(pe) <= 0.10 else ' **(> 10%)**'
            L.append(f'| {cfg} | {c} | {v["predicted"]:.4g} | {v["geometry"]:.4g} | '
                     f'{v["identified"]:.4g} +- {dc["identified_stderr"][c]:.2g} | '
                     f'{dc["truth"][c]:.4g} | {100 * pe:+.1f}%{flag} | {100 * ge:+.1f}% |')
    L += ['', '## Tables 5.2 to 5.6 (and 5.9): offsets from the reference sections', '',
          ('Each section\'s geometry coefficients about its joint minus those of the '
          'reference section it replaces.'), '',
          '| config | section | replaces | ' + ' | '.join(KINDS) + ' |',
          ('|---|---|---|' + '---|' * len(KINDS))]
    for cfg, dc in details['configs'].items():
        for o in dc['offsets']:
            if o['section'] == o['replaced']:
                continue
            L.append(f'| {cfg} | {o["section"]} | {o["replaced"]} | '
                     + ' | '.join(f'{o[c]:+.4g}' for c in KINDS) + ' |')
    L += ['', '![errors](errors.png)' if 'errors' in figs else '', '',
          '## Figures 5.6 to 5.9: held-out commands, open loop', '',
          (f'The commands of a held-out zigzag of each configuration, replayed for '
          f'{REPLAY_WINDOW:g} s from its first true state through the identified, predicted '
          'and geometry vehicles (a finless Lancelet diverges in open loop, so the curves part '
          'after some seconds). NRMS over that window:'), '',
          '| config | model | ' + ' | '.join(CHANNELS) + ' |',
          ('|---|---|' + '---|' * len(CHANNELS))]
    for cfg, dc in details['configs'].items():
        for m, v in dc['replay_nrms'].items():
            L.append(f'| {cfg} | {m} | ' + ' | '.join('-' if v[c] is None else f'{v[c]:.3f}'
                                                       for c in CHANNELS) + ' |')
    for cfg, name in figs.items():
        if cfg != 'errors':
            L += ['', f'### {cfg}', '', f'![{cfg}]({name})']
    misses = [(cfg, c) for cfg in err for c in err[cfg] if abs(err[cfg][c][0]) > 0.10]
    L += ['', '## Where the prediction misses', '']
    if not misses:
        L.append('Every predicted coefficient is within 10% of the identified one.')
    else:
        L.append('Beyond 10% of the identified value: '
                 + ', '.join(f'{cfg} {c} ({100 * err[cfg][c][0]:+.1f}%)' for cfg, c in misses)
                 + '. The method carries over what the reference\'s identification found '
                 'beyond the geometry; a section whose own correction differs from that of the '
                 'section it replaces (tail B2 separates more than B1) is off by the '
                 'difference, which no geometry offset sees (docs/modular.md).')
    L += ['', f'Run time {details["timings"]["total_s"]:.1f} s.', '']
    with open(path, 'w') as f:
        f.write('\n'.join(L))
