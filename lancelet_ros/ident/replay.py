"""Multiple-shooting replay of trial logs through the batch kernel (thesis 4.1).

A trial's logged commands are replayed in segments of `segment_length` seconds, each started
from the measured state at its first sample (depth, attitude and rates from a local quadratic
fit over `smooth_window` seconds of the channels, so one noisy sample does not set it), so a
closed-loop or long trial cannot make the open-loop replay diverge. What is not measured at a
segment start is a free value of the fit (`free_states`: by default the body velocities u, v,
w: the pitot speed is too noisy at low speed to start from, v and w are not measured at all);
the thruster lag states follow from the command history through the model's own first-order
lag, integrated by the same RK4. Every segment of every trial, for every parameter set of an
iteration (nominal and the finite-difference copies), is one row of ONE `Batch.simulate`
call, which runs the rows in parallel (numba prange).

Commands are held from their sample to the next (zero-order hold, as the trial writer logs
them). A log coarser than `max_dt` is integrated in equal RK4 substeps.
"""
from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.ident.observe import (
    ACCEL,
    FITTED_CHANNELS,
    STATE_KEYS,
    WRAPPED,
    Observer,
    channels_rows_nb,
    initial_state_nb,
    wrap,
)
from lancelet_ros.model.batch import PER_VEHICLE, Batch
from lancelet_ros.model.fast import TH_VS
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.trials.trial_csv import CMD_PREFIX, TrialLog

DEFAULT_SEGMENT = 2.0        # s
DEFAULT_SMOOTH = 0.1         # s, half-width of the local fit of a segment's initial state
# s, longest RK4 step. The fastest states of the vehicles here are thruster lags of 0.1 s or
# more (RK4's lag factor at h / tau = 0.5 is within 4e-4 of exp(-0.5)); a 20 Hz Haizhe log
# replayed at its own step departs from the same replay at a sixth of it by under 1e-3 of the
# trial's residual on every channel (test_ident_replay_step.py), a Lancelet log thinned to
# 10 Hz (two 0.05 s steps) from one at a twelfth of it by 1.1e-3 at most (sway acceleration
# in a zigzag; 2e-4 in a surge, dive or turn in place). A finer step only costs.
DEFAULT_MAX_DT = 0.05

_INTERVALS = [0]           # log intervals replayed by every Replay of this process


def intervals_replayed() -> int:
    """Log intervals replayed so far by every Replay of this process, each parameter set's
    segments counted (a work counter: its difference over a call, divided by the trials' own
    intervals, is how many replays of them the call's simulation amounts to)."""
    return _INTERVALS[0]


class ReplayError(InputError):
    """A trial that cannot be replayed through this vehicle (names the trial and why)."""


@dataclass
class Trial:
    """A trial log on a uniform grid, commands in the vehicle's actuator order."""
    name: str
    t: np.ndarray                     # (N,) s
    dt: float
    U: np.ndarray                     # (N, n_u)
    y: dict[str, np.ndarray]          # measured fitted channels, (N,) each
    warnings: list[str] = field(default_factory=list)
    # a piece cut from a longer trial: that trial and the piece's first sample in it. The
    # thruster lag states then follow from the whole command history, not from a settled
    # first command, and the initial-state guesses are local fits centred in the whole
    # trial, not one-sided at the cut (from a one-sided guess an unstable hull's state fit
    # can settle in a far worse optimum)
    whole: Trial | None = None
    k_offset: int = 0
    # (N,) V: the supply voltage the log has (thrust scales with its square), or None
    supply: np.ndarray | None = None

    @property
    def channels(self) -> list[str]:
        return list(self.y)


