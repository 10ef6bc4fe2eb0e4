"""The sim-to-real gap of one trial (or one group of trials): where, which effect, how far.

    entry = diagnose_path(['trial.csv'], 'lancelet_4jet', DiagnoseOptions())

Each trial is cut into blocks of `block` s; every `held_every`-th block is held out, so both
parts see every phase of the manoeuvre, and nothing is fitted on a held-out block but the
initial states of its replay segments (done the same way for every candidate and for the
nominal model; each side of a comparison gets the better of the two state fits).

1. Replay: the nominal model on the logged commands, in segments whose initial states are
   fitted (lancelet_ros.ident's batch replay: a closed-loop or unstable trial cannot make the
   replay diverge, while an effect of realistic size still builds up within a segment; on
   the training part a vehicle that diverges at speed gets segments shorter than the
   block, replay_segment), with the trial's gyro biases fitted on the training part
   (gap.screen.NUISANCE). A channel's gap is the RMS of its model error (the residual with
   the channel's white noise taken out in quadrature: a perfect model scores 0) over its
   scale, the RMS of its measured deviation from the start in quadrature with its noise,
   floored at SCALE_FLOOR; only channels that move beyond their noise and floor take part.
   The overall gap weights each channel by its share of the nominal model's squared gap:
   the channels where the gap is.
2. Where: channels, time segments (input regimes) and degrees of freedom by their share of
   the normalised residual (gap.where); the degrees of freedom from the force and moment the
   nominal model misses at the measured motion, M (nu_dot_measured - nu_dot_model).
3. Which: every plant effect of the library fitted on the training part from one
   linearisation (gap.screen: chord iterations for all, the step-3 identification for the
   best few) and scored on the held-out part; every sensor effect by the consistency of
   channels that measure the same thing (gap.consistency: depth against the static pressure,
   attitude against the accelerometer's tilt and the integrated gyro), which a plant effect
   cannot break. A candidate's score is an information criterion on the held-out part,
   n ln(raw_after^2 / raw_before^2) + k ln(n), from the raw gaps (noise kept), n the
   held-out residual's effective samples (AR(1): white noise counts every sample).
   The best two plant effects are also fitted together when neither closes most of the gap;
   the pair names first the one that closes more of the held-out gap within it (each alone
   at the pair's values).
4. How far: the held-out gap before and after, overall and per channel. Verdict: a visible
   sensor inconsistency first; else the best plant candidate whose score is below
   -`significance` and which closes at least `min_shrink` of the gap, or half of a gap
   beyond twice the references' (a pair only if it beats each of its effects alone by the
   significance); else `none` (no candidate is significant, or the gap is within what the
   reference trials show, `none_gap`) or
   `unexplained` (a significant candidate exists but closes too little).
"""
from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.gap import consistency, screen, where
from lancelet_ros.gap.effects import KINDS, Effect, apply_to_channels, describe_effect
from lancelet_ros.ident.observe import WRAPPED, wrap
from lancelet_ros.ident.parameters import ParameterError, set_values
from lancelet_ros.ident.replay import Replay, Trial, intervals_replayed, prepare_trial
from lancelet_ros.ident.savgol import savgol_filter
from lancelet_ros.model.params import VehicleFileError, VehicleParams, vehicle_from_dict
from lancelet_ros.model.stability import divergence_rate
from lancelet_ros.model.vehicle import SimulationError

# the smallest scale a channel's residual is divided by: what a user would call a visible
# difference (1 degree, 2 cm, 0.5 deg/s, ...), so a channel that hardly moves in the trial is
# not ranked by the model's small wiggles in it
SCALE_FLOOR = {'depth': 0.02, 'roll': 0.0175, 'pitch': 0.0175, 'yaw': 0.0175, 'p': 0.0087,
               'q': 0.0087, 'r': 0.0087, 'u': 0.02, 'ax': 0.05, 'ay': 0.05, 'az': 0.05}
