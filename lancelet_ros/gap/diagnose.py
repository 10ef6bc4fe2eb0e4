"""The sim-to-real gap of one trial (or one group of trials): where, which effect, how far.

    entry = diagnose_path(['trial.csv'], 'lancelet_4jet', DiagnoseOptions())

Each trial is cut into blocks of `block` s; every `held_every`-th block is held out, so both
parts see every phase of the manoeuvre, and nothing is fitted on a held-out block but the
initial states of its replay segments (HELD_SEGMENT s; state estimation done the same way
for every candidate and for the nominal model, and each side of a comparison gets the
better of the two state fits).

1. Replay: the nominal model on the logged commands (lancelet_ros.ident: the batch kernel,
   segments of `segment_length` s whose initial states are fitted, so a closed-loop or
   unstable trial cannot make the replay diverge, while an effect of realistic size still
   builds up within a segment). A channel's NRMS is RMS(residual) / scale, the scale being
   the RMS of its measured deviation from the start in quadrature with its noise, floored at
   SCALE_FLOOR; only channels that move beyond their noise and floor take part. The overall
   gap weights each channel by its share of the nominal model's squared NRMS: the channels
   where the gap is.
2. Where: channels, time segments (input regimes) and degrees of freedom by their share of
   the normalised residual (gap.where); the degrees of freedom from the force and moment the
   nominal model misses at the measured motion, M (nu_dot_measured - nu_dot_model).
3. Which: every plant effect of the library identified on the training part (ident.identify
   with the effect's vehicle-file parameters, `effect_paths`) and scored on the held-out part;
   every sensor effect by the consistency of channels that measure the same thing
   (gap.consistency: depth against the static pressure, attitude against the accelerometer's
   tilt and the integrated gyro), which a plant effect cannot break. A candidate's score is an
   information criterion on the held-out part, n ln(gap_after^2 / gap_before^2) + k ln(n),
   n the held-out segments times the channels. The best two plant effects are also fitted
   together when neither closes most of the gap alone.
4. How far: the held-out gap before and after, overall and per channel. Verdict: a visible
   sensor inconsistency first; else the best plant candidate whose score is below
   -`significance` and which closes at least `min_shrink` of the gap; else `none` (no
   candidate is significant, or the gap is within what the reference trials show,
   `none_gap`) or `unexplained` (a significant candidate exists but closes too little).
"""
from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.gap import consistency, where
from lancelet_ros.gap.effects import KINDS, Effect, apply_to_channels, describe_effect
from lancelet_ros.ident.observe import STATE_KEYS, WRAPPED, wrap
from lancelet_ros.ident.output_error import IdentificationError, fit_states, identify
from lancelet_ros.ident.replay import Replay, Trial, prepare_trial, simulate_rows
from lancelet_ros.model.params import VehicleParams, vehicle_from_dict

# every initial state of a segment is fitted (ident's default): a segment's start then
# carries no sensor error, and what is left over the segment is the dynamics
FREE_STATES = STATE_KEYS
STATE_ITERATIONS = 30           # Gauss-Newton iterations of the held-out initial states
# s: the held-out blocks are replayed in shorter segments than the fit uses: their initial
# states are all that is fitted there, and a short segment's state fit converges to the same
# optimum for every candidate (over 4 s an unstable dive made it land in different ones)
HELD_SEGMENT = 2.0
# the smallest scale a channel's residual is divided by: what a user would call a visible
# difference (1 degree, 2 cm, 0.5 deg/s, ...), so a channel that hardly moves in the trial is
# not ranked by the model's small wiggles in it
SCALE_FLOOR = {'depth': 0.02, 'roll': 0.0175, 'pitch': 0.0175, 'yaw': 0.0175, 'p': 0.0087,
               'q': 0.0087, 'r': 0.0087, 'u': 0.02, 'ax': 0.05, 'ay': 0.05, 'az': 0.05}