def prepare_trial(log: TrialLog, actuators: list[str]) -> Trial:
    """Commands for every actuator and the channels of FITTED_CHANNELS a TrialLog (any
    source) has, on a uniform time grid."""
    name = log.source
    missing = [a for a in actuators if CMD_PREFIX + a not in log]
    if missing:
        raise ReplayError(f'{name}: no command column for actuator(s) '
                          f'{", ".join(CMD_PREFIX + a for a in missing)} of the vehicle '
                          f'(have: {", ".join(log.names)})')
    extra = [a for a in log.actuators if a not in actuators]
    if extra:
        raise ReplayError(f'{name}: command column(s) {", ".join(CMD_PREFIX + a for a in extra)}'
                          f' are not actuators of the vehicle ({", ".join(actuators)})')
    channels = [c for c in FITTED_CHANNELS if c in log]
    if not channels:
        raise ReplayError(f'{name}: none of the channels {", ".join(FITTED_CHANNELS)}')
    t = np.asarray(log.t, dtype=float)
    if len(t) < 10:
        raise ReplayError(f'{name}: {len(t)} rows, too short to identify from')
    U = np.column_stack([np.asarray(log[CMD_PREFIX + a], dtype=float) for a in actuators])
    if not np.all(np.isfinite(U)):
        raise ReplayError(f'{name}: non-finite commands')
    y = {c: np.asarray(log[c], dtype=float) for c in channels}
    supply = np.asarray(log['voltage'], dtype=float) if 'voltage' in log else None
    notes = []
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0:
        raise ReplayError(f'{name}: time does not increase')
    if np.max(np.abs(steps - dt)) > 1e-3 * dt:
        # resample onto a uniform grid: commands held, channels interpolated (angles unwrapped)
        tg = t[0] + dt * np.arange(math.floor((t[-1] - t[0]) / dt + 1e-9) + 1)
        idx = np.clip(np.searchsorted(t, tg + 1e-9 * dt, side='right') - 1, 0, len(t) - 1)
        U = U[idx]
        y = {c: _interp(tg, t, v, c in WRAPPED) for c, v in y.items()}
        supply = None if supply is None else _interp(tg, t, supply, False)
        notes.append(f'{name}: time steps vary ({steps.min():.4g} to {steps.max():.4g} s); '
                     f'resampled onto a {dt:.4g} s grid')
        t = tg
    return Trial(name=name, t=t - t[0], dt=dt, U=U, y=y,
                 warnings=list(getattr(log, 'warnings', [])) + notes, supply=supply)


def fit_channel_choice(present: list[str], requested=None) -> list[str]:
    """The channels to fit among those the trials have. Default: all but roll, pitch and yaw
    when the gyro rates are there: a log's attitude is an estimator's output from the same
    gyro and accelerometer readings (the complementary filter in `lancelet trial`), so it
    adds no information of its own, and its errors are slow and shaped by the motion, not
    white: given weight, the fit bends the parameters to the estimator's errors. Requested
    channels the trials lack are an error."""
    if requested is not None:
        requested = list(requested)
        bad = [c for c in requested if c not in FITTED_CHANNELS]
        if bad:
            raise ReplayError(f'cannot fit channel(s) {", ".join(bad)} (fitted channels: '
                              f'{", ".join(FITTED_CHANNELS)})')
        absent = [c for c in requested if c not in present]
        if absent:
            raise ReplayError(f'channel(s) {", ".join(absent)} are in none of the trials '
                              f'(they have: {", ".join(present)})')
        return [c for c in FITTED_CHANNELS if c in requested]
    rates = all(c in present for c in ('p', 'q', 'r'))
    return [c for c in present if not (rates and c in ('roll', 'pitch', 'yaw'))]


def _interp(tg, t, v, angle):
    ok = np.isfinite(v)
    vv = np.unwrap(v[ok]) if angle else v[ok]
    out = np.interp(tg, t[ok], vv)
    return (out + np.pi) % (2 * np.pi) - np.pi if angle else out


def segments(n: int, dt: float, length: float) -> list[tuple[int, int]]:
    """(k0, k1) sample ranges of about `length` s covering 0..n-1; consecutive ones share a
    sample (k1 of one is k0 of the next). The last absorbs a remainder under half a segment."""
    if not length > 0:
        raise ValueError(f'segment length must be > 0 s, got {length}')
    m = max(2, round(length / dt))
    bounds = list(range(0, n - 1, m))
    if len(bounds) > 1 and (n - 1 - bounds[-1]) < m / 2:
        bounds.pop()
    bounds.append(n - 1)
    return list(itertools.pairwise(bounds))


def _local_fit(t: np.ndarray, y: np.ndarray, k: int, h: int) -> float:
    """Value at t[k] of a quadratic least-squares fit to y over k-h..k+h (NaNs skipped)."""
    lo, hi = max(0, k - h), min(len(t), k + h + 1)
    tt, yy = t[lo:hi] - t[k], y[lo:hi]
    ok = np.isfinite(yy)
    if ok.sum() < 3:
        return float(y[k]) if np.isfinite(y[k]) else 0.0
    A = np.vander(tt[ok], 3)
    c = np.linalg.lstsq(A, yy[ok], rcond=None)[0]
    return float(c[2])