# of the channels' scales: a candidate must close at least this much of the held-out gap
# (gap_before - gap_after) to be a verdict; below it no plot of the channels shows what it
# changes, however significant the likelihood calls it (a clean trial that the replay
# matches to a thousandth of its scale still has a parameter that trims its residual)
VISIBLE_CLOSURE = 0.005
# times the references' none_gap: a held-out gap this far beyond what normal trials reach is
# `unexplained` when no candidate of the library qualifies, even if none is significant (a
# cause outside the library need not look like any of its effects at all)
OUTSIDE_GAP = 2.0
# of such a gap: what a plant candidate closes to name it without the score's significance
# (a CG 11.5 mm aft in a turn in place: 0.75 of a gap 9 times the references', score -3.7
# from 2.9 effective samples; effects outside the library close at most a quarter of theirs)
EVIDENT_SHRINK = 0.5
# of a channel's scale: a disagreement smaller than this is no sensor fault whatever the
# references show (a simulated depth and its pressure agree to rounding)
DISAGREEMENT_FLOOR = 0.1
# of a channel's scale: what a sensor effect may leave of the disagreement it explains,
# whatever the references show (a latency fitted on its 0.02 s grid leaves about 0.005; a
# bias fitted to a drifting depth leaves the drift, several times this)
LEFT_FLOOR = 0.01
# the replay segments' bound for a vehicle that diverges at speed (replay_segment): a state
# error may grow at most this much over one segment of straight motion at this speed (m/s,
# a small AUV's cruise; the finless Lancelet diverges at 2.4 /s there: 4 s blocks in 2 s)
DIVERGENCE_GROWTH = 150.0
REFERENCE_SPEED = 1.0
# the channels whose disagreement rules plant verdicts out: depth against the static
# pressure measures one quantity twice; an angle against its integrated rate drifts with
# the gyro's bias, against the accelerometer's tilt with every acceleration
DISAGREEING = ('depth',)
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
    # s, the training replay's segment; None: the block, shortened for a vehicle that
    # diverges at speed (replay_segment)
    segment_length: float | None = None
    # s, the held-out replay segment: its initial states are all that is fitted there; a
    # short one absorbs an effect into its starts, so it is the block, its state fit
    # started from that over `held_start` s (from the measured guess over 4 s the unstable
    # hull's state fit can land in a local optimum)
    held_segment: float = 4.0
    held_start: float = 2.0
    min_shrink: float = 0.15             # a verdict closes at least this of the held-out gap
    significance: float = 10.0           # a candidate's score must be below -significance
    # a sensor candidate's: not calibrated with the plant's (its size must also pass the
    # references' sensor_limits, and a plant discrepancy all normal trials share cannot
    # make channels disagree)
    sensor_significance: float = 10.0
    pairs: int = 2                       # best single candidates combined in pairs
    max_iterations: int = 10
    pressure_relation: consistency.PressureRelation | None = None   # from the references
    # {'sensor_bias:depth': size, ...}: a sensor fault must be larger (from the references)
    sensor_limits: dict = field(default_factory=dict)
    # {'depth': gap, ...}: how far a healthy channel disagrees with what else measures its
    # quantity (from the references); twice that, unexplained by a sensor effect, rules out
    # every plant verdict (a plant effect moves consistent channels together)
    disagreement_limits: dict = field(default_factory=dict)
    # {'buoyancy_offset': {'force': [lo, hi]}, 'thrust_loss:jet2': {...}}: the range normal
    # trials give each plant effect (from the references); a fault is fitted outside it
    effect_ranges: dict = field(default_factory=dict)
    channels: tuple[str, ...] | None = None   # channels to use (default: all fitted ones)
    extra: dict = field(default_factory=dict)


class DiagnosisError(InputError):
    """A trial that cannot be diagnosed with this vehicle (names the trial and why)."""


# ---- DOF residual --------------------------------------------------------------------------

def _dof_residual(rp: Replay, nominal: VehicleParams, S: np.ndarray) -> np.ndarray:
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
        nd_model = vehicle.accelerations_many(Xs, U)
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
    n = len(y)
    window = min(2 * half + 1, n - (1 - n % 2))
    if window < 3:
        return np.gradient(y, dt)
    return savgol_filter(y, window, 1, deriv=1, delta=dt)




# ---- splitting, scales and the gap ---------------------------------------------------------

def _blocks(tr: Trial, block: float, every: int) -> tuple[list[Trial], list[Trial], list]:
    """(training pieces, held-out pieces, held-out intervals [t0, t1]) of a trial cut into
    blocks of `block` s, every `every`-th block (the 2nd, the 2nd + every, ...) held out, so
    both parts see every phase of the manoeuvre (a time split would hold out only its end,
    where a manoeuvre often idles). The pieces keep the trial's time."""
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
                     t=tr.t[k0:k1], dt=tr.dt, U=tr.U[k0:k1],
                     y={c: v[k0:k1] for c, v in tr.y.items()}, whole=tr, k_offset=k0,
                     supply=None if tr.supply is None else tr.supply[k0:k1])
    train, held, intervals = [], [], []
    for i, (k0, k1) in enumerate(pieces):
        if i % every == 1:
            held.append(part(k0, k1, 'held out'))
            intervals.append([float(tr.t[k0]), float(tr.t[k1 - 1])])
        else:
            train.append(part(k0, k1, 'training'))
    return train, held, intervals