UNITS = {'depth': 'm', 'roll': 'rad', 'pitch': 'rad', 'yaw': 'rad', 'p': 'rad/s',
         'q': 'rad/s', 'r': 'rad/s', 'u': 'm/s', 'ax': 'm/s^2', 'ay': 'm/s^2', 'az': 'm/s^2'}


@dataclass
class DiagnoseOptions:
    """How a trial is diagnosed (picklable: it travels to pool and Dask workers)."""
    column_map: str | None = None
    group: bool = False
    calibration: dict | None = None      # a vehicle document replacing the file's (--reference)
    none_gap: float | None = None        # held-out gap the reference trials reach (none below)
    # s: trials are cut into blocks of this length, each replayed as one segment with fitted
    # initial states (an open-loop replay of a closed-loop trial drifts off: the finless hull
    # is unstable in pitch and yaw at speed); shorter segments absorb more of an effect into
    # their starts, longer ones let an unstable replay wander
    block: float = 4.0
    held_every: int = 3                  # every third block is held out (the 2nd, 5th, ...)
    segment_length: float | None = None  # s, replay segment; None: the block
    min_shrink: float = 0.15             # a verdict closes at least this of the held-out gap
    significance: float = 10.0           # a candidate's score must be below -significance
    pairs: int = 2                       # best single candidates combined in pairs
    max_iterations: int = 10
    pressure_relation: consistency.PressureRelation | None = None   # from the references
    # {'sensor_bias:depth': size, ...}: a sensor fault must be larger (from the references)
    sensor_limits: dict = field(default_factory=dict)
    # {'buoyancy_offset': {'force': [lo, hi]}, 'thrust_loss:jet2': {...}}: the range normal
    # trials give each plant effect (from the references); a fault is fitted outside it
    effect_ranges: dict = field(default_factory=dict)
    channels: tuple[str, ...] | None = None   # channels to use (default: all fitted ones)
    extra: dict = field(default_factory=dict)


class DiagnosisError(InputError):
    """A trial that cannot be diagnosed with this vehicle (names the trial and why)."""


# ---- the replay ------------------------------------------------------------------------------

class _Replay(Replay):
    """ident's replay, which also hands out the replayed states (for the DOF residual)."""

    def states(self, params: VehicleParams, free: np.ndarray) -> np.ndarray:
        """(n_seg, steps + 1, n_state) replayed states of one parameter set."""
        X0 = self.x0(params, free)
        X = simulate_rows([params], np.zeros(self.n_seg, dtype=int), X0, self.U_sim,
                          self.dt / self.substeps)
        return X[:, ::self.substeps] if self.substeps > 1 else X


# ---- DOF residual --------------------------------------------------------------------------

def _dof_residual(rp: _Replay, nominal: VehicleParams, S: np.ndarray) -> np.ndarray:
    """(N, 6) generalised force the nominal model misses at the measured motion, over all
    segments: M (nu_dot_measured - nu_dot_model(x_hybrid, u)), x_hybrid the replayed state
    with the measured depth, attitude and rates in (and the pitot speed where measured)."""
    from lancelet_ros.model import quaternion as Q
    from lancelet_ros.model.vehicle import Vehicle
    vehicle = Vehicle(nominal)
    X = rp.states(nominal, S)
    rows = []
    g = nominal.fluid.gravity
    for gidx, seg in enumerate(rp.segs):
        tr = rp.trials[seg.trial]
        k = np.arange(seg.k0, seg.fit_end)
        Xs = X[gidx, k - seg.k0].copy()
        y = tr.y
        if all(c in y for c in ('roll', 'pitch', 'yaw')):
            Xs[:, 3:7] = Q.from_euler(y['roll'][k], y['pitch'][k], y['yaw'][k])
        for j, c in enumerate(('p', 'q', 'r')):
            if c in y:
                Xs[:, 10 + j] = y[c][k]
        if 'u' in y:
            Xs[:, 7] = y['u'][k]
        U = tr.U[k]
        nd_model = np.array([vehicle.accelerations(x, u)[0] for x, u in zip(Xs, U)])
        nd_meas = np.full_like(nd_model, np.nan)
        dt = tr.dt
        for j, c in enumerate(('p', 'q', 'r')):
            if c in y and len(k) > 5:
                nd_meas[:, 3 + j] = _smooth_derivative(y[c][k], dt)
        if all(c in y for c in ('ax', 'ay', 'az')):
            f = np.column_stack([y['ax'][k], y['ay'][k], y['az'][k]])
            up = Q.rotate_inverse(Xs[:, 3:7], np.array([0.0, 0.0, 1.0]))
            # f = v_dot + omega x v - R^T (0, 0, -g)  =>  v_dot = f - g up - omega x v
            nd_meas[:, :3] = f - g * up - np.cross(Xs[:, 10:13], Xs[:, 7:10])
        rows.append((nd_meas - nd_model) @ vehicle.M.T)
    return np.concatenate(rows) if rows else np.zeros((0, 6))