def _local_slope(t: np.ndarray, y: np.ndarray, k: int, h: int) -> float:
    lo, hi = max(0, k - h), min(len(t), k + h + 1)
    tt, yy = t[lo:hi] - t[k], y[lo:hi]
    ok = np.isfinite(yy)
    if ok.sum() < 3:
        return 0.0
    return float(np.linalg.lstsq(np.vander(tt[ok], 3), yy[ok], rcond=None)[0][1])


def rk4_lag_factor(dt: float, tau: float, substeps: int = 1) -> float:
    """s_(k+1) - d = a (s_k - d) of the model's first-order lag under RK4 steps of dt."""
    if tau <= 0.0:
        return 0.0
    h = dt / substeps / tau
    return (1.0 - h + h * h / 2.0 - h ** 3 / 6.0 + h ** 4 / 24.0) ** substeps


@nb.njit(cache=True)
def _lag_nb(d, a, out):
    """out[k+1] = a out[k] + (1 - a) d[k], out[0] = 0 (one column)."""
    out[0] = 0.0
    for k in range(d.shape[0] - 1):
        out[k + 1] = a * out[k] + (1.0 - a) * d[k]


def thruster_levels(U: np.ndarray, taus: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """(N, n_thr) lag states at the samples: at rest (0) at the first sample, then the
    model's lag s' = (clip(d) - s) / tau through its RK4. A log starts before or as its
    thrusters start: a manoeuvre from rest, a mission from power-on (`lancelet sim`, a
    vehicle's own log). Taken as settled at the first command instead, a log whose first
    command is already a turn's or a dive's replays its first tenths of a second with full
    thrust the jets had not reached yet: on clean turn-in-place trials the diagnosis fitted
    that as 2-7% more damping or a shorter motor lag. A piece cut from a longer trial takes
    its levels from the whole trial's commands (_levels_of)."""
    n_thr = len(taus)
    d = np.ascontiguousarray(np.clip(U[:, :n_thr], -1.0, 1.0).T)
    out = np.empty_like(d)
    for i, tau in enumerate(taus):
        _lag_nb(d[i], rk4_lag_factor(dt, float(tau), substeps), out[i])
    return out.T


def _distinct(params: list[VehicleParams]) -> tuple[list[VehicleParams], list[int]]:
    """(the distinct parameter sets, by identity; each set's index among them)."""
    distinct: dict[int, int] = {}
    uniq: list[VehicleParams] = []
    for p in params:
        if id(p) not in distinct:
            distinct[id(p)] = len(uniq)
            uniq.append(p)
    return uniq, [distinct[id(p)] for p in params]


def _levels_of(tr: Trial, taus: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """A trial's lag states at its samples (a piece's from its whole trial's commands)."""
    if tr.whole is None:
        return thruster_levels(tr.U, taus, dt, substeps)
    k = tr.k_offset
    return thruster_levels(tr.whole.U[:k + len(tr.t)], taus, dt, substeps)[k:]


@dataclass
class Segment:
    trial: int
    k0: int
    k1: int
    fit_end: int                      # residual samples k0..fit_end-1


class Replay:
    """Segments of trials, their measured initial values, and the batch replay of many
    parameter sets at once; `predict` returns flat predicted vectors aligned with `y`."""

    def __init__(self, trials: list[Trial], segment_length: float = DEFAULT_SEGMENT,
                 free_states=STATE_KEYS, smooth_window: float = DEFAULT_SMOOTH,
                 max_dt: float = DEFAULT_MAX_DT, depth_at: str = 'cb', fit_channels=None,
                 deep_below: float = 1.0, stride: int = 1):
        """stride: keep every stride-th segment only (a cheaper problem for a warm start;
        `seg_ids` are the kept ones' indices among all)."""
        if not trials:
            raise ValueError('no trials to replay')
        self.trials = trials
        self.segment_length = float(segment_length)
        self.depth_at = depth_at
        dts = {round(tr.dt, 12) for tr in trials}
        if len(dts) > 1:
            raise ReplayError('trials sampled at different rates cannot share one replay: '
                              + ', '.join(f'{tr.name} {tr.dt:g} s' for tr in trials))
        self.dt = trials[0].dt
        self.substeps = max(1, math.ceil(self.dt / max_dt - 1e-9))
        self.channels = [c for c in FITTED_CHANNELS if any(c in tr.y for tr in trials)]
        self.fit_channels = fit_channel_choice(self.channels, fit_channels)
        self.need_nu_dot = any(c in ACCEL for c in self.channels)
        # what no trial measures at a segment start is free as well
        free = list(free_states)
        for key in ('depth', 'roll', 'pitch', 'p', 'q', 'r'):
            if key not in free and any(key not in tr.y for tr in trials):
                free.append(key)
        bad = [k for k in free if k not in STATE_KEYS]
        if bad:
            raise ValueError(f'free_states: unknown {bad} (known: {", ".join(STATE_KEYS)})')
        self.free_states = [k for k in STATE_KEYS if k in free]
        self.segs: list[Segment] = []
        for i, tr in enumerate(trials):
            sg = segments(len(tr.t), tr.dt, self.segment_length)
            for j, (k0, k1) in enumerate(sg):
                last = j == len(sg) - 1
                self.segs.append(Segment(i, k0, k1, k1 + 1 if last else k1))
        stride = max(1, int(stride))
        self.seg_ids = np.arange(0, len(self.segs), stride)
        self.segs = [self.segs[g] for g in self.seg_ids]
        self.n_seg = len(self.segs)
        self.steps = max(s.k1 - s.k0 for s in self.segs)
        n_u = trials[0].U.shape[1]
        self.U = np.empty((self.n_seg, self.steps, n_u))
        for g, s in enumerate(self.segs):
            Ui = trials[s.trial].U[s.k0:s.k1]
            self.U[g, :len(Ui)] = Ui
            self.U[g, len(Ui):] = Ui[-1]
        self.U_sim = np.repeat(self.U, self.substeps, axis=1) if self.substeps > 1 else self.U
        # each segment's supply voltage as logged (its median: a reading's spike stays out,
        # a constant log is its value exactly; NaN: the vehicle file's)
        self.supply = np.full(self.n_seg, np.nan)
        for g, s in enumerate(self.segs):
            v = trials[s.trial].supply
            if v is not None:
                v = v[s.k0:s.k1 + 1]
                v = v[np.isfinite(v) & (v > 0.0)]
                if len(v):
                    self.supply[g] = float(np.median(v))
        # measured initial values (measurement terms) and the guesses of the free ones
        h = max(2, round(smooth_window / self.dt))
        self.initial = np.zeros((self.n_seg, len(STATE_KEYS)))
        col = {k: j for j, k in enumerate(STATE_KEYS)}
        for g, s in enumerate(self.segs):
            tr = trials[s.trial]
            k0 = s.k0 + tr.k_offset
            if tr.whole is not None:
                tr = tr.whole
            for key in ('depth', 'roll', 'pitch', 'yaw', 'p', 'q', 'r', 'u'):
                if key in tr.y:
                    yv = np.unwrap(tr.y[key]) if key in WRAPPED else tr.y[key]
                    self.initial[g, col[key]] = _local_fit(tr.t, yv, k0, h)
            if 'depth' in tr.y and 'pitch' in tr.y and 'roll' in tr.y:
                # heave guess from the depth rate with v = 0: -d' = R20 u + R22 w (ENU up)
                rate = _local_slope(tr.t, tr.y['depth'], k0, 2 * h)
                ph, rl = self.initial[g, col['pitch']], self.initial[g, col['roll']]
                R20, R22 = -math.sin(ph), math.cos(ph) * math.cos(rl)
                if abs(R22) > 0.3:
                    self.initial[g, col['w']] = (-rate - R20 * self.initial[g, col['u']]) / R22
        # flat layout of the fitted samples: per channel, (segment, step) and the measurement
        self.index: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        ys, chs = [], []
        for c in self.channels:
            gi, ki, yv = [], [], []
            for g, s in enumerate(self.segs):
                tr = trials[s.trial]
                if c not in tr.y:
                    continue
                k = np.arange(s.k0, s.fit_end)
                v = tr.y[c][k]
                ok = np.isfinite(v)
                gi.append(np.full(ok.sum(), g))
                ki.append((k - s.k0)[ok])
                yv.append(v[ok])
            self.index[c] = (np.concatenate(gi), np.concatenate(ki))
            ys.append(np.concatenate(yv))
            chs.append(np.full(len(ys[-1]), len(chs)))
        self.y = np.concatenate(ys)
        ends = np.cumsum([len(v) for v in ys])
        self.slices = {c: slice(int(e - len(v)), int(e)) for c, v, e in
                       zip(self.channels, ys, ends)}
        self.channel_of = np.concatenate(chs)          # index into self.channels per sample
        self.wrapped = np.isin(self.channel_of,
                               [self.channels.index(c) for c in WRAPPED if c in self.channels])
        self.fit_mask = np.isin(self.channel_of,
                                [self.channels.index(c) for c in self.fit_channels])
        # where each segment's command changes (the one-sided difference for nu_dot)
        self._changed = np.zeros((self.n_seg, self.steps + 1), dtype=bool)
        self._changed[:, 1:self.steps] = np.any(np.diff(self.U, axis=1) != 0.0, axis=2)
        self._levels: dict[tuple, np.ndarray] = {}
        # the compiled observation's layout: (segment, step) of every flat sample, and per
        # channel its code (index in FITTED_CHANNELS) and [start, stop) in the flat vector
        self._gi = np.concatenate([self.index[c][0] for c in self.channels]).astype(np.int64)
        self._ki = np.concatenate([self.index[c][1] for c in self.channels]).astype(np.int64)
        self._layouts: dict[tuple, tuple] = {}
        self._observers: dict[tuple, tuple[tuple, Observer, np.ndarray]] = {}
        self.samples_simulated = 0        # log intervals replayed, all calls (work counter)
        # segments that stay far below the surface: there the initial depth only offsets the
        # depth channel (d depth_k / d depth_0 = 1), no other channel
        margin = float(deep_below) + 0.05
        self.deep = np.array([
            'depth' in trials[s.trial].y
            and np.nanmin(trials[s.trial].y['depth'][s.k0:s.k1 + 1]) > margin
            for s in self.segs])

    # ---- initial states ----------------------------------------------------------------------

    def free_guess(self) -> np.ndarray:
        """(n_seg, n_free) starting values of the free initial-state components."""
        col = [STATE_KEYS.index(k) for k in self.free_states]
        return self.initial[:, col].copy()

    def x0(self, params: VehicleParams, free: np.ndarray) -> np.ndarray:
        """(n_seg, n_state) initial states for one parameter set and the free values."""
        packed = self.observer(params)[1]
        values = self.initial.copy()
        for j, k in enumerate(self.free_states):
            values[:, STATE_KEYS.index(k)] = free[:, j]
        n_thr = len(params.thrusters)
        taus = np.array([t.time_constant for t in params.thrusters])
        key = tuple(taus.tolist())
        levels = self._levels.get(key)
        if levels is None:
            levels = np.empty((self.n_seg, n_thr))
            per_trial = [_levels_of(tr, taus, self.dt, self.substeps) for tr in self.trials]
            for g, s in enumerate(self.segs):
                levels[g] = per_trial[s.trial][s.k0]
            if len(self._levels) > 64:
                self._levels.clear()
            self._levels[key] = levels
        # the measured rates and depth are as read: the observer removes bias and scale
        # (Observer.initial_state, compiled)
        x = np.empty((self.n_seg, 13 + n_thr))
        initial_state_nb(values, np.ascontiguousarray(levels, dtype=float), packed, x)
        return x

    def chain_guess(self, params: VehicleParams, S: np.ndarray,
                    known: np.ndarray | None = None) -> np.ndarray:
        """Free initial values with the body velocities carried over from the replay of the
        segment before (one sequential pass, about one plain replay): u, v, w at a segment
        start are then the model's, not zero or a noisy pitot reading. Rows where `known`
        (bool, n_seg) is set are kept, and so is everything but u, v, w."""
        from lancelet_ros.model.vehicle import Vehicle
        carry = [self.free_states.index(k) for k in ('u', 'v', 'w') if k in self.free_states]
        S = np.array(S, dtype=float)
        if not carry:
            return S
        vehicle = Vehicle(params)
        x_all = self.x0(params, S)
        for g, seg in enumerate(self.segs):
            nxt = g + 1
            if nxt >= self.n_seg or self.segs[nxt].trial != seg.trial \
                    or self.segs[nxt].k0 != seg.k1:
                continue
            if known is not None and known[nxt]:
                continue
            n = (seg.k1 - seg.k0) * self.substeps
            self._count(seg.k1 - seg.k0)
            try:
                tr = vehicle.simulate(x_all[g], self.U_sim[g, :n], self.dt / self.substeps)
            except ValueError:
                continue                # diverged: keep the guess
            end = tr.x[-1, 7:10]
            for j, k in zip(carry, ('u', 'v', 'w')):
                S[nxt, j] = end[('u', 'v', 'w').index(k)]
            x_all[nxt] = self.x0(params, S)[nxt]
        return S

    # ---- the batch run -----------------------------------------------------------------------

    def predict(self, params: list[VehicleParams], free: list[np.ndarray],
                fit_only: bool = False, segments: np.ndarray | None = None,
                base: np.ndarray | None = None) -> np.ndarray:
        """(n_sets, M) predicted samples for parameter sets params[i] with free initial
        values free[i] (n_seg, n_free); one Batch.simulate call over all their segments.
        fit_only: compute the fitted channels only (the others read as measured).
        segments: replay only these (sorted indices), the other samples read as `base`
        (default the measurement): a segment's samples depend on its own states alone."""
        if segments is not None:
            return self._predict_segments(params, free, fit_only, np.asarray(segments),
                                          self.y if base is None else base)
        n = len(params)
        uniq, index = _distinct(params)
        which = np.repeat(index, self.n_seg)
        X0 = np.concatenate([self.x0(p, f) for p, f in zip(params, free)])
        U = np.broadcast_to(self.U_sim[None], (n,) + self.U_sim.shape).reshape(
            (n * self.n_seg,) + self.U_sim.shape[1:])
        X = simulate_rows(uniq, which, X0, U, self.dt / self.substeps,
                          self._thrust_scale(params, np.arange(self.n_seg)))
        self._count(n * sum(s.k1 - s.k0 for s in self.segs))
        if self.substeps > 1:
            X = X[:, ::self.substeps]
        X = X.reshape((n, self.n_seg) + X.shape[1:])
        return self._observe_rows(params, X, fit_only)

    def _predict_segments(self, params, free, fit_only, segs, base) -> np.ndarray:
        n, m = len(params), len(segs)
        uniq, index = _distinct(params)
        which = np.repeat(index, m)
        X0 = np.concatenate([self.x0(p, f)[segs] for p, f in zip(params, free)])
        U_seg = self.U_sim[segs]
        U = np.broadcast_to(U_seg[None], (n,) + U_seg.shape).reshape((n * m,) + U_seg.shape[1:])
        X = simulate_rows(uniq, which, X0, U, self.dt / self.substeps,
                          self._thrust_scale(params, segs))
        self._count(n * sum(self.segs[g].k1 - self.segs[g].k0 for g in segs))
        if self.substeps > 1:
            X = X[:, ::self.substeps]
        X = X.reshape((n, m) + X.shape[1:])
        return self._observe_rows(params, X, fit_only, segs, base)

    def states(self, params: VehicleParams, free: np.ndarray) -> np.ndarray:
        """(n_seg, steps + 1, n_state) replayed states of one parameter set, at the log's
        samples."""
        X = simulate_rows([params], np.zeros(self.n_seg, dtype=int), self.x0(params, free),
                          self.U_sim, self.dt / self.substeps,
                          self._thrust_scale([params], np.arange(self.n_seg)))
        self._count(sum(s.k1 - s.k0 for s in self.segs))
        return X[:, ::self.substeps] if self.substeps > 1 else X

    def _thrust_scale(self, params: Sequence[VehicleParams], segs: np.ndarray
                      ) -> np.ndarray | None:
        """(len(params) * len(segs),) the factor on every thruster's thrust of each row:
        (logged supply / the parameter set's supply_voltage)^2, 1 where nothing is logged;
        None when it is 1 everywhere."""
        v = self.supply[segs]
        if not np.any(np.isfinite(v)):
            return None
        nominal = np.array([p.environment.supply_voltage for p in params])
        scale = (v[None, :] / nominal[:, None]) ** 2
        scale[:, ~np.isfinite(v)] = 1.0
        return None if np.all(scale == 1.0) else scale.ravel()

    def _count(self, intervals: int) -> None:
        self.samples_simulated += intervals
        _INTERVALS[0] += intervals

    def observer(self, params: VehicleParams) -> tuple[Observer, np.ndarray]:
        """(Observer, Observer.packed()) of a parameter set, kept while the sections it is
        made of are (a fit observes its current parameters at every iteration, and the
        parameter sets of one fit share their sensors, fluid and environment unless a
        parameter is in them: vehicle_from_dict's `like`)."""
        sections = (params.sensors, params.fluid, params.environment)
        key = tuple(id(s) for s in sections)
        hit = self._observers.get(key)
        if hit is None or not all(a is b for a, b in zip(hit[0], sections)):
            if len(self._observers) > 256:
                self._observers.clear()
            obs = Observer.from_params(params, self.depth_at)
            hit = (sections, obs, obs.packed())       # the sections kept: their ids stay
            self._observers[key] = hit
        return hit[1], hit[2]

    def _observe_fast(self, params: VehicleParams, X: np.ndarray, fit_only: bool,
                      segments: np.ndarray | None = None, base: np.ndarray | None = None
                      ) -> np.ndarray:
        """_observe of all channels or the fitted ones, compiled (ident.observe.channels_at_nb):
        the same numbers to rounding. With `segments`, X holds those segments only and the
        other samples read as `base`."""
        return self._observe_rows([params], X[None], fit_only, segments, base)[0]

    def _observe_rows(self, params: Sequence[VehicleParams], X: np.ndarray, fit_only: bool,
                      segments: np.ndarray | None = None, base: np.ndarray | None = None
                      ) -> np.ndarray:
        """_observe_fast of many replays, X (n, segments, steps + 1, n_state) with params[i]
        for row i, in one parallel call -> (n, samples)."""
        out = np.tile(self.y if base is None else base, (len(params), 1))
        codes, bounds, gi, ki, pos, changed = self._layout(fit_only, segments)
        obs = np.stack([self.observer(p)[1] for p in params])
        channels_rows_nb(X, changed, self.dt, obs, codes, bounds, gi, ki, pos, out)
        return out

    def _layout(self, fit_only: bool, segments: np.ndarray | None) -> tuple:
        """The compiled observation's layout: per channel its code (index in
        FITTED_CHANNELS) and [start, stop) in the sample lists, each sample's segment (among
        `segments`), step and place in the flat vector, and the command changes."""
        key = (fit_only, None if segments is None else segments.tobytes())
        hit = self._layouts.get(key)
        if hit is not None:
            return hit
        names = self.fit_channels if fit_only else self.channels
        codes = np.array([FITTED_CHANNELS.index(c) for c in names], dtype=np.int64)
        pos = [np.arange(self.slices[c].start, self.slices[c].stop) for c in names]
        changed = self._changed
        gi = self._gi
        if segments is not None:
            keep = np.isin(self._gi, segments)
            pos = [p[keep[p]] for p in pos]
            gi = np.searchsorted(segments, self._gi)
            changed = np.ascontiguousarray(self._changed[segments])
        ends = np.cumsum([len(p) for p in pos])
        bounds = np.column_stack([ends - [len(p) for p in pos], ends]).astype(np.int64)
        pos = np.concatenate(pos).astype(np.int64) if pos else np.zeros(0, np.int64)
        hit = (codes, bounds.reshape(-1, 2), np.ascontiguousarray(gi[pos]),
               np.ascontiguousarray(self._ki[pos]), pos, changed)
        if len(self._layouts) > 64:
            self._layouts.clear()
        self._layouts[key] = hit
        return hit

    def _observe(self, params: VehicleParams, X: np.ndarray, names) -> np.ndarray:
        """The flat vector of channels `names` from replayed states X (n_seg, steps + 1,
        n_state), the others as measured (the numpy reference of _observe_fast)."""
        obs = self.observer(params)[0]
        nu_dot = self._nu_dot(X[..., 7:13]) if any(c in ACCEL for c in names) else None
        ch = obs.channels(X, nu_dot, names)
        out = self.y.copy()
        for c in names:
            out[self.slices[c]] = ch[c][self.index[c]]
        return out

    def _nu_dot(self, nu: np.ndarray) -> np.ndarray:
        """Body accelerations at the samples by second-order differences of the replayed
        velocities (error ~ dt^2/6 nu''' where the input is held); one-sided forward where
        the command changes at the sample, since nu_dot there belongs to the new command."""
        dt = self.dt
        nd = np.empty_like(nu)
        nd[:, 1:-1] = (nu[:, 2:] - nu[:, :-2]) / (2.0 * dt)
        nd[:, 0] = (-3.0 * nu[:, 0] + 4.0 * nu[:, 1] - nu[:, 2]) / (2.0 * dt)
        nd[:, -1] = (3.0 * nu[:, -1] - 4.0 * nu[:, -2] + nu[:, -3]) / (2.0 * dt)
        g, k = np.nonzero(self._changed[:, :-2])
        if g.size:
            nd[g, k] = (-3.0 * nu[g, k] + 4.0 * nu[g, k + 1] - nu[g, k + 2]) / (2.0 * dt)
        return nd

    def differences(self, pred: np.ndarray, base: np.ndarray, mask: np.ndarray
                    ) -> np.ndarray:
        """(rows, samples in mask) each row of pred (predict's output) minus base, on the
        samples `mask` selects, angles wrapped: finite differences of the fitted samples."""
        d = pred[:, mask] - base[mask]
        w = self.wrapped[mask]
        d[:, w] = wrap(d[:, w])
        return d

    # ---- per trial, for plots and fit figures --------------------------------------------------

    def split(self, flat: np.ndarray) -> list[dict[str, tuple[np.ndarray, np.ndarray]]]:
        """Per trial {channel: (t, values)} of a flat vector (predicted or measured)."""
        out: list[dict] = [{} for _ in self.trials]
        seg_trial = np.array([s.trial for s in self.segs], dtype=int)
        seg_k0 = np.array([s.k0 for s in self.segs], dtype=int)
        start = 0
        for c in self.channels:
            gi, ki = self.index[c]
            v = flat[start:start + len(gi)]
            start += len(gi)
            trial = seg_trial[gi]
            k = seg_k0[gi] + ki
            for i, tr in enumerate(self.trials):
                m = trial == i
                if m.any():
                    out[i][c] = (tr.t[k[m]], v[m])
        return out


def deep_below(params: VehicleParams) -> float:
    """CB depth (m) below which no part of the vehicle reaches the free surface, whatever
    its attitude: the farthest point of the hull (or a lumped vehicle's half height)."""
    extent = getattr(params, 'extent', None)
    if extent is None:
        return 1.0
    nose, tail, radius = extent
    return float(max(abs(nose), abs(tail)) + radius)


_BATCHES: dict[int, tuple[VehicleParams, Batch]] = {}
_THR = PER_VEHICLE.index('thr')     # the thrusters' array among Batch.arrays()


def _single(p: VehicleParams) -> Batch:
    """A one-vehicle Batch of p, kept while p is (an identification revisits its current
    parameters at every iteration; building a Vehicle costs ~2 ms)."""
    hit = _BATCHES.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    if len(_BATCHES) > 64:
        _BATCHES.clear()
    b = Batch([p])
    _BATCHES[id(p)] = (p, b)
    return b


def simulate_rows(params: list[VehicleParams], which: np.ndarray, X0: np.ndarray,
                  U: np.ndarray, dt: float, thrust_scale: np.ndarray | None = None
                  ) -> np.ndarray:
    """Batch.simulate of rows whose vehicle is params[which[row]], in one call: each
    distinct parameter set's vehicle is built once (and kept for the next call), and their
    per-vehicle arrays are stacked row by row. Vehicles whose hydrodynamic geometry differs
    (which a batch cannot share, e.g. a changed C_dc) run one call per parameter set.
    thrust_scale (rows,): a factor on every thruster's thrust of each row (the supply
    voltage's, (V / V_file)^2)."""
    singles = [_single(p) for p in params]
    try:
        stacked = _stacked(singles)
    except ValueError:
        stacked = None
    if stacked is not None:
        return _run_rows(stacked, which, X0, U, dt, thrust_scale)
    X = np.empty((len(which), U.shape[1] + 1, X0.shape[1]))
    for i, single in enumerate(singles):
        rows = np.flatnonzero(which == i)
        X[rows] = _run_rows(single, np.zeros(len(rows), dtype=int), X0[rows], U[rows], dt,
                            None if thrust_scale is None else thrust_scale[rows])
    return X


def _run_rows(batch: Batch, index: np.ndarray, X0: np.ndarray, U: np.ndarray, dt: float,
              thrust_scale: np.ndarray | None) -> np.ndarray:
    """The batch's vehicles index[row] on the rows of X0 and U."""
    arrays = batch.arrays(index)
    if thrust_scale is not None:            # the rows' own copy
        arrays[_THR][:, :, TH_VS] *= thrust_scale[:, None]
    return batch.run(arrays, X0, np.ascontiguousarray(U), dt)


def _stacked(batches: list[Batch]) -> Batch:
    """One batch of the vehicles of several one-vehicle batches; ValueError when their
    shared (geometry) arrays or array shapes differ."""
    import copy
    first = batches[0]
    if len(batches) == 1:
        return first
    for b in batches[1:]:
        if b.packed is not first.packed and (len(b.packed) != len(first.packed) or not all(
                x is y or np.array_equal(x, y) for x, y in zip(b.packed, first.packed))):
            raise ValueError('different hydrodynamic geometry')
    out = copy.copy(first)
    for name in PER_VEHICLE:
        parts = [getattr(b, name) for b in batches]
        if any(p.shape[1:] != parts[0].shape[1:] for p in parts):
            raise ValueError(f'per-vehicle array {name} differs in shape')
        setattr(out, name, np.concatenate(parts))
    out.vehicles = [b.vehicles[0] for b in batches]
    return out


def check_warnings(trials: list[Trial]) -> list[str]:
    notes = []
    for tr in trials:
        notes.extend(tr.warnings)
    for n in notes:
        warnings.warn(n, stacklevel=2)
    return notes