def replay_segment(block: float, rate: float) -> float:
    """The training replay's segment (s): the block, cut into the fewest equal segments over
    which the vehicle's fastest divergence at REFERENCE_SPEED (`rate`, 1/s:
    model.stability.divergence_rate) grows at most DIVERGENCE_GROWTH-fold. Over longer ones
    a state error of the unstable finless hull grows so far that the fits' linearisation
    fails (a CG 2.7 mm low on a surge: its chord fit stalls at a sixteenth of the offset
    over 4 s segments); a stable vehicle keeps the block."""
    if rate <= 0:
        return block
    return block / math.ceil(block * rate / math.log(DIVERGENCE_GROWTH))


def _scales(trials: Sequence[Trial], keep: Sequence[str] | None
            ) -> tuple[dict, dict, list[str]]:
    """Each channel's scale (gap.where.channel_scale, floored at SCALE_FLOOR), its white
    noise level (gap.where.noise_level) and the channels that move more than their noise
    and floor (the informative ones, which the gap is over)."""
    scale, noise, informative = {}, {}, []
    channels = [c for c in trials[0].y if all(c in tr.y for tr in trials)]
    for c in channels:
        yc = np.concatenate([np.unwrap(tr.y[c]) if c in WRAPPED else tr.y[c] for tr in trials])
        noise[c] = where.noise_level(yc)
        raw = where.channel_scale(yc, noise[c])
        dev = math.sqrt(max(raw * raw - noise[c] ** 2, 0.0))
        scale[c] = max(raw, SCALE_FLOOR.get(c, 0.0))
        if (keep is None or c in keep) and dev > max(2.0 * noise[c], SCALE_FLOOR.get(c, 0.0)):
            informative.append(c)
    return scale, noise, informative


def _gap(rep: Replay, e: np.ndarray, ctx: dict, weights: dict | None = None) -> tuple:
    """(overall gap, {channel: NRMS}, overall raw NRMS) of the residual e (flat, rep's
    layout) over the gap's channels: a channel's NRMS is the RMS of its model error, the
    residual with the channel's white noise taken out in quadrature (a perfect model scores
    0, not the noise), over its scale; the raw one keeps the noise in (the likelihood the
    score compares). The overall figures weight each channel by `weights` (default: its own
    share of the squared NRMS, so the channels where the gap is count, not those that stay
    within their noise either way); pass the nominal model's weights to compare a candidate
    with it."""
    per, raw = {}, {}
    for c in ctx['channels']:
        if c in rep.slices:
            v = e[rep.slices[c]]
            ms = float(np.mean(v * v))
            raw[c] = ms / ctx['scale'][c] ** 2
            per[c] = math.sqrt(max(ms - ctx['noise'][c] ** 2, 0.0)) / ctx['scale'][c]
    if not per:
        return 0.0, per, 0.0
    w = weights if weights is not None else gap_weights(per)
    return (math.sqrt(sum(w.get(c, 0.0) * v * v for c, v in per.items())), per,
            math.sqrt(sum(w.get(c, 0.0) * v for c, v in raw.items())))


def _held_replays(held: list[Trial], opt: DiagnoseOptions, channels: Sequence[str]
                  ) -> tuple[Replay, Replay | None]:
    """The held-out parts' replay in `held_segment` s segments, and in `held_start` s ones
    where those are shorter (_held_states): built once a diagnosis, for the nominal model's
    state fit and every identified candidate's."""
    rep = Replay(held, opt.held_segment, screen.FREE_STATES, fit_channels=channels)
    short = Replay(held, opt.held_start, screen.FREE_STATES, fit_channels=channels) \
        if opt.held_segment > opt.held_start else None
    return rep, short