def _smooth_derivative(y: np.ndarray, dt: float, half: int = 3) -> np.ndarray:
    """Derivative by a local linear fit over 2 half + 1 samples (Savitzky-Golay, order 1)."""
    from scipy.signal import savgol_filter
    n = len(y)
    window = min(2 * half + 1, n - (1 - n % 2))
    if window < 3:
        return np.gradient(y, dt)
    return savgol_filter(y, window, 1, deriv=1, delta=dt, mode='interp')




# ---- splitting, scales and the gap ---------------------------------------------------------

def _blocks(tr: Trial, block: float, every: int) -> tuple[list[Trial], list[Trial], list]:
    """(training pieces, held-out pieces, held-out intervals [t0, t1]) of a trial cut into
    blocks of `block` s, every `every`-th block (the 2nd, the 2nd + every, ...) held out, so
    both parts see every phase of the manoeuvre (a time split would hold out only its end,
    where a manoeuvre often idles)."""
    n = len(tr.t)
    m = max(10, round(block / tr.dt))
    bounds = list(range(0, n, m))
    if n - bounds[-1] < m // 2 and len(bounds) > 1:
        bounds.pop()
    bounds.append(n)
    pieces = list(itertools.pairwise(bounds))
    if len(pieces) < 2:
        raise DiagnosisError(f'{tr.name}: {n} samples ({tr.t[-1]:.2f} s) are too few to '
                             f'hold a {block:g} s block out')

    def part(k0: int, k1: int, name: str) -> Trial:
        return Trial(name=f'{tr.name} ({name} {tr.t[k0]:.1f}-{tr.t[k1 - 1]:.1f} s)',
                     t=tr.t[k0:k1] - tr.t[k0], dt=tr.dt, U=tr.U[k0:k1],
                     y={c: v[k0:k1] for c, v in tr.y.items()})
    train, held, intervals = [], [], []
    for i, (k0, k1) in enumerate(pieces):
        if i % every == 1:
            held.append(part(k0, k1, 'held out'))
            intervals.append([float(tr.t[k0]), float(tr.t[k1 - 1])])
        else:
            train.append(part(k0, k1, 'training'))
    return train, held, intervals


def _scales(trials: Sequence[Trial], keep: Sequence[str] | None) -> tuple[dict, list[str]]:
    """Each channel's scale (gap.where.channel_scale, floored at SCALE_FLOOR) and the channels
    that move more than their noise and floor (the informative ones, which the gap is over)."""
    scale, informative = {}, []
    channels = [c for c in trials[0].y if all(c in tr.y for tr in trials)]
    for c in channels:
        yc = np.concatenate([np.unwrap(tr.y[c]) if c in WRAPPED else tr.y[c] for tr in trials])
        noise = where.noise_level(yc)
        raw = where.channel_scale(yc, noise)
        dev = math.sqrt(max(raw * raw - noise * noise, 0.0))
        scale[c] = max(raw, SCALE_FLOOR.get(c, 0.0))
        if (keep is None or c in keep) and dev > max(2.0 * noise, SCALE_FLOOR.get(c, 0.0)):
            informative.append(c)
    return scale, informative


