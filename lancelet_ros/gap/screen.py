"""Every plant effect of the library fitted from one linearisation, and the held-out states.

    sc = Screen(doc, source, train, paths, channels, scale, segment=4.0)
    fits, notes = fit_candidates(sc, [[path], [path_a, path_b], ...])
    held = LeastSquares(held_replay, fits[0].doc, source, [], channels, scale)

Identifying each effect on its own (ident.identify) costs tens of replays, and a diagnosis
asks it of a dozen effects and their pairs. Here the nominal model is fitted once on the
training part (the segments' free initial states, then those and the trial's sensor biases),
and the residuals' sensitivities to the parameters of every effect are computed there once
(one batch call, a row per parameter). Each candidate (a set of effects) is then fitted by
chord iterations on its columns of those sensitivities and the nominal fit's state
sensitivities: Levenberg-Marquardt steps through the Schur complement of the free states (a
segment's states act on its own samples only), each followed by one replay of the training
part at the new point, all candidates of an iteration in one batch call. The best few are
then identified by the step-3 method (ident.identify) from their chord estimates, and so
are the few whose linear model at the nominal fit promises more than the best of those
reached, from where it leads (an effect far from the file's value, whose chord stops short).

Every fit here is least squares with fixed weights. On the training part they are the
output-error method's (each channel over its residual variance at the nominal fit). On the
held-out part they are the gap's own metric (each channel over its scale, gap.diagnose): the
identification's concentrated likelihood weighs a channel by its own residual variance,
which rewards fitting a quiet channel to its noise at another's expense, so its state fits
land in optima that are not the best by the measure the gap uses, and a candidate could
look better for a state fit that converged better rather than for its effect.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lancelet_ros.ident.observe import STATE_KEYS
from lancelet_ros.ident.output_error import (
    STATE_PRIOR_STD,
    IdentificationError,
    _Problem,
    _Solver,
    _useful_states,
    identify,
)
from lancelet_ros.ident.parameters import (
    ParameterError,
    check_parameters,
    get_value,
    set_values,
)
from lancelet_ros.ident.replay import Replay, Trial, deep_below
from lancelet_ros.model.params import VehicleFileError, VehicleParams, vehicle_from_dict
from lancelet_ros.model.vehicle import SimulationError

STATE_ITERATIONS = 20           # at most, Gauss-Newton iterations of a model's states
CHORD_ITERATIONS = 8            # chord steps of every candidate (one replay each)
REFINE = 2                      # best candidates identified (ident.identify) from there
REFINE_ITERATIONS = 4           # from a chord estimate (10 gave the same verdicts on 60 cases)
# and at most this many more, those the linearisation promises most (_refine_promising):
# withheld bench (seeds 3, 5, 7, 11) 109 of 120 right with none, 112 with one, 113 with two;
# twelve REFINE_ITERATIONS instead: 110, and 20% more replays of the 60 s Lancelet trial.
# Seeds 13, 17, 19, 23: 103 of 120 with none, 107 with two (of the 60 cases of seeds 19
# and 23, seen by neither choice: 51 and 53)
PROMISING = 2
TOL = 1e-4                      # relative cost drop below which an iteration has converged
_LAMBDA0 = 1e-3
_LAMBDA_GN = 1e-9               # the damping of the linear model's own (Gauss-Newton) step
# A segment's initial states fitted with every model: all but the body rates, so a start
# carries no depth, attitude or speed error and what is left over the segment is the dynamics.
# The rates start where the gyro says (its local fit, less the trial's fitted bias: ~0.03
# deg/s of noise with the Lancelet's gyro): freeing them too cost 3 more finite-difference replays
# per state sensitivity (a sixth of a diagnosis's simulation) and named no more effects
# right (withheld-effect bench, seeds 3, 5, 7, 11: 97 of 120 right and 2 false alarms of 19
# freed, 99 and 1 not; Haizhe Normal trials held out of calibration 68 of 76 none, was 62)
FREE_STATES = tuple(k for k in STATE_KEYS if k not in ('p', 'q', 'r'))
# every trial's gyro has a turn-on bias of its own (a file gives a typical one): fitted with
# every model, the nominal one included, on the rate channels the gap is over; a bias
# enters its channel alone and linearly, so its sensitivity is exact and costs no replay. A
# constant rate offset is no plant effect's signature (a constant moment changes the rates);
# an accelerometer bias is left at the file's: a constant force shows at once as one, so
# fitting it would hide buoyancy and thrust in the bias
NUISANCE = {'p': 'sensors.gyro.bias.0', 'q': 'sensors.gyro.bias.1',
            'r': 'sensors.gyro.bias.2'}


@dataclass
class Fit:
    """One candidate fitted on the training part: its effect parameters (dotted paths) at
    their nominal and fitted values, the vehicle document and vehicle they make (with the
    trial's fitted sensor biases), its cost, the training segments' free initial states and
    the residuals there (fitted channels)."""
    paths: list[str]
    nominal: np.ndarray
    estimate: np.ndarray
    doc: dict
    vehicle: VehicleParams
    cost: float
    S: np.ndarray
    e: np.ndarray
    identified: bool = False        # refined by ident.identify (one of the best few)


class LeastSquares:
    """Fixed-weight least squares of a replay over parameters (dotted paths) and the
    segments' free initial states, for many parameter sets at once.

    A state dict holds one fit: `cols` (indices into names), `theta` (their values), `S`
    (n_seg, n_free), `e` (residuals), `cost`, `lam` and `done`.
    """

    def __init__(self, replay: Replay, doc: dict, source: str, names: Sequence[str],
                 channels: Sequence[str], scale: dict):
        self.replay, self.source = replay, source
        self.names = list(names)
        self.theta0 = np.array([get_value(doc, n, source) for n in self.names])
        self.doc = set_values(doc, dict(zip(self.names, self.theta0)), source)
        self.prob = _Problem(self.doc, source, self.names, replay, None)
        self.sv = sv = _Solver(self.prob, True, {}, None, 1, 1e-3, 0.05, checks=False)
        self.channels = list(channels)
        self.set_weights({c: 1.0 / scale[c] ** 2 for c in channels})
        # the segment of each residual sample (every channel, the replay's flat layout)
        self.seg_of = np.concatenate([replay.index[c][0] for c in replay.channels])
        self.guess = sv.guess
        # the identification's weak prior on every free initial state
        self.prior = np.full(len(replay.free_states), 1.0 / STATE_PRIOR_STD ** 2)
        self.Jx: np.ndarray | None = None
        self._Jx_at: tuple | None = None          # (theta, S, Jx) of the last renewal

    def set_weights(self, weights: dict[str, float]) -> None:
        """Weights of the channels' squared residuals (others 0)."""
        sv = self.sv
        w_ch = np.array([weights.get(c, 0.0) for c in self.replay.channels])
        self.w = w_ch[sv.ch_fit]
        self.sw = np.sqrt(self.w)[sv.order]               # per fitted sample, segment order

    def noise_weights(self, e: np.ndarray) -> dict[str, float]:
        """1 / the residual variance of each channel (the output-error method's weights:
        the maximum-likelihood fit with the noise covariance at these residuals)."""
        r = self.replay
        out = {}
        for c in self.channels:
            v = e[r.slices[c]]
            out[c] = 1.0 / max(float(np.mean(v * v)), 1e-18)
        return out

    # ---- cost and evaluation -----------------------------------------------------------------

    def full(self, cols: Sequence[int], values: np.ndarray) -> np.ndarray:
        theta = self.theta0.copy()
        theta[list(cols)] = values
        return theta

    def cost(self, e: np.ndarray, S: np.ndarray) -> float:
        ef = e[self.sv.mask]
        return 0.5 * float(np.sum(self.w * ef * ef)) + \
            0.5 * float(np.sum(self.prior * (S - self.guess) ** 2))

    def evaluate(self, thetas: list[np.ndarray], Ss: list[np.ndarray]) -> list[tuple]:
        """(e, cost) of each (theta over all names, S) in one batch call; (None, inf) where
        the model cannot be built (a chord step past a loader bound: a negative lag) or
        diverges (then the others are evaluated one by one)."""
        loads = []
        for t in thetas:
            try:
                self.prob.params(t)
                loads.append(True)
            except (VehicleFileError, ParameterError):
                loads.append(False)
        if not all(loads):
            kept = [i for i, ok in enumerate(loads) if ok]
            done = self.evaluate([thetas[i] for i in kept], [Ss[i] for i in kept]) \
                if kept else []
            out = [(None, math.inf)] * len(thetas)
            for i, r in zip(kept, done):
                out[i] = r
            return out
        try:
            pred = self.prob.predict(thetas, Ss, fit_only=True)
        except SimulationError:
            if len(thetas) == 1:
                return [(None, math.inf)]
            return [self.evaluate([t], [S])[0] for t, S in zip(thetas, Ss)]
        out = []
        for p, S in zip(pred, Ss):
            e = self.prob.residual(p)
            out.append((e, self.cost(e, S)) if np.all(np.isfinite(e)) else (None, math.inf))
        return out

    def start(self, cols: Sequence[int] = (), theta: np.ndarray | None = None,
              S: np.ndarray | None = None, strict: bool = True) -> dict:
        """A state dict at theta (over cols; default their nominal values) and S; where the
        model diverges there, SimulationError (strict) or a dict of infinite cost."""
        cols = list(cols)
        theta = self.theta0[cols].copy() if theta is None else np.asarray(theta, float)
        S = self.guess if S is None else S
        e, cost = self.evaluate([self.full(cols, theta)], [S])[0]
        if e is None and strict:
            raise SimulationError('the model cannot replay the trial at its starting '
                                  'parameters')
        return {'cols': cols, 'theta': theta, 'S': S, 'e': e, 'cost': cost, 'lam': _LAMBDA0,
                'done': False}

    # ---- sensitivities -----------------------------------------------------------------------

    def state_sensitivities(self, s: dict) -> None:
        """Renew the free states' sensitivities (Jx) at a state dict's point. A segment's
        samples depend on its own initial states alone: the rows of the segments whose
        states have not moved since the last renewal (at the same parameters) are kept as
        they are, the others come from those segments' replays (the same numbers)."""
        sv = self.sv
        theta = self.full(s['cols'], s['theta'])
        at = self._Jx_at
        if at is not None and at[2] is self.Jx and np.array_equal(at[0], theta):
            moved = np.flatnonzero(np.any(s['S'] != at[1], axis=1))
            if len(moved) < sv.n_seg:
                self._segment_sensitivities(s, moved)
                self._Jx_at = (theta, s['S'].copy(), self.Jx)
                return
        sv.fit_theta = False              # the solver's finite differences, states only
        try:
            self.Jx = sv.jacobian(theta, s['S'], s['e'])[1]
        finally:
            sv.fit_theta = True
        self._Jx_at = (theta, s['S'].copy(), self.Jx)

    def _segment_sensitivities(self, s: dict, segments: np.ndarray) -> None:
        """state_sensitivities of some segments (_Solver.jacobian's differences)."""
        r, sv = self.replay, self.sv
        if len(segments) == 0:
            return
        theta = self.full(s['cols'], s['theta'])
        exact = sv.exact_states(theta)
        fd = [j for j in range(sv.n_free) if j not in exact]
        params = self.prob.params(theta)
        h = 1e-6
        frees = []
        for j in fd:
            S2 = s['S'].copy()
            S2[:, j] += h
            frees.append(S2)
        y0 = r.y - s['e']
        pred = r.predict([params] * len(fd), frees, fit_only=True, segments=segments, base=y0)
        dY = r.differences(pred, y0, sv.mask)
        rows = np.isin(self.seg_of[sv.mask], segments)
        Jx = self.Jx.copy()
        for i, j in enumerate(fd):
            Jx[rows, j] = dY[i, rows] / h
        self.Jx = Jx

    def parameter_sensitivities(self, cols: Sequence[int], s: dict) -> tuple:
        """(J (fitted samples, len(cols)), moves (bool per column)) by forward differences
        at a state dict's point, one batch call."""
        r, sv = self.replay, self.sv
        base = self.full(s['cols'], s['theta'])
        h = sv.steps(base)
        thetas = []
        for j in cols:
            t = base.copy()
            t[j] += h[j]
            try:
                self.prob.params(t)
            except (VehicleFileError, ParameterError):
                h[j] = -h[j]              # at a bound of the loader: backwards
                t[j] = base[j] + h[j]
            thetas.append(t)
        J = np.zeros((int(sv.mask.sum()), len(cols)))
        moves = np.zeros(len(cols), dtype=bool)
        if not thetas:
            return J, moves
        pred = self.prob.predict(thetas, [s['S']] * len(thetas), fit_only=True)
        dY = r.differences(pred, r.y - s['e'], sv.mask)
        ref = max(float(np.max(np.abs(r.y[sv.mask]))), 1e-12)
        for i, j in enumerate(cols):
            J[:, i] = dY[i] / h[j]
            moves[i] = float(np.max(np.abs(dY[i]))) > 1e-13 * ref
        return J, moves

    # ---- Levenberg-Marquardt through the Schur complement -------------------------------------

    def _linearise(self, Jt: np.ndarray, s: dict) -> tuple:
        """The parts of a chord step's normal equations that stay while the sensitivities
        do: (Bt, Bx, Att, Atx, Axx with the states' prior)."""
        sv = self.sv
        o, b = sv.order, sv.bounds
        Bx = s.get('Jx', self.Jx)[o] * self.sw[:, None]
        Bt = Jt[o] * self.sw[:, None]
        n_seg, n_free, n_t = sv.n_seg, Bx.shape[1], Bt.shape[1]
        Axx = np.empty((n_seg, n_free, n_free))
        Atx = np.empty((n_seg, n_t, n_free))
        for g in range(n_seg):
            X, T = Bx[b[g]:b[g + 1]], Bt[b[g]:b[g + 1]]
            Axx[g] = X.T @ X
            Atx[g] = T.T @ X
        k = np.arange(n_free)
        Axx[:, k, k] += self.prior
        return Bt, Bx, Bt.T @ Bt, Atx, Axx

    def _step(self, lin: tuple, s: dict) -> tuple[np.ndarray, np.ndarray]:
        """The Levenberg-Marquardt step of a state dict on its linearisation (_linearise)."""
        sv = self.sv
        o, b = sv.order, sv.bounds
        Bt, Bx, Att, Atx, Axx = lin
        ew = s['e'][sv.mask][o] * self.sw
        gx = np.empty((sv.n_seg, Bx.shape[1]))
        for g in range(sv.n_seg):
            gx[g] = Bx[b[g]:b[g + 1]].T @ ew[b[g]:b[g + 1]]
        gx -= self.prior * (s['S'] - self.guess)
        return sv.step((Att, Atx, Axx, Bt.T @ ew, gx), s['lam'])

    def _linear_cost(self, lin: tuple, s: dict, dt: np.ndarray, dx: np.ndarray) -> float:
        """The cost the linearisation predicts after a step (dt, dx) of a state dict."""
        sv = self.sv
        o, b = sv.order, sv.bounds
        Bt, Bx = lin[0], lin[1]
        r = s['e'][sv.mask][o] * self.sw - Bt @ dt
        for g in range(sv.n_seg):
            r[b[g]:b[g + 1]] -= Bx[b[g]:b[g + 1]] @ dx[g]
        return 0.5 * float(r @ r) + \
            0.5 * float(np.sum(self.prior * (s['S'] + dx - self.guess) ** 2))

    def promise(self, lin: tuple, s: dict) -> tuple[float, np.ndarray]:
        """(the training cost a state dict's linearisation (_linearise) predicts after its
        own Gauss-Newton step, undamped; the parameters that step leads to)."""
        dt, dx = self._step(lin, dict(s, lam=_LAMBDA_GN))
        return self._linear_cost(lin, s, dt, dx), s['theta'] + dt

    def iterate(self, states: list[dict], J: dict[int, np.ndarray] | None = None,
                iterations: int = CHORD_ITERATIONS, lin: dict[int, tuple] | None = None
                ) -> None:
        """Chord Levenberg-Marquardt steps of each state dict on the current sensitivities
        (Jx, and J[id] columns for its cols; none: states only), a step kept only where it
        lowers the cost; the state dicts are updated. `lin`: linearisations (_linearise) of
        state dicts by id, made already at their current point."""
        lin = dict(lin or {})               # the sensitivities stay: so do these parts
        for _ in range(iterations):
            tries = []
            for s in states:
                if s['done']:
                    continue
                if id(s) not in lin:
                    Jt = J[id(s)] if J else np.zeros((self.sv.mask.sum(), 0))
                    lin[id(s)] = self._linearise(Jt, s)
                try:
                    dt, dx = self._step(lin[id(s)], s)
                except np.linalg.LinAlgError:
                    s['done'] = True
                    continue
                # no parameter columns: the states alone move
                tries.append((s, s['theta'] + dt if J else s['theta'], s['S'] + dx))
            if not tries:
                return
            # each new theta with the states' step and without it: each segment keeps the
            # better of the two (a segment whose linearisation overshoots holds back no
            # other), the step is kept if the sum lowers the cost
            thetas = [self.full(s['cols'], th) for s, th, _ in tries]
            results = self.evaluate(thetas + thetas, [S for _, _, S in tries]
                                    + [s['S'] for s, _, _ in tries])
            n = len(tries)
            for i, (s, theta, S) in enumerate(tries):
                (e1, _), (e0, _) = results[i], results[n + i]
                e, S_new = self.merge(e1, S, e0, s['S'])
                cost = math.inf if e is None else self.cost(e, S_new)
                if cost < s['cost']:
                    drop = (s['cost'] - cost) / max(abs(s['cost']), 1e-12)
                    s.update(theta=theta, S=S_new, e=e, cost=cost,
                             lam=max(s['lam'] / 10, 1e-9))
                    s['done'] = drop < TOL
                else:
                    s['lam'] *= 10.0
                    s['done'] = s['lam'] > 1e4

    def merge(self, e1, S1, e0, S0):
        """Per segment the better of two (residual, states) at one theta."""
        if e1 is None or e0 is None:
            return (e1, S1) if e0 is None else (e0, S0)
        better = self.segment_costs(e1, S1) < self.segment_costs(e0, S0)
        rows = better[self.seg_of]
        return np.where(rows, e1, e0), np.where(better[:, None], S1, S0)

    def segment_costs(self, e: np.ndarray, S: np.ndarray) -> np.ndarray:
        """(n_seg,) each segment's part of the cost (its samples and its states' prior)."""
        sv = self.sv
        r = (e[sv.mask][sv.order] * self.sw) ** 2
        c = np.add.reduceat(r, np.minimum(sv.bounds[:-1], max(len(r) - 1, 0))) if len(r) \
            else np.zeros(sv.n_seg)
        c[np.diff(sv.bounds) == 0] = 0.0          # reduceat's value for an empty segment
        return 0.5 * c + 0.5 * np.sum(self.prior * (S - self.guess) ** 2, axis=1)

    def iterate_states(self, states: list[dict], iterations: int = CHORD_ITERATIONS) -> None:
        """Chord Levenberg-Marquardt steps on the free states alone (parameters fixed; a
        state dict may carry its vehicle as 'params'). The segments are independent then:
        each takes its own step and damping, kept where it lowers that segment's cost."""
        sv = self.sv
        o, b = sv.order, sv.bounds
        Bx = self.Jx[o] * self.sw[:, None]
        n_free = Bx.shape[1]
        A = np.stack([Bx[b[g]:b[g + 1]].T @ Bx[b[g]:b[g + 1]] for g in range(sv.n_seg)])
        k = np.arange(n_free)
        A[:, k, k] += self.prior
        for s in states:
            s.setdefault('lam_seg', np.full(sv.n_seg, _LAMBDA0))
            s.setdefault('seg_cost', self.segment_costs(s['e'], s['S']))
        for _ in range(iterations):
            live = [s for s in states if not s['done']]
            if not live:
                return
            tries = []
            for s in live:
                ew = s['e'][sv.mask][o] * self.sw
                gx = np.stack([Bx[b[g]:b[g + 1]].T @ ew[b[g]:b[g + 1]]
                               for g in range(sv.n_seg)])
                gx -= self.prior * (s['S'] - self.guess)
                Al = A.copy()
                Al[:, k, k] *= 1.0 + s['lam_seg'][:, None]
                try:
                    dx = np.linalg.solve(Al, gx[..., None])[..., 0]
                except np.linalg.LinAlgError:
                    s['done'] = True
                    continue
                if 'seg_live' in s:
                    dx[~s['seg_live']] = 0.0
                tries.append((s, s['S'] + dx))
            if not tries:
                return
            params = [s.get('params') or self.prob.params(self.full(s['cols'], s['theta']))
                      for s, _ in tries]
            # one state dict whose converged segments are frozen (fit_states): only the
            # others are replayed, the frozen ones keep their samples
            live_only = len(tries) == 1 and not np.all(tries[0][0].get('seg_live', True))
            try:
                if live_only:
                    s0 = tries[0][0]
                    pred = self.replay.predict(params, [tries[0][1]], fit_only=True,
                                               segments=np.flatnonzero(s0['seg_live']),
                                               base=self.replay.y - s0['e'])
                else:
                    pred = self.replay.predict(params, [S for _, S in tries], fit_only=True)
            except SimulationError:
                pred = [None] * len(tries)
            for (s, S), p in zip(tries, pred):
                e = None if p is None else self.prob.residual(p)
                if e is None or not np.all(np.isfinite(e)):
                    s['lam_seg'] *= 10.0
                    s['done'] = bool(np.all(s['lam_seg'] > 1e4))
                    continue
                seg = self.segment_costs(e, S)
                better = seg < s['seg_cost']
                # the kept segments' states and residual samples; the others keep theirs
                S_new = np.where(better[:, None], S, s['S'])
                rows = better[self.seg_of]
                e_new = s['e'].copy()
                e_new[rows] = e[rows]
                drop = float(np.sum(s['seg_cost'] - np.where(better, seg, s['seg_cost'])))
                s['seg_cost'] = np.where(better, seg, s['seg_cost'])
                s['lam_seg'] = np.where(better, np.maximum(s['lam_seg'] / 10, 1e-9),
                                        s['lam_seg'] * 10.0)
                s.update(S=S_new, e=e_new, cost=self.cost(e_new, S_new))
                s['done'] = drop < TOL * max(abs(s['cost']), 1e-12) or \
                    bool(np.all(s['lam_seg'] > 1e4))

    def fit_states(self, s: dict, iterations: int = STATE_ITERATIONS) -> None:
        """Gauss-Newton on the free states of one state dict with fresh sensitivities at
        every iteration, to convergence (from the measured guess the problem is far from
        linear); the last sensitivities stay for the chord steps that follow. Segments are
        independent here: each stops once converged while the others go on."""
        n_seg = self.sv.n_seg
        s['seg_live'] = np.ones(n_seg, dtype=bool)
        s['seg_cost'] = self.segment_costs(s['e'], s['S'])     # iterate_states keeps it
        for _ in range(iterations):
            before, seg_before = s['cost'], s['seg_cost']
            self.state_sensitivities(s)
            s['done'] = False
            self.iterate_states([s], iterations=2)
            if (before - s['cost']) < TOL * max(abs(before), 1e-12):
                break
            # a segment whose step lowers the cost by less than its share of the tolerance
            # (or whose damping has run out) has converged: its states, and so its
            # sensitivities, stay, and it is not replayed again
            drop = seg_before - s['seg_cost']
            s['seg_live'] &= ~(((drop > 0) & (drop < TOL * abs(before) / n_seg))
                               | (s['lam_seg'] > 1e4))
            if not s['seg_live'].any():
                break
        s['done'] = False
        for k in ('lam_seg', 'seg_cost', 'seg_live'):
            s.pop(k, None)

    def residuals(self, params: Sequence[VehicleParams], Ss: Sequence[np.ndarray]) -> list:
        """Residuals of every channel of each vehicle at its initial states (one batch);
        None for a vehicle whose replay diverges from them (the others are then replayed
        one by one)."""
        try:
            pred = self.replay.predict(list(params), list(Ss))
        except SimulationError:
            if len(params) == 1:
                return [None]
            return [self.residuals([p], [S])[0] for p, S in zip(params, Ss)]
        return [self.prob.residual(p) for p in pred]

    def fit_vehicles(self, params: Sequence[VehicleParams], S0: np.ndarray,
                     iterations: int = CHORD_ITERATIONS) -> tuple[list, list]:
        """The free states fitted for each vehicle (names empty: no parameter) by chord
        steps from S0: (residuals of every channel, S) per vehicle."""
        pred = self.replay.predict(list(params), [S0] * len(params), fit_only=True)
        states = []
        for v, p in zip(params, pred):
            e = self.prob.residual(p)
            states.append({'cols': [], 'theta': np.zeros(0), 'S': S0, 'e': e, 'params': v,
                           'cost': self.cost(e, S0), 'done': False})
        self.iterate_states(states, iterations)
        Ss = [s['S'] for s in states]
        return self.residuals(params, Ss), Ss


class Screen(LeastSquares):
    """The training problem, fitted at the nominal model and linearised there for every
    effect parameter (`paths`).

    Building it fits the nominal model: the training segments' free initial states, then
    those and the sensor biases (NUISANCE) together (`nominal`). The effect parameters'
    sensitivities are then computed at that fit, once.
    """

    def __init__(self, doc: dict, source: str, train: Sequence[Trial], paths: Sequence[str],
                 channels: Sequence[str], scale: dict, segment: float,
                 params: VehicleParams):
        nuisance = [NUISANCE[c] for c in channels if c in NUISANCE]
        names = check_parameters(doc, nuisance + list(paths), source)
        free = _useful_states(FREE_STATES, params, names, channels)
        replay = Replay(list(train), segment, free, fit_channels=channels,
                        deep_below=deep_below(params))
        super().__init__(replay, doc, source, names, channels, scale)
        self.n_b = n_b = len(nuisance)
        self.train, self.segment = list(train), segment
        guess = replay.chain_guess(self.prob.params(self.theta0), self.guess)
        s = self.start(list(range(n_b)), S=guess)
        self.fit_states(s)
        # then the maximum-likelihood weights at that fit (the output-error method's noise
        # estimate): the channels weighed by their precision, as identification weighs them
        self.set_weights(self.noise_weights(s['e']))
        s = self.start(s['cols'], s['theta'], S=s['S'])
        self.fit_states(s)
        if n_b:
            J = self.nuisance_sensitivities()
            self.iterate([s], {id(s): J})
            s['done'] = False
        # the biases stay at this fit for every candidate: a candidate then differs from the
        # nominal model by its effect alone (refitting them with it would credit the
        # effect with whatever a better bias fit gains)
        self.theta0[:n_b] = s['theta']
        self.nominal = s
        cols = list(range(n_b, len(self.names)))
        J, moves = self.parameter_sensitivities(cols, s)
        self.J = np.zeros((J.shape[0], len(self.names)))
        self.J[:, :n_b] = self.nuisance_sensitivities()
        self.J[:, cols] = J
        self.moves = np.ones(len(self.names), dtype=bool)
        self.moves[cols] = moves

    def nuisance_sensitivities(self) -> np.ndarray:
        """d(model channel)/d(bias): 1 on the samples of the bias's channel."""
        sv, r = self.sv, self.replay
        J = np.zeros((int(sv.mask.sum()), self.n_b))
        by_path = {v: c for c, v in NUISANCE.items()}
        for j in range(self.n_b):
            J[:, j] = sv.ch_fit == r.channels.index(by_path[self.names[j]])
        return J

    def candidate(self, paths: Sequence[str]) -> dict | str:
        """A state dict of a candidate (its effect paths), starting at the nominal fit; or
        why it cannot be fitted."""
        cols = [self.names.index(p) for p in paths]
        idle = [self.names[c] for c in cols if not self.moves[c]]
        if idle:
            return f'{", ".join(idle)}: changes none of the fitted channels'
        nom = self.nominal
        return {'cols': cols, 'theta': self.theta0[cols].copy(), 'S': nom['S'],
                'e': nom['e'], 'cost': nom['cost'], 'lam': _LAMBDA0, 'done': False}

    def fitted_doc(self, s: dict) -> dict:
        """The vehicle document at a state dict's parameters (the biases at the nominal
        fit's)."""
        theta = self.full(s['cols'], s['theta'])
        return set_values(self.doc, dict(zip(self.names, (float(v) for v in theta))),
                          self.source)

    def refine(self, s: dict) -> str | None:
        """Identify a candidate's parameters on the training trials by the step-3
        output-error method (ident.identify), from its chord fit, with the training
        segments' states it fitted with its estimate (only the plots' corrected training
        replay uses them: the candidates are scored on the held-out part, whose states
        are fitted there). Returns why not, if it cannot be identified."""
        names = [self.names[c] for c in s['cols']]
        start = self.fitted_doc(s)
        try:
            res = identify(start, self.train, names, source=self.source,
                           segment_length=self.segment, channels=self.channels,
                           max_iterations=REFINE_ITERATIONS, free_states=FREE_STATES,
                           report=False)
        except IdentificationError as err:
            return str(err)
        # from the states the identification fitted with its estimate: the nominal fit's
        # can sit in a basin the estimate's trajectory has left (a CG 2.7 mm lower, BG more
        # than doubled, on a surge: training cost 7782 from the nominal's states, 539 from
        # the measured guess, the nominal model 1650)
        S = res.states if res.states is not None and res.states.shape == s['S'].shape \
            else s['S']
        t = self.start(s['cols'], res.estimate, S=S, strict=False)
        if t['e'] is None:
            return 'its identified model cannot replay the training trials'
        s.update(theta=t['theta'], S=t['S'], e=t['e'], cost=t['cost'], identified=True)
        return None

    def result(self, paths: Sequence[str], s: dict) -> Fit:
        """The Fit of a candidate's state dict (ValueError if its vehicle does not load)."""
        d = self.fitted_doc(s)
        k = [i for i, c in enumerate(s['cols']) if c >= self.n_b]
        cols = [s['cols'][i] for i in k]
        return Fit(list(paths), self.theta0[cols].copy(), np.asarray(s['theta'])[k], d,
                   vehicle_from_dict(d, self.source), s['cost'], s['S'], s['e'],
                   s.get('identified', False))

    def nominal_fit(self) -> Fit:
        """The nominal model with the trial's sensor biases fitted."""
        return self.result([], {**self.nominal, 'cols': [], 'theta': np.zeros(0)})


def _refine_promising(sc: Screen, rest: list[tuple[dict, tuple]], best: float) -> None:
    """Identify also the PROMISING candidates, among those not refined (each with its
    Screen.promise from the nominal fit), whose linear model promises the lowest training
    cost, lower than `best`: the best chord fit's cost once identified (the best chord
    cost itself instead: 218 of 240 withheld cases right, not 221). An effect far from its
    nominal value (an added mass doubled, a CG 2.7 mm lower) moves the segments' states
    with it, which the nominal fit's state sensitivities do not follow, so its chord stops
    short while the linear model points the way.

    Each starts where that step leads and is kept only where its identified fit's training
    cost beats its chord fit's. (Kept whatever that cost, letting the held-out part judge,
    2 more of the 120 withheld cases of seeds 13-23 came out right but one Haizhe Normal
    trial fewer `none`: not so.)"""
    def loads(s: dict, theta: np.ndarray) -> bool:      # not past a loader bound (drag < 0)
        try:
            sc.prob.params(sc.full(s['cols'], theta))
        except (VehicleFileError, ParameterError):
            return False
        return True
    promising = [(s, p) for s, p in rest if p[0] < best and loads(s, p[1])]
    for s, (_, theta) in sorted(promising, key=lambda sp: sp[1][0])[:PROMISING]:
        trial = dict(s, theta=np.asarray(theta, dtype=float))
        if sc.refine(trial) is None and trial['cost'] < s['cost']:
            s.update(trial)


def fit_candidates(sc: Screen, candidates: Sequence[list[str]],
                   refine: int = REFINE) -> tuple[list[Fit | None], list[str]]:
    """Fit every candidate (a list of effect parameter paths each, all among the Screen's)
    on its training trials: a Fit per candidate (None where it cannot be fitted) and notes
    on those left out; the `refine` best by training cost are identified from there."""
    notes: list[str] = []
    states: list[dict | None] = []
    for paths in candidates:
        s = sc.candidate(paths)
        if isinstance(s, str):
            notes.append(s)
            states.append(None)
        else:
            states.append(s)
    live = [s for s in states if s is not None]
    J = {id(s): sc.J[:, s['cols']] for s in live}
    lin = {id(s): sc._linearise(J[id(s)], s) for s in live}
    # where each one's linear model leads from the nominal fit, for _refine_promising
    promises = {id(s): sc.promise(lin[id(s)], s) for s in live} if len(live) > refine else {}
    sc.iterate(live, J, lin=lin)
    ranked = sorted(((s, p) for s, p in zip(states, candidates) if s is not None),
                    key=lambda sp: sp[0]['cost'])
    for s, paths in ranked[:refine]:
        why = sc.refine(s)
        if why:
            notes.append(f'{", ".join(paths)}: not identified ({why})')
    # the threshold: the best chord candidate's cost after its identification
    _refine_promising(sc, [(s, promises[id(s)]) for s, _ in ranked[refine:]],
                      ranked[0][0]['cost'] if ranked else math.inf)
    fits: list[Fit | None] = []
    for paths, s in zip(candidates, states):
        if s is None:
            fits.append(None)
            continue
        try:
            fits.append(sc.result(paths, s))
        except ValueError as err:
            notes.append(f'{", ".join(paths)}: {err}')
            fits.append(None)
    return fits, notes