def _held_states(replays: tuple[Replay, Replay | None], doc: dict, source: str,
                 channels: Sequence[str], scale: dict, from_guess: bool):
    """(LeastSquares of the held-out replay, the nominal model's fitted state dict) on
    _held_replays' pair. Over segments longer than `held_start` s the state fit from the
    measured guess can land in a local optimum: the states are first fitted over the short
    segments from the same starts, and those are the longer segments' starting guess. With
    `from_guess` (a vehicle that diverges: the unstable hull) the long segments are also
    fitted from the measured guess, and each keeps the better of the two fits."""
    rep, short_rep = replays
    guess = None
    if short_rep is not None:
        short = screen.LeastSquares(short_rep, doc, source, [], channels, scale)
        s = short.start()
        short.fit_states(s)
        starts = {(g.trial, g.k0): i for i, g in enumerate(short.replay.segs)}
        guess = rep.free_guess()
        for i, g in enumerate(rep.segs):
            j = starts.get((g.trial, g.k0))
            if j is not None:
                guess[i] = s['S'][j]
    fit = screen.LeastSquares(rep, doc, source, [], channels, scale)
    s = fit.start(S=guess)
    fit.fit_states(s)
    if guess is not None and from_guess:
        # from the short segments' states alone, a long segment's second half can diverge
        # (a clean dive's 16-20 s block: cost 106 from there, 2.1 from the measured guess)
        s2 = fit.start()
        fit.fit_states(s2)
        e, S = fit.merge(s2['e'], s2['S'], s['e'], s['S'])
        s.update(e=e, S=S, cost=fit.cost(e, S))
        fit.state_sensitivities(s)        # renews the segments the second fit did not keep
    return fit, s


def _effective_samples(rep: Replay, e: np.ndarray, channels: Sequence[str]) -> float:
    """Independent samples in the held-out residual: per channel N (1 - rho) / (1 + rho),
    rho its lag-one autocorrelation within segments (an AR(1) residual's effective sample
    size: white noise counts every sample, a smooth model error few)."""
    n = 0.0
    for c in channels:
        if c not in rep.slices:
            continue
        v = e[rep.slices[c]]
        g = rep.index[c][0]
        same = g[1:] == g[:-1]
        a, b = v[:-1][same], v[1:][same]
        den = math.sqrt(float(np.sum(a * a) * np.sum(b * b)))
        rho = min(max(float(np.sum(a * b)) / den if den > 0 else 0.0, 0.0), 0.999)
        n += len(v) * (1.0 - rho) / (1.0 + rho)
    return max(2.0, n)


def gap_weights(per: dict[str, float]) -> dict[str, float]:
    """Each channel's share of the summed squared NRMS."""
    total = sum(v * v for v in per.values())
    n = len(per)
    return {c: (v * v / total if total > 0 else 1.0 / n) for c, v in per.items()}


def _score(n_eff: float, gap_after: float, gap_before: float, k: int) -> float:
    """Information criterion of a candidate on the held-out part (0 for the nominal model),
    from the raw (noise kept) gaps: the Gaussian likelihood ratio, which a candidate that
    only trims the residual to its noise cannot drive to minus infinity."""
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


# no channel a trial logs measures motion over ground (position, a DVL): a uniform current
# then only changes the segments' fitted initial velocities, which absorb it
UNOBSERVED = {'current': 'no logged channel measures motion over ground (position, DVL): '
                         'the fitted initial velocities absorb a uniform current'}


def plant_candidates(params: VehicleParams) -> list[Effect]:
    """Every plant effect of the library for this vehicle that the logged channels can
    show (values are placeholders; UNOBSERVED says why the others are left out)."""
    out = []
    for name, kind in KINDS.items():
        if kind.sensor or name in UNOBSERVED:
            continue
        targets = [t.name for t in params.thrusters] if kind.target == 'actuator' else [None]
        for target in targets:
            out.append(Effect(name, target, {f: (1.0 if f == 'factor' else 0.0)
                                             for f in kind.fields}))
    return out