def _gap(traces: list[dict], which: int, scale: dict, channels: Sequence[str],
         weights: dict | None = None) -> tuple:
    """(overall gap, {channel: NRMS}) of traces [{channel: (t, measured, nominal, model)}]
    (which = 2: the nominal model, 3: the fitted one); NRMS = RMS / scale. The overall gap
    weights each channel by `weights` (default: its own share of the squared NRMS, so the
    channels where the gap is count, not those that stay within their noise either way);
    pass the nominal model's weights to compare a candidate with it."""
    per = {}
    for c in channels:
        errs = []
        for tr in traces:
            if c in tr:
                e = tr[c][1] - tr[c][which]
                errs.append(wrap(e) if c in WRAPPED else e)
        if errs:
            e = np.concatenate(errs)
            per[c] = math.sqrt(float(np.mean(e * e))) / scale[c]
    if not per:
        return 0.0, per
    w = weights if weights is not None else gap_weights(per)
    return math.sqrt(sum(w.get(c, 0.0) * v * v for c, v in per.items())), per


def gap_weights(per: dict[str, float]) -> dict[str, float]:
    """Each channel's share of the summed squared NRMS."""
    total = sum(v * v for v in per.values())
    n = len(per)
    return {c: (v * v / total if total > 0 else 1.0 / n) for c, v in per.items()}


def _score(n_eff: float, gap_after: float, gap_before: float, k: int) -> float:
    """Information criterion of a candidate on the held-out part (0 for the nominal model)."""
    if gap_before <= 0:
        return 0.0
    return n_eff * math.log(max(gap_after, 1e-12) ** 2 / gap_before ** 2) + k * math.log(n_eff)


# ---- plant candidates: the effect library through identification ----------------------------

def effect_paths(effect: Effect, params: VehicleParams) -> list[str]:
    """The vehicle-file parameters (dotted paths) a plant effect changes."""
    e = effect.effect
    if e == 'buoyancy_offset':
        return ['mass.buoyancy_offset']
    if e == 'cg_offset':
        return ['mass.r_G.0', 'mass.r_G.1', 'mass.r_G.2']
    if e == 'thrust_loss':
        return [f'thrusters.units.{effect.target}.gain']
    if e == 'thruster_lag':
        return ['thrusters.defaults.time_constant']
    if e == 'thruster_deadband':
        return ['thrusters.defaults.deadband']
    if e == 'current':
        return ['environment.current.0', 'environment.current.1']
    if e == 'drag_scale':
        return ['hydrodynamics.scales.drag']
    if e == 'added_mass_scale':
        return ['hydrodynamics.scales.added_mass']
    raise ValueError(f'{e}: not a plant effect')


def effect_from_estimates(effect: Effect, nominal: np.ndarray,
                          estimate: np.ndarray) -> Effect | None:
    """The effect, in the library's words, that moves the parameters from nominal to
    estimate (the inverse of effect_paths); None when that is outside the effect's range
    (a thrust 'loss' that is a gain: the candidate does not apply)."""
    e, d = effect.effect, estimate - nominal
    if e == 'buoyancy_offset':
        vals = {'force': d[0]}
    elif e == 'cg_offset':
        vals = {'x': d[0], 'y': d[1], 'z': d[2]}
    elif e == 'thrust_loss':
        vals = {'fraction': 1.0 - estimate[0] / nominal[0] if nominal[0] else 0.0}
    elif e == 'thruster_lag':
        vals = {'time_constant': estimate[0]}
    elif e == 'thruster_deadband':
        vals = {'deadband': estimate[0]}
    elif e == 'current':
        vals = {'x': d[0], 'y': d[1], 'z': 0.0}
    else:
        vals = {'factor': estimate[0] / nominal[0] if nominal[0] else 1.0}
    kind = effect.kind
    if any(not kind.lo <= float(v) <= kind.hi for v in vals.values()):
        return None
    return Effect(e, effect.target, {f: float(v) for f, v in vals.items()})