def _score_fits(candidates: list[tuple[list[Effect], screen.Fit | None]], ctx: dict
                ) -> list[dict]:
    """Plant candidates (effects, their screen.Fit on the training parts) scored on the
    held-out parts; those not fitted or fitted outside their effects' ranges are left out
    (and said so)."""
    kept = []
    for effects, fit in candidates:
        if fit is None:
            continue
        fitted, k = [], 0
        for e in effects:
            n = len(effect_paths(e, ctx['nominal']))
            f = effect_from_estimates(e, fit.nominal[k:k + n], fit.estimate[k:k + n])
            if f is None:
                ctx['skipped'].append(
                    f'{e.effect}{":" + e.target if e.target else ""}: fitted outside its '
                    f'range (estimates {fit.estimate[k:k + n]} against nominal '
                    f'{fit.nominal[k:k + n]})')
                break
            fitted.append(f)
            k += n
        else:
            kept.append((fitted, fit))
    if not kept:
        return []
    # the held-out initial states fitted at each candidate's parameters as at the nominal
    # ones; symmetric: before and after each get the better of the two state fits (the
    # nominal model's and the candidate's), so a state fit that converged better on one
    # side cannot pass for the effect
    sf: screen.LeastSquares = ctx['held']
    vehicles = [fit.vehicle for _, fit in kept]
    e_c, S_c = sf.fit_vehicles(vehicles, ctx['held_S'])
    rep = sf.replay
    # the identified ones (the best few, where the verdict comes from) to convergence, with
    # their own state sensitivities: far from the nominal model its sensitivities mislead
    # From the nominal model's held-out states, and by the nominal's own procedure from the
    # measured guess: the nominal's states can sit in a basin the candidate's trajectory
    # leaves (a true cg offset on a surge fitted a held-out gap of 0.95 from there, 0.04 by
    # the procedure), and the nominal gets the candidate's states too (e_nc below). The
    # first start carries the nominal's fit from the measured guess: the procedure's own
    # from there is not repeated. A stable vehicle's candidate goes through the procedure
    # only when the first start leaves it worse than the nominal model (Haizhe: 12% fewer
    # simulated replays, no verdict moved at the same thresholds; the unstable hull needs
    # it every time: so restricted, two more of the withheld bench's 120 cases went wrong)
    for i, (_, fit) in enumerate(kept):
        if fit.identified:
            own = screen.LeastSquares(rep, fit.doc, ctx['source'], [], ctx['channels'],
                                      ctx['scale'])
            tries = [own.start(S=ctx['held_S'], strict=False)]
            if tries[0]['e'] is not None:
                own.fit_states(tries[0])
            if ctx['diverges'] or tries[0]['e'] is None or \
                    tries[0]['cost'] > ctx['held_cost']:
                try:
                    tries.append(_held_states(ctx['held_replays'], fit.doc, ctx['source'],
                                              ctx['channels'], ctx['scale'],
                                              from_guess=False)[1])
                except SimulationError:
                    pass
            s = min(tries, key=lambda t: t['cost'])
            if s['e'] is not None and s['cost'] < sf.cost(e_c[i], S_c[i]):
                e = own.residuals([fit.vehicle], [s['S']])[0]
                if e is not None:
                    S_c[i], e_c[i] = s['S'], e
    # a replay that diverges from the other model's states (None) is no alternative
    e_nc = sf.residuals([ctx['nominal']] * len(kept), S_c)
    e_cn = sf.residuals(vehicles, [ctx['held_S']] * len(kept))
    w = ctx['weights']
    for i, (fitted, fit) in enumerate(kept):
        if len(fitted) == 2 and e_c[i] is not None:
            kept[i] = (_by_closure(fitted, fit, S_c[i], ctx), fit)
    out = []
    for i, (fitted, fit) in enumerate(kept):
        gap_before, raw_before = ctx['gap_before'], ctx['raw_before']
        if e_nc[i] is not None:
            g_nc, _, raw_nc = _gap(rep, e_nc[i], ctx, w)
            gap_before, raw_before = min(gap_before, g_nc), min(raw_before, raw_nc)
        (gap_after, per, raw_after) = min((_gap(rep, e, ctx, w) for e in (e_c[i], e_cn[i])
                                           if e is not None), key=lambda g: g[2])
        out.append({'effects': fitted, 'gap_before': gap_before, 'gap_after': gap_after,
                    'shrink': 1.0 - gap_after / gap_before if gap_before > 0 else 0.0,
                    'score': _score(ctx['n_eff'], raw_after, raw_before, len(fit.paths)),
                    'k': len(fit.paths), 'check': 'replay', 'per_channel_after': per,
                    'doc': fit.doc, 'train_e': fit.e, 'held_e': e_c[i]})
    return out