def plant_candidates(params: VehicleParams) -> list[Effect]:
    """Every plant effect of the library for this vehicle (values are placeholders)."""
    out = []
    for name, kind in KINDS.items():
        if kind.sensor:
            continue
        targets = [t.name for t in params.thrusters] if kind.target == 'actuator' else [None]
        for target in targets:
            out.append(Effect(name, target, {f: (1.0 if f == 'factor' else 0.0)
                                             for f in kind.fields}))
    return out


def _fit_plant(doc: dict, source: str, train, held, effects: list[Effect], nominal_params,
               ctx: dict, opt: DiagnoseOptions) -> dict | None:
    """One plant candidate (one effect, or a pair) identified on the training parts and
    scored on the held-out parts; None when the trials do not identify it."""
    paths = [p for e in effects for p in effect_paths(e, nominal_params)]
    try:
        res = identify(doc, train, paths, source=source,
                       segment_length=ctx['segment'], channels=ctx['channels'],
                       max_iterations=opt.max_iterations)
    except (IdentificationError, ValueError) as err:
        ctx['skipped'].append(f'{" + ".join(str(e) for e in effects)}: {err}')
        return None
    fitted, k = [], 0
    for e in effects:
        n = len(effect_paths(e, nominal_params))
        f = effect_from_estimates(e, res.nominal[k:k + n], res.estimate[k:k + n])
        if f is None:
            ctx['skipped'].append(f'{e.effect}{":" + e.target if e.target else ""}: fitted '
                                  f'outside its range (estimates {res.estimate[k:k + n]} '
                                  f'against nominal {res.nominal[k:k + n]})')
            return None
        fitted.append(f)
        k += n
    # the held-out initial states fitted at the candidate's parameters as they were at the
    # nominal ones, so the state fit's own quality cancels out of before and after
    # symmetric: before and after each get the better of the two state fits (the nominal
    # model's and the candidate's), so a state fit that converged better on one side
    # cannot pass for the effect
    vrep = ctx['held_replay']
    e_c, S_c = fit_states(res.doc, source, [], np.zeros(0), vrep, S0=ctx['held_S'],
                          max_iterations=STATE_ITERATIONS)[:2]
    e_nc = _held_residual(vrep, nominal_params, S_c)
    e_cn = _held_residual(vrep, res.vehicle, ctx['held_S'])
    w = ctx['weights']
    gap_before = min(ctx['gap_before'],
                     _gap(_traces_of(vrep, e_nc), 2, ctx['scale'], ctx['channels'], w)[0])
    gap_after, per = math.inf, {}
    for e in (e_c, e_cn):
        g, p = _gap(_traces_of(vrep, e), 2, ctx['scale'], ctx['channels'], w)
        if g < gap_after:
            gap_after, per = g, p
    return {'effects': fitted, 'gap_before': gap_before, 'gap_after': gap_after,
            'shrink': 1.0 - gap_after / gap_before if gap_before > 0 else 0.0,
            'score': _score(ctx['n_eff'], gap_after, gap_before, len(paths)),
            'k': len(paths), 'check': 'replay', 'per_channel_after': per,
            'doc': res.doc}


# ---- the diagnosis ---------------------------------------------------------------------------

def diagnose(logs: Sequence, doc: dict, options: DiagnoseOptions | None = None,
             source: str = '<dict>', names: Sequence[str] | None = None) -> dict:
    """The JSON entry (gap_plan / issue 9 shape) of one trial, or of one group of trials."""
    opt = options or DiagnoseOptions()
    t0 = time.perf_counter()
    doc = opt.calibration or doc
    nominal = vehicle_from_dict(doc, source)
    full = [prepare_trial(log, list(nominal.actuators)) for log in logs]
    parts = [_blocks(tr, opt.block, opt.held_every) for tr in full]
    train = [p for trial in parts for p in trial[0]]
    held = [p for trial in parts for p in trial[1]]
    scale, channels = _scales(full, opt.channels)
    if not channels:
        raise DiagnosisError(f'{full[0].name}: no channel moves more than its noise: nothing '
                             'to diagnose')
    segment = opt.segment_length or opt.block

    # 1. replay: the nominal model on the held-out parts (initial states fitted, no parameter)
    vrep = Replay(held, HELD_SEGMENT, FREE_STATES, fit_channels=channels)
    # the held-out initial states, from the measured guess to convergence; every candidate's
    # are fitted the same way, so before and after differ by the parameters alone
    e_held, S_held, _, _ = fit_states(doc, source, [], np.zeros(0), vrep,
                                      max_iterations=STATE_ITERATIONS)
    held_traces = _traces_of(vrep, e_held)
    gap_before, per_before = _gap(held_traces, 2, scale, channels)
    weights = gap_weights(per_before)
    n_eff = max(2.0, sum(1 for s in vrep.segs) * len(channels))
    ctx = {'segment': segment, 'channels': channels, 'scale': scale, 'weights': weights,
           'gap_before': gap_before, 'n_eff': n_eff, 'skipped': [], 'held_replay': vrep,
           'held_S': S_held}

    # 2. where: on the whole trial
    frep = _Replay(full, segment, FREE_STATES, fit_channels=channels)
    e_full, S_full, _, _ = fit_states(doc, source, [], np.zeros(0), frep)
    where_doc = _where(frep, e_full, S_full, nominal, scale, channels, full)

    # 3. which: the plant effects by identification, the sensor effects by consistency
    results = []
    for effect in plant_candidates(nominal):
        r = _fit_plant(doc, source, train, held, [effect], nominal, ctx, opt)
        if r is not None:
            results.append(r)
    results.sort(key=lambda r: r['score'])
    plant_ranked = list(results)
    if len(plant_ranked) >= 2 and plant_ranked[0]['shrink'] < 0.8 and opt.pairs > 1:
        a, b = plant_ranked[0]['effects'][0], plant_ranked[1]['effects'][0]
        if a.effect != b.effect:
            r = _fit_plant(doc, source, train, held, [a, b], nominal, ctx, opt)
            if r is not None:
                results.append(r)
    sensors = []
    for log, tr, (_, _, intervals) in zip(logs, full, parts):
        t = tr.t
        held_mask = np.zeros(len(t), dtype=bool)
        for t0, t1 in intervals:
            held_mask |= (t >= t0) & (t <= t1)
        sensors += consistency.sensor_candidates(
            _aligned(log, tr), nominal, t, ~held_mask, held_mask, scale,
            opt.pressure_relation, SCALE_FLOOR, opt.sensor_limits)
    results += sensors
    results.sort(key=lambda r: r['score'])
    verdict = _verdict(results, gap_before, opt)

    entry = {
        'trial': [log.source for log in logs] if opt.group else logs[0].source,
        'where': where_doc,
        'candidates': [_public(r) for r in results],
        'verdict': verdict,
        'gap_per_channel': per_before,
        'skipped': ctx['skipped'],
        'series': _series(frep, e_full, results, verdict, source, channels, parts[0][2]),
        'timing': {'seconds': time.perf_counter() - t0},
    }
    if names is not None:
        entry['trial'] = list(names) if opt.group else names[0]
    return entry