def _by_closure(fitted: list[Effect], fit: screen.Fit, S: np.ndarray, ctx: dict
                ) -> list[Effect]:
    """A pair's two effects, the one that closes more of the held-out gap first: each alone
    at the pair's fitted values (the other at its nominal ones), replayed from the pair's
    held-out states. Within a pair one effect can carry the gap while the other barely
    moves (an added mass 1.9 times the file's beside a drag 8% low), whichever fits better
    alone."""
    n = len(effect_paths(fitted[0], ctx['nominal']))
    parts = ((fit.paths[n:], fit.nominal[n:]), (fit.paths[:n], fit.nominal[:n]))
    try:
        alone = [vehicle_from_dict(set_values(fit.doc, dict(zip(paths, values)),
                                              ctx['source']), ctx['source'])
                 for paths, values in parts]
    except (VehicleFileError, ParameterError):
        return fitted
    e = ctx['held'].residuals(alone, [S, S])
    if any(x is None for x in e):
        return fitted
    gaps = [_gap(ctx['held'].replay, x, ctx, ctx['weights'])[0] for x in e]
    return fitted if gaps[0] <= gaps[1] else fitted[::-1]


# ---- the diagnosis ---------------------------------------------------------------------------

def diagnose(logs: Sequence, doc: dict, options: DiagnoseOptions | None = None,
             source: str = '<dict>', names: Sequence[str] | None = None) -> dict:
    """The JSON entry (gap_plan / issue 9 shape) of one trial, or of one group of trials."""
    opt = options or DiagnoseOptions()
    t0, n0 = time.perf_counter(), intervals_replayed()
    doc = opt.calibration or doc
    nominal = vehicle_from_dict(doc, source)
    full = [prepare_trial(log, list(nominal.actuators)) for log in logs]
    parts = [_blocks(tr, opt.block, opt.held_every) for tr in full]
    train = [p for trial in parts for p in trial[0]]
    held = [p for trial in parts for p in trial[1]]
    owner = ([i for i, trial in enumerate(parts) for _ in trial[0]],
             [i for i, trial in enumerate(parts) for _ in trial[1]])
    scale, noise, channels = _scales(full, opt.channels)
    if not channels:
        raise DiagnosisError(f'{full[0].name}: no channel moves more than its noise: nothing '
                             'to diagnose')
    rate = divergence_rate(nominal, REFERENCE_SPEED)
    diverges = rate > 0
    segment = opt.segment_length or replay_segment(opt.block, rate)

    # 1. replay: the nominal model (with the trial's gyro biases fitted on the training
    # parts, gap.screen) on the training and the held-out parts, initial states fitted
    effects = plant_candidates(nominal)
    paths = [effect_paths(e, nominal) for e in effects]
    sc = screen.Screen(doc, source, train, [p for ps in paths for p in ps], channels, scale,
                       segment, nominal)
    base = sc.nominal_fit()
    held_replays = _held_replays(held, opt, channels)
    held_fit, s_held = _held_states(held_replays, base.doc, source, channels, scale,
                                    from_guess=diverges)
    vrep = held_fit.replay
    S_held = s_held['S']
    e_held = held_fit.residuals([base.vehicle], [S_held])[0]
    ctx = {'channels': channels, 'scale': scale, 'noise': noise, 'held': held_fit,
           'held_S': S_held, 'source': source, 'held_replays': held_replays,
           'nominal': base.vehicle, 'diverges': diverges, 'held_cost': s_held['cost'],
           'skipped': [f'{k}: not a candidate: {why}' for k, why in UNOBSERVED.items()]}
    gap_before, per_before, _ = _gap(vrep, e_held, ctx)
    ctx['weights'] = gap_weights(per_before)
    ctx['gap_before'] = gap_before
    ctx['raw_before'] = _gap(vrep, e_held, ctx, ctx['weights'])[2]
    ctx['n_eff'] = _effective_samples(vrep, e_held, channels)

    # 3. which: the plant effects fitted on the training parts from one linearisation
    # (gap.screen), the sensor effects by consistency
    fits, notes = screen.fit_candidates(sc, paths)
    ctx['skipped'] += notes
    results = _score_fits([([e], f) for e, f in zip(effects, fits)], ctx)
    results.sort(key=lambda r: r['score'])
    if len(results) >= 2 and results[0]['shrink'] < 0.8 and opt.pairs > 1:
        a, b = results[0]['effects'][0], results[1]['effects'][0]
        if a.effect != b.effect:
            pair = [effect_paths(a, nominal) + effect_paths(b, nominal)]
            fit, notes = screen.fit_candidates(sc, pair, refine=1)
            ctx['skipped'] += notes
            results += _score_fits([([a, b], fit[0])], ctx)
    sensors = []
    for log, tr, (_, _, intervals) in zip(logs, full, parts):
        t = tr.t
        held_mask = np.zeros(len(t), dtype=bool)
        for a, b in intervals:
            held_mask |= (t >= a) & (t <= b)
        sensors += consistency.sensor_candidates(
            _aligned(log, tr), nominal, t, ~held_mask, held_mask, scale,
            opt.pressure_relation, SCALE_FLOOR, opt.sensor_limits)
    results += sensors
    results.sort(key=lambda r: r['score'])
    verdict = _verdict(results, gap_before, opt)

    # 2. where, on the whole trial: the nominal fits of its training and held-out pieces
    fits = ((sc.replay, base.e, base.S, owner[0]), (vrep, e_held, S_held, owner[1]))
    where_doc = _where(fits, nominal, scale, channels, full)

    entry = {
        'trial': [log.source for log in logs] if opt.group else logs[0].source,
        'where': where_doc,
        'candidates': [_public(r) for r in results],
        'verdict': verdict,
        'gap_per_channel': per_before,
        'skipped': ctx['skipped'],
        'series': _series(fits, results, verdict, channels, len(full), parts[0][2]),
        # `replays`: the diagnosis's simulation in replays of the trial(s), machine-free
        'timing': {'seconds': time.perf_counter() - t0,
                   'replays': (intervals_replayed() - n0) / sum(len(tr.t) - 1 for tr in full)},
    }
    if names is not None:
        entry['trial'] = list(names) if opt.group else names[0]
    return entry