def _held_residual(rep: Replay, params: VehicleParams, S: np.ndarray) -> np.ndarray:
    """Measured minus replayed at fixed initial states (angles wrapped)."""
    e = rep.y - rep.predict([params], [S])[0]
    e[rep.wrapped] = wrap(e[rep.wrapped])
    return e


def _traces_of(rep: Replay, e: np.ndarray) -> list[dict]:
    m, n = rep.split(rep.y), rep.split(rep.y - e)
    return [{c: (m[i][c][0], m[i][c][1], n[i][c][1], n[i][c][1]) for c in m[i]}
            for i in range(len(rep.trials))]


def _aligned(log, tr: Trial) -> dict:
    """The log's columns on the prepared trial's grid (same rows unless it was resampled)."""
    t = np.asarray(log.t, float)
    t = t - t[0]
    out = {}
    for c in log.names:
        v = np.asarray(log[c], float)
        out[c] = v if len(v) == len(tr.t) else np.interp(tr.t, t, v)
    out['t'] = tr.t
    return out


def _where(rep: _Replay, e: np.ndarray, S: np.ndarray, nominal: VehicleParams, scale: dict,
           channels: Sequence[str], full: Sequence[Trial]) -> dict:
    split = rep.split(e)
    resid = {c: np.concatenate([sp[c][1] for sp in split if c in sp]) for c in channels}
    timed = {c: (np.concatenate([sp[c][0] for sp in split if c in sp]), resid[c])
             for c in channels}
    segs = where.regimes(full[0].t, full[0].U)
    try:
        dof = where.dof_shares(_dof_residual(rep, nominal, S))
    except ValueError:
        dof = []
    return {'channels': where.channel_shares(resid, scale),
            'segments': where.segment_shares(timed, scale, segs), 'dof': dof}


def _public(r: dict) -> dict:
    e = r['effects'][0]
    out = {'effect': e.effect, 'target': e.target, 'params': dict(e.params),
           'gap_before': r['gap_before'], 'gap_after': r['gap_after'], 'shrink': r['shrink'],
           'score': r['score'], 'check': r['check'],
           'describe': ' and '.join(describe_effect(x) for x in r['effects'])}
    if len(r['effects']) > 1:
        o = r['effects'][1]
        out['also'] = {'effect': o.effect, 'target': o.target, 'params': dict(o.params)}
    return out


def _verdict(results: list[dict], gap_before: float, opt: DiagnoseOptions) -> dict:
    """The verdict: a visible sensor inconsistency first (a plant effect cannot make channels
    disagree); else the best plant candidate that is significant (score below
    -significance), closes at least `min_shrink` of the gap and, with reference trials, is
    fitted outside the range they give it; else `unexplained` when the best candidate is
    significant (there is structure) but does not qualify, and the gap is beyond the
    reference trials' `none_gap` where they set one; else `none`."""
    def ok(r):
        return r['score'] < -opt.significance and r['shrink'] >= opt.min_shrink

    sensor = [r for r in results if r['check'] == 'consistency' and ok(r)
              and r['shrink'] >= 0.5 and r.get('visible', False)]
    plant = [r for r in results if r['check'] == 'replay']
    qualified = [r for r in plant if ok(r) and (not opt.effect_ranges
                                                or _abnormal(r, opt.effect_ranges))]
    scores = np.array([r['score'] for r in plant] + [0.0])
    weights = np.exp(-0.5 * (scores - scores.min()))
    weights /= weights.sum()
    keys = ('effect', 'target', 'params', 'gap_before', 'gap_after', 'shrink')
    if sensor:
        pub = _public(sensor[0])
        return {k: pub[k] for k in keys} | {
            'confidence': 1.0 - math.exp(min(0.0, sensor[0]['score']) / 2.0),
            'check': 'consistency'}
    if qualified:
        pub = _public(qualified[0])
        v = {k: pub[k] for k in keys}
        v['confidence'] = float(weights[plant.index(qualified[0])])
        v['check'] = 'replay'
        if 'also' in pub:
            v['also'] = pub['also']
        return v
    best = plant[0] if plant else None
    # something systematic the library does not name: a candidate finds structure (its
    # score is significant) but none qualifies, and the gap is beyond the references'
    unexplained = best is not None and best['score'] < -opt.significance
    if opt.none_gap is not None:
        unexplained = unexplained and gap_before > opt.none_gap
    if not unexplained:
        return {'effect': 'none', 'target': None, 'params': {}, 'gap_before': gap_before,
                'gap_after': gap_before, 'shrink': 0.0, 'confidence': float(weights[-1]),
                'none_gap': opt.none_gap}
    out = {'effect': 'unexplained', 'target': None, 'params': {}, 'gap_before': gap_before,
           'gap_after': best['gap_after'] if best else gap_before,
           'shrink': best['shrink'] if best else 0.0,
           'confidence': 1.0 - float(weights[0]) if best else 1.0, 'none_gap': opt.none_gap}
    if best is not None:
        out['best_candidate'] = _public(best)['describe']
    return out