def _held_residual(rep: Replay, params: VehicleParams, S: np.ndarray) -> np.ndarray:
    """Measured minus replayed at fixed initial states (angles wrapped)."""
    e = rep.y - rep.predict([params], [S])[0]
    e[rep.wrapped] = wrap(e[rep.wrapped])
    return e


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


def _stitch(pieces: Sequence[tuple[Replay, np.ndarray, list[int]]], n_trials: int
            ) -> list[dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Per trial {channel: (t, values)} in time order of flat vectors over the replays of
    its pieces (training and held-out): (replay, flat vector, trial of each piece)."""
    acc: list[dict] = [{} for _ in range(n_trials)]
    for rep, flat, owner in pieces:
        for i, d in enumerate(rep.split(flat)):
            for c, tv in d.items():
                acc[owner[i]].setdefault(c, []).append(tv)
    out = []
    for d in acc:
        o = {}
        for c, parts in d.items():
            t = np.concatenate([p[0] for p in parts])
            v = np.concatenate([p[1] for p in parts])
            k = np.argsort(t, kind='stable')
            o[c] = (t[k], v[k])
        out.append(o)
    return out


def _where(fits, nominal: VehicleParams, scale: dict, channels: Sequence[str],
           full: Sequence[Trial]) -> dict:
    """Channels, segments of the first trial and degrees of freedom by their share of the
    nominal model's residual; fits: (replay, residual, free states, trial of each piece)."""
    stitched = _stitch([(rep, e, own) for rep, e, _, own in fits], len(full))
    resid = {c: np.concatenate([d[c][1] for d in stitched if c in d]) for c in channels}
    timed = {c: stitched[0][c] for c in channels if c in stitched[0]}
    segs = where.regimes(full[0].t, full[0].U)
    try:
        dof = where.dof_shares(np.concatenate([_dof_residual(rep, nominal, S)
                                               for rep, _, S, _ in fits]))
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
    disagree; significant by `sensor_significance`); else the best plant candidate that is
    significant (score below -significance), closes at least `min_shrink` and
    VISIBLE_CLOSURE of the gap (or, where the gap is beyond OUTSIDE_GAP times the
    references' none_gap, EVIDENT_SHRINK of it) and, with reference trials, is fitted
    outside the range they give it; else `unexplained` when the best candidate is
    significant (there is structure) but does not qualify, and the gap is beyond the
    reference trials' `none_gap` where they set one, or the gap is beyond OUTSIDE_GAP times
    that; else `none`."""
    def visible(r) -> bool:
        return r['gap_before'] - r['gap_after'] >= VISIBLE_CLOSURE

    def ok(r, significance=opt.significance):
        return r['score'] < -significance and r['shrink'] >= opt.min_shrink and visible(r)

    # a gap beyond OUTSIDE_GAP times the references' is significant on its own: a plant
    # candidate that closes most of it names it, however few independent samples the
    # likelihood's score counts in a smooth held-out residual
    evident = opt.none_gap is not None and gap_before > OUTSIDE_GAP * opt.none_gap

    def explains(r) -> bool:
        return ok(r) or (evident and r['shrink'] >= EVIDENT_SHRINK and visible(r))

    def disagreement_limit(target: str, floor: float = DISAGREEMENT_FLOOR) -> float | None:
        if target not in DISAGREEING or target not in opt.disagreement_limits:
            return None
        return max(2.0 * opt.disagreement_limits[target], floor)

    def leaves_healthy(r) -> bool:
        # a sensor effect explains channels that disagree only if what it leaves is as
        # consistent as healthy channels are (a bias fitted to a drifting depth leaves the
        # drift)
        limit = disagreement_limit(r['effects'][0].target, LEFT_FLOOR)
        return limit is None or r['gap_after'] <= limit

    sensor = [r for r in results if r['check'] == 'consistency'
              and ok(r, opt.sensor_significance)
              and r['shrink'] >= 0.5 and r.get('visible', False) and leaves_healthy(r)]
    plant = [r for r in results if r['check'] == 'replay']

    def single(e: Effect) -> float:
        return min((r['score'] for r in plant if len(r['effects']) == 1
                    and r['effects'][0].effect == e.effect
                    and r['effects'][0].target == e.target), default=0.0)

    # a pair is named only if it beats each of its effects alone by the significance: a
    # second effect that adds nothing held out is not reported
    qualified = [r for r in plant if explains(r) and (not opt.effect_ranges
                                                or _abnormal(r, opt.effect_ranges))
                 and (len(r['effects']) == 1 or all(r['score'] < single(e) - opt.significance
                                                    for e in r['effects']))]
    scores = np.array([r['score'] for r in plant] + [0.0])
    weights = np.exp(-0.5 * (scores - scores.min()))
    weights /= weights.sum()
    keys = ('effect', 'target', 'params', 'gap_before', 'gap_after', 'shrink')
    if sensor:
        pub = _public(sensor[0])
        return {k: pub[k] for k in keys} | {
            'confidence': 1.0 - math.exp(min(0.0, sensor[0]['score']) / 2.0),
            'check': 'consistency'}
    # channels that disagree far beyond what healthy ones do, and no sensor effect of the
    # library explains it: no plant effect can either
    apart = [r for r in results if r['check'] == 'consistency'
             and disagreement_limit(r['effects'][0].target) is not None
             and r['gap_before'] > disagreement_limit(r['effects'][0].target)]
    if apart:
        worst = max(apart, key=lambda r: r['gap_before'])
        best = min(apart, key=lambda r: r['gap_after'])
        return {'effect': 'unexplained', 'target': None, 'params': {},
                'gap_before': gap_before, 'gap_after': gap_before, 'shrink': 0.0,
                'confidence': 1.0, 'none_gap': opt.none_gap,
                'best_candidate': _public(best)['describe'],
                'why': f'{worst["effects"][0].target} disagrees with what else measures it '
                       f'({worst["gap_before"]:.3g} of its scale, healthy trials '
                       f'{opt.disagreement_limits[worst["effects"][0].target]:.3g}) and no '
                       'sensor effect of the library explains it'}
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
    # score is significant) but none qualifies, and the gap is beyond the references'; or
    # the gap is so far beyond theirs (OUTSIDE_GAP times) that it is significant on its
    # own, whether or not any candidate finds a part of it
    unexplained = best is not None and best['score'] < -opt.significance
    if opt.none_gap is not None:
        unexplained = (unexplained and gap_before > opt.none_gap) or \
            gap_before > OUTSIDE_GAP * opt.none_gap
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


def _series(fits, results: list[dict], verdict: dict, channels: Sequence[str],
            n_trials: int, held: list) -> dict:
    """Measured, nominal and corrected channels of the first trial, and its held-out
    intervals, for the report's plots (training and held-out pieces stitched together)."""
    pieces = [(rep, own) for rep, _, _, own in fits]
    measured = _stitch([(rep, rep.y, own) for rep, own in pieces], n_trials)[0]
    nominal = _stitch([(rep, rep.y - e, own) for rep, e, _, own in fits], n_trials)[0]
    corrected = nominal
    if verdict['effect'] not in ('none', 'unexplained') and results:
        best = results[0]
        if best['check'] == 'replay':
            (rep_t, own_t), (rep_h, own_h) = pieces
            corrected = _stitch([(rep_t, rep_t.y - best['train_e'], own_t),
                                 (rep_h, rep_h.y - best['held_e'], own_h)], n_trials)[0]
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