def _abnormal(r: dict, ranges: dict) -> bool:
    """Whether a plant candidate's fitted numbers leave the range normal trials give it
    (a candidate with no reference range counts as abnormal)."""
    for e in r['effects']:
        key = f'{e.effect}:{e.target}' if e.target else e.effect
        rng = ranges.get(key)
        if rng is None:
            return True
        if any(not lo <= e.params[f] <= hi for f, (lo, hi) in rng.items() if f in e.params):
            return True
    return False


def _series(rep: Replay, e_nom: np.ndarray, results: list[dict], verdict: dict, source: str,
            channels: Sequence[str], held: list) -> dict:
    """Measured, nominal and corrected channels of the first trial, and its held-out
    intervals, for the report's plots."""
    measured = rep.split(rep.y)[0]
    nominal = rep.split(rep.y - e_nom)[0]
    corrected = nominal
    if verdict['effect'] not in ('none', 'unexplained') and results:
        best = results[0]
        if best['check'] == 'replay' and best.get('doc') is not None:
            e_c = fit_states(best['doc'], source, [], np.zeros(0), rep)[0]
            corrected = rep.split(rep.y - e_c)[0]
        else:
            cols = {c: v[1] for c, v in nominal.items()}
            t = next(iter(nominal.values()))[0]
            moved = apply_to_channels(t, cols, best['effects'])
            corrected = {c: (nominal[c][0], moved[c]) for c in nominal}
    t = next(iter(measured.values()))[0]
    out = {'t': t.tolist(), 'split': held[0][0] if held else float(t[-1]), 'held': held,
           'channels': {}}
    for c in channels:
        if c in measured and len(measured[c][0]) == len(t):
            out['channels'][c] = {'measured': measured[c][1].tolist(),
                                  'nominal': nominal[c][1].tolist(),
                                  'corrected': corrected[c][1].tolist(),
                                  'unit': UNITS.get(c, '')}
    return out


def diagnose_path(paths: Sequence[str], vehicle: str,
                  options: DiagnoseOptions | None = None) -> dict:
    """Read the trial file(s) and diagnose them (one trial, or one group with options.group);
    raises the reader's errors (TrialFileError...) for a bad file."""
    from lancelet_ros.paths import read_yaml, vehicle_path
    from lancelet_ros.trials.reader import read_trial
    opt = options or DiagnoseOptions()
    vpath = vehicle_path(vehicle)
    doc = read_yaml(vpath, 'vehicle file')
    logs = [read_trial(p, opt.column_map) for p in paths]
    logs = [log.without_outliers() if log.outliers else log for log in logs]
    try:
        return diagnose(logs, doc, opt, source=vpath, names=list(paths))
    except ValueError as e:
        raise DiagnosisError(f'{", ".join(paths)}: {e}') from e
