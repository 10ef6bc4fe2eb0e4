"""Output-error identification, maximum likelihood with the output noise estimated (thesis 4.1).

The model replays the logged commands (multiple shooting: lancelet_ros.ident.replay); the
residuals e = y_measured - y_model of every fitted channel of every training trial are taken
as white Gaussian noise with a diagonal covariance R, one variance per channel. The standard
iteration (Maine and Iliff's output-error method) alternates

    R = diag of the residual covariance per channel, at the current parameters;
    a Levenberg-Marquardt step on the residuals weighted by R^-1/2,

which minimises the negative log-likelihood with R concentrated out,
L(theta) = 1/2 sum_c N_c ln(mean_k e_ck^2) (+ 1/2 |prior residuals|^2); a step is kept only
if it lowers L. The unknowns are the parameters theta (dotted paths into the vehicle file,
lancelet_ros.ident.parameters) and the free initial states of each segment. Sensitivities are
forward differences: every perturbed copy of an iteration, with every segment, is one row of
a single Batch.simulate call. Stopping: the step changes L by less than `tol_cost` or moves
no parameter by more than `tol_step` of its standard error; at most `max_iterations`.

Cramer-Rao standard errors come from the Fisher information J^T R^-1 J (+ prior) at the
optimum, with the segments' free initial states marginalised out (the full inverse).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.errors import InputError
from lancelet_ros.ident.observe import STATE_KEYS, WRAPPED, wrap
from lancelet_ros.ident.parameters import (
    ParameterError,
    ValueSetter,
    check_parameters,
    get_value,
    set_values,
)
from lancelet_ros.ident.replay import (
    DEFAULT_SEGMENT,
    Replay,
    Trial,
    deep_below,
    prepare_trial,
)
from lancelet_ros.model.params import VehicleFileError, VehicleParams, vehicle_from_dict
from lancelet_ros.model.vehicle import SimulationError
from lancelet_ros.trials.trial_csv import TrialLog

CORRELATION_WARNING = 0.95
# the nominal model's fit (a report figure): chord iterations from the identified states
NOMINAL_ITERATIONS = 8
CHORD_BELOW = 2.0            # standard errors: a step this short is followed by a chord step
WARM_SEGMENTS = 4            # segments of the warm start (every k-th of a long problem)
WARM_TOL_STEP = 1.0          # its standard errors: it only has to bring the full fit near
STATE_PRIOR_STD = 1.0        # m, rad, m/s, rad/s: weak prior on free initial states
_NOISE_FLOOR = 1e-9          # channel units: a noise-free channel keeps a finite weight


class IdentificationError(InputError):
    """A fit that cannot be made: a parameter the trials do not identify (names it, and
    why), or a model that cannot replay the trials."""


@dataclass
class IdentResult:
    """Estimates with Cramer-Rao standard errors and the fit they give (see to_json)."""
    names: list[str]
    nominal: np.ndarray
    estimate: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    fit: dict[str, dict[str, float]]
    validation: dict[str, dict[str, float]]
    warnings: list[str]
    converged: bool
    iterations: int
    noise_std: dict[str, float] = field(default_factory=dict)
    fit_warnings: list[str] = field(default_factory=list)    # the fit's (not the logs')
    # kernel work: log intervals replayed over all batch calls / those of the training trials
    replays: float = 0.0
    history: list[dict] = field(default_factory=list)
    doc: dict | None = None                   # the vehicle document with the estimates in
    vehicle: VehicleParams | None = None
    method: str = 'output-error'
    seconds: float = 0.0
    # per trial {channel: (t, measured, nominal, identified)} for plots
    traces: list[dict] = field(default_factory=list)
    validation_traces: list[dict] = field(default_factory=list)
    trial_names: list[str] = field(default_factory=list)
    validation_names: list[str] = field(default_factory=list)
    # (segments, free states) the training segments' initial states fitted with the estimate
    states: np.ndarray | None = None

    def values(self) -> dict[str, float]:
        return dict(zip(self.names, (float(v) for v in self.estimate)))

    def to_json(self) -> dict:
        """The result.json document (the keys of issue 8)."""
        return {
            'params': {n: {'nominal': float(a), 'estimate': float(b), 'stderr': float(s)}
                       for n, a, b, s in zip(self.names, self.nominal, self.estimate,
                                             self.stderr)},
            'correlation': {'names': list(self.names),
                            'matrix': [[float(v) for v in row] for row in self.correlation]},
            'fit': self.fit,
            'validation': self.validation,
            'warnings': list(self.warnings),
            'converged': bool(self.converged),
            'iterations': int(self.iterations),
        }


Progress = Callable[[dict], None]


class _Problem:
    """Residuals and sensitivities of one set of trials for parameter vectors theta."""

    def __init__(self, doc: dict, source: str, names: list[str], replay: Replay,
                 prior: Mapping[str, tuple[float, float]] | None):
        self.doc, self.source, self.names, self.replay = doc, source, names, replay
        self._setter = ValueSetter(doc, names, source)
        # the document the setter's share their unchanged sections with, loaded: what a
        # parameter set leaves alone is not loaded again (vehicle_from_dict's `like`)
        self._like: tuple[dict, VehicleParams] | None = None
        self._params: dict[tuple, VehicleParams] = {}
        self.prior = dict(prior or {})
        self.n_runs = 0

    def params(self, theta: np.ndarray) -> VehicleParams:
        key = tuple(float(v) for v in theta)
        if key not in self._params:
            if len(self._params) > 256:
                self._params.clear()
            if self._like is None:
                base = self._setter.base
                self._like = (base, vehicle_from_dict(base, self.source))
            self._params[key] = vehicle_from_dict(self._setter(key), self.source, self._like)
        return self._params[key]

    def predict(self, thetas: Sequence[np.ndarray], frees: Sequence[np.ndarray],
                fit_only: bool = False) -> np.ndarray:
        self.n_runs += len(thetas)
        return self.replay.predict([self.params(t) for t in thetas], list(frees), fit_only)

    def residual(self, pred: np.ndarray) -> np.ndarray:
        e = self.replay.y - pred
        w = self.replay.wrapped
        e[w] = wrap(e[w])
        return e


def _channel_stats(e: np.ndarray, channel_of: np.ndarray, n_ch: int):
    """(variance per channel with a floor, count per channel)."""
    n = np.bincount(channel_of, minlength=n_ch).astype(float)
    ss = np.bincount(channel_of, weights=e * e, minlength=n_ch)
    var = np.maximum(ss / np.maximum(n, 1.0), _NOISE_FLOOR ** 2)
    return var, n


class _Solver:
    """Levenberg-Marquardt over theta (where `fit_theta`) and the free initial states.

    The normal equations have the block-arrow shape of multiple shooting: a segment's free
    initial states act on its own samples only, so A_xx is block diagonal and theta is solved
    through the Schur complement (the information about theta with the states unknown).
    """

    def __init__(self, prob: _Problem, fit_theta: bool, theta_prior: dict[int, tuple],
                 progress: Progress | None, max_iterations: int, tol_cost: float,
                 tol_step: float, checks: bool = True):
        self.prob, self.fit_theta = prob, fit_theta
        self.checks = checks
        self.theta_prior = theta_prior if fit_theta else {}
        self.progress = progress
        self.max_iterations, self.tol_cost, self.tol_step = max_iterations, tol_cost, tol_step
        r = prob.replay
        self.n_ch = len(r.channels)
        self.n_seg, self.n_free = r.n_seg, len(r.free_states)
        self.guess = r.free_guess()
        self.mask = r.fit_mask
        self.ch_fit = r.channel_of[self.mask]
        seg_of = np.concatenate([r.index[c][0] for c in r.channels])[self.mask]
        self.order = np.argsort(seg_of, kind='stable')
        self.bounds = np.concatenate([[0], np.cumsum(np.bincount(seg_of,
                                                                 minlength=self.n_seg))])
        # a deep segment's initial depth offsets its depth samples and nothing else
        self.analytic_depth = 'depth' in r.free_states and bool(np.all(r.deep))
        self.depth_rows = self._rows_of('depth')
        self.yaw_rows = self._rows_of('yaw')

    def _rows_of(self, channel: str) -> np.ndarray:
        r = self.prob.replay
        return (self.ch_fit == r.channels.index(channel)).astype(float) \
            if channel in r.channels else np.zeros(len(self.ch_fit))

    def exact_states(self, theta) -> dict[int, np.ndarray]:
        """{free state index: its sensitivity column} where it is known without a replay:
        a deep segment's initial depth offsets its depth samples alone, and with no water
        current the dynamics are the same in every heading, so a segment's initial yaw
        offsets its yaw samples alone (a turn about the vertical: the other channels, body
        rates and accelerations, depth and tilt, do not see it)."""
        free = self.prob.replay.free_states
        out = {}
        if self.analytic_depth:
            out[free.index('depth')] = self.depth_rows
        if 'yaw' in free and not np.any(self.prob.params(theta).environment.current):
            out[free.index('yaw')] = self.yaw_rows
        return out

    # ---- cost -------------------------------------------------------------------------------

    def variance(self, e):
        return _channel_stats(e[self.mask], self.ch_fit, self.n_ch)

    def cost(self, e, theta, S) -> float:
        var, n = self.variance(e)
        c = 0.5 * float(np.sum(n * np.log(var)))
        c += 0.5 * float(np.sum((S - self.guess) ** 2)) / STATE_PRIOR_STD ** 2
        for j, (m, s) in self.theta_prior.items():
            c += 0.5 * ((theta[j] - m) / s) ** 2
        return c

    def evaluate(self, theta, S):
        try:
            pred = self.prob.predict([theta], [S], fit_only=True)[0]
        except (SimulationError, VehicleFileError, ParameterError):
            return None, math.inf
        e = self.prob.residual(pred)
        if not np.all(np.isfinite(e)):
            return None, math.inf
        return e, self.cost(e, theta, S)

    # ---- sensitivities ----------------------------------------------------------------------

    @staticmethod
    def steps(theta) -> np.ndarray:
        return np.where(np.abs(theta) > 1e-6, 1e-5 * np.abs(theta), 1e-7)

    def jacobian(self, theta, S, e0, states: bool = True):
        """(J_theta (M, n_theta), J_x (M, n_free) or None) on the fitted samples: J_x[k, j] is
        the sensitivity to free state j of sample k's own segment (`states`: compute it)."""
        r = self.prob.replay
        thetas, frees = [], []
        h_t = self.steps(theta)
        n_t = len(theta) if self.fit_theta else 0
        for j in range(n_t):
            t = theta.copy()
            t[j] += h_t[j]
            try:
                self.prob.params(t)
            except (VehicleFileError, ParameterError):
                # at a bound of the loader (a damping term at 0 must stay <= 0): backwards
                h_t[j] = -h_t[j]
                t[j] = theta[j] + h_t[j]
            thetas.append(t)
            frees.append(S)
        h_s = 1e-6
        exact = self.exact_states(theta) if states else {}
        fd_states = [j for j in range(self.n_free) if j not in exact] if states else []
        for j in fd_states:
            S2 = S.copy()
            S2[:, j] += h_s
            thetas.append(theta)
            frees.append(S2)
        dY = np.zeros((0, int(self.mask.sum())))
        if thetas:
            try:
                pred = self.prob.predict(thetas, frees, fit_only=True)
            except SimulationError as err:
                raise IdentificationError('a finite-difference copy of the model diverged: '
                                          f'{err}') from None
            # residuals e = y - y_model: y - e0 is the model's output
            dY = r.differences(pred, r.y - e0, self.mask)
        Jt = (dY[:n_t] / h_t[:n_t, None]).T
        if not states:
            return Jt, None, dY[:n_t]
        Jx = np.zeros((dY.shape[1], self.n_free))
        for i, j in enumerate(fd_states):
            Jx[:, j] = dY[n_t + i] / h_s
        for j, column in exact.items():
            Jx[:, j] = column
        return Jt, Jx, dY[:n_t]

    def normal_equations(self, Jt, Jx, e, var, theta, S):
        """Blocks of A = J^T W J + priors and g = J^T W e - d(prior cost): (Att, Atx (n_seg,
        n_t, n_free), Axx (n_seg, n_free, n_free), gt, gx (n_seg, n_free))."""
        sw = 1.0 / np.sqrt(var[self.ch_fit])
        o = self.order
        Bt = (Jt * sw[:, None])[o]
        Bx = (Jx * sw[:, None])[o]
        ew = (e[self.mask] * sw)[o]
        n_t = Jt.shape[1]
        Att = Bt.T @ Bt
        gt = Bt.T @ ew
        Atx = np.empty((self.n_seg, n_t, self.n_free))
        Axx = np.empty((self.n_seg, self.n_free, self.n_free))
        gx = np.empty((self.n_seg, self.n_free))
        for g in range(self.n_seg):
            sl = slice(self.bounds[g], self.bounds[g + 1])
            X = Bx[sl]
            Atx[g] = Bt[sl].T @ X
            Axx[g] = X.T @ X
            gx[g] = X.T @ ew[sl]
        k = np.arange(self.n_free)
        Axx[:, k, k] += 1.0 / STATE_PRIOR_STD ** 2
        gx -= (S - self.guess) / STATE_PRIOR_STD ** 2
        for j, (m, s) in self.theta_prior.items():
            Att[j, j] += 1.0 / s ** 2
            gt[j] -= (theta[j] - m) / s ** 2
        return Att, Atx, Axx, gt, gx

    @staticmethod
    def step(blocks, lam: float):
        """Marquardt step (A + lam diag(A)) dz = g through the Schur complement."""
        Att, Atx, Axx, gt, gx = blocks
        k = np.arange(Axx.shape[1])
        Axl = Axx.copy()
        Axl[:, k, k] *= 1.0 + lam
        yx = np.linalg.solve(Axl, gx[..., None])[..., 0]
        n_t = Att.shape[0]
        if n_t == 0:
            return np.zeros(0), yx
        Y = np.linalg.solve(Axl, np.transpose(Atx, (0, 2, 1)))       # A_xx^-1 A_xt
        T = Att + lam * np.diag(np.diag(Att)) - np.einsum('gtf,gfn->tn', Atx, Y)
        rhs = gt - np.einsum('gtf,gf->t', Atx, yx)
        dt = np.linalg.solve(T, rhs)
        return dt, yx - np.einsum('gfn,n->gf', Y, dt)

    @staticmethod
    def information(blocks) -> np.ndarray:
        """The information about theta with the free states unknown (Schur complement)."""
        Att, Atx, Axx, _gt, _gx = blocks
        if Att.shape[0] == 0:
            return Att
        Y = np.linalg.solve(Axx, np.transpose(Atx, (0, 2, 1)))
        return Att - np.einsum('gtf,gfn->tn', Atx, Y)

    # ---- the iteration ----------------------------------------------------------------------

    def solve(self, theta: np.ndarray, S: np.ndarray, Jx: np.ndarray | None = None,
              chord: bool = False):
        """Iterate from (theta, S); returns (theta, S, e, var, information about theta,
        converged, iterations, history, Jx).

        Sensitivities by finite differences at every iteration, except that after a step of
        less than CHORD_BELOW standard errors the next one first reuses them (a chord
        step, one run): if it is below tol_step the fit has converged, with sensitivities
        from within a couple of standard errors of the optimum for the information; if not,
        finite differences again. Given Jx (states only,
        fit_theta False), the state sensitivities are taken as they are and each iteration
        costs only its trial steps: for the fit at nominal parameters next to a converged
        one (a chord method; each step is still kept only if it lowers the cost); `chord`:
        the same from the sensitivities of the first iteration."""
        e, cost = self.evaluate(theta, S)
        if e is None:
            raise IdentificationError('the model cannot replay the trials at the starting '
                                      'parameters (the simulation diverges)')
        fixed_x = Jx is not None and not self.fit_theta
        lam = 1e-4
        history: list[dict] = []
        converged = False
        it = 0
        Jt = np.zeros((int(self.mask.sum()), 0))
        reuse = False
        while it < self.max_iterations:
            it += 1
            var, _ = self.variance(e)
            trying_chord = reuse
            reuse = False
            if not fixed_x and not trying_chord:
                Jt, Jx, dY = self.jacobian(theta, S, e)
                if it == 1 and self.fit_theta and self.checks:
                    self.check_sensitivity(dY)
                fixed_x = chord and not self.fit_theta
            blocks = self.normal_equations(Jt, Jx, e, var, theta, S)
            if it == 1 and self.fit_theta and self.checks:
                self.check_singular(self.information(blocks))
            accepted = False
            while lam < 1e10:
                try:
                    dt, dx = self.step(blocks, lam)
                except np.linalg.LinAlgError:
                    lam *= 10.0
                    continue
                theta_try = theta + dt if len(dt) else theta
                S_try = S + dx
                e_try, cost_try = self.evaluate(theta_try, S_try)
                if cost_try < cost:
                    accepted = True
                    break
                lam *= 10.0
            if not accepted and trying_chord:
                it -= 1                       # the old sensitivities do not help: renew them
                continue
            if not accepted:
                converged = True              # no step lowers the cost: at the optimum
                history.append({'iteration': it, 'cost': cost, 'step': 0.0, 'lambda': lam})
                self._report(history[-1])
                break
            sig_t, sig_x = self.standard_errors(blocks)
            rel = np.abs(dt) / sig_t if len(dt) else np.abs(dx) / sig_x
            step = float(np.max(rel, initial=0.0))
            drop = cost - cost_try
            theta, S, e, cost = theta_try, S_try, e_try, cost_try
            lam = max(lam / 10.0, 1e-9)
            history.append({'iteration': it, 'cost': cost, 'step': step, 'lambda': lam})
            self._report(history[-1])
            if drop < self.tol_cost or step < self.tol_step:
                converged = True
                break
            reuse = self.fit_theta and not trying_chord and step < CHORD_BELOW
        # the information at the optimum: the last sensitivities (the last step moved no
        # parameter by more than tol_step of its standard error), the noise at the optimum
        var, _ = self.variance(e)
        blocks = self.normal_equations(Jt, Jx, e, var, theta, S)
        return theta, S, e, var, self.information(blocks), converged, it, history, Jx

    def standard_errors(self, blocks) -> tuple[np.ndarray, np.ndarray]:
        """(sigma_theta, sigma_x (n_seg, n_free)) of the current normal equations."""
        try:
            F = self.information(blocks)
            sig_t = np.sqrt(np.maximum(np.diag(np.linalg.inv(F)), 1e-300)) if len(F) else \
                np.zeros(0)
        except np.linalg.LinAlgError:
            sig_t = np.full(blocks[0].shape[0], np.inf)
        sig_x = np.sqrt(np.maximum(np.diagonal(np.linalg.inv(blocks[2]), axis1=1, axis2=2),
                                   1e-300))
        return sig_t, sig_x

    def _report(self, h: dict) -> None:
        if self.progress is not None:
            self.progress(h)

    # ---- identifiability --------------------------------------------------------------------

    def check_sensitivity(self, dY: np.ndarray) -> None:
        y = self.prob.replay.y[self.mask]
        scale = max(float(np.max(np.abs(y))), 1e-12)
        for j, name in enumerate(self.prob.names):
            if float(np.max(np.abs(dY[j]))) <= 1e-13 * scale:
                raise IdentificationError(
                    f'parameter `{name}` is not identifiable from these trials: changing it '
                    'changes none of the fitted channels '
                    f'({", ".join(self.prob.replay.fit_channels)}) - e.g. a thruster that '
                    'never runs, or a term of a motion the trials do not contain; leave it '
                    'out of --params')

    def check_singular(self, F: np.ndarray) -> None:
        """Raise if the information about theta (states marginalised) is singular."""
        d = np.sqrt(np.maximum(np.diag(F), 1e-300))
        C = F / np.outer(d, d)
        w, V = np.linalg.eigh(C)
        if w[0] < 1e-10 * max(w[-1], 1e-300):
            v = V[:, 0]
            big = np.argsort(-np.abs(v))
            names = [self.prob.names[i] for i in big if abs(v[i]) > 0.2][:4]
            raise IdentificationError(
                'parameters ' + ', '.join(f'`{n}`' for n in names) + ' are not identifiable '
                'together from these trials: one combination of them changes nothing in the '
                f'fitted channels (singular information, eigenvalue {w[0]:.2g}); fix one of '
                'them, give a --prior, or add a trial that excites them differently')


def _nrms(replay: Replay, e: np.ndarray) -> dict[str, float]:
    """NRMS per channel: RMS error / RMS of the measured deviation from the trial's start."""
    out = {}
    start = 0
    for c in replay.channels:
        gi, _ki = replay.index[c]
        n = len(gi)
        ec = e[start:start + n]
        yc = replay.y[start:start + n]
        y0 = np.array([replay.trials[replay.segs[g].trial].y[c][0] for g in gi])
        dev = yc - y0
        if c in WRAPPED:
            dev = wrap(dev)
        den = math.sqrt(float(np.mean(dev * dev)))
        out[c] = math.sqrt(float(np.mean(ec * ec))) / den if den > 0 else math.inf
        start += n
    return out


def _traces(replay: Replay, measured, nominal, identified) -> list[dict]:
    m, a, b = (replay.split(v) for v in (measured, nominal, identified))
    return [{c: (m[i][c][0], m[i][c][1], a[i][c][1], b[i][c][1]) for c in m[i]}
            for i in range(len(replay.trials))]


def _as_trials(logs, actuators) -> list[Trial]:
    out = []
    for log in logs:
        if isinstance(log, Trial):
            out.append(log)
        elif isinstance(log, TrialLog):
            out.append(prepare_trial(log, actuators))
        else:
            raise TypeError(f'a trial must be a TrialLog or a Trial, got {type(log).__name__}')
    return out


def _useful_states(free_states, params: VehicleParams, names, channels) -> list[str]:
    """The free initial states minus yaw where it changes nothing: with no water current
    (and none identified) and yaw not fitted, heading enters no fitted channel."""
    free = list(free_states)
    current = np.any(np.asarray(params.environment.current) != 0.0) or any(
        n.startswith('environment.current') for n in names)
    if 'yaw' in free and not current and not (channels and 'yaw' in channels):
        free.remove('yaw')
    return free


def fit_states(doc: dict, source: str, names: list[str], theta: np.ndarray, replay: Replay,
               Jx: np.ndarray | None = None, S0: np.ndarray | None = None,
               max_iterations: int = 12, chord: bool = False):
    """Fit only the segments' free initial states at fixed parameters: (e of every channel,
    S, var, Jx). With Jx (the state sensitivities of a nearby fit) given, it is reused:
    each iteration is then a single replay."""
    prob = _Problem(doc, source, names, replay, None)
    solver = _Solver(prob, False, {}, None, max_iterations, 1e-3, 1e-2)
    theta = np.asarray(theta, float)
    out = solver.solve(theta, solver.guess if S0 is None else S0, Jx=Jx, chord=chord)
    S, Jx = out[1], out[8]
    # every channel at the fitted states (the iterations computed the fitted ones only)
    e = prob.residual(prob.predict([theta], [S])[0])
    return e, S, out[3], Jx


def _compare(rep: Replay, e_nom: np.ndarray, e_id: np.ndarray) -> tuple[dict, list]:
    """({channel: {'nrms_nominal', 'nrms_identified'}}, per-trial traces) of the nominal
    and the identified model's residuals on one replay."""
    a, b = _nrms(rep, e_nom), _nrms(rep, e_id)
    return ({c: {'nrms_nominal': a[c], 'nrms_identified': b[c]} for c in rep.channels},
            _traces(rep, rep.y, rep.y - e_nom, rep.y - e_id))


def fit_report(doc: dict, identified_doc: dict, source: str, names: list[str],
               nominal: np.ndarray, estimate: np.ndarray, trials: Sequence,
               validate: Sequence = (), segment_length: float = DEFAULT_SEGMENT,
               depth_at: str = 'cb', channels: Sequence[str] | None = None):
    """(fit, validation, traces, validation traces) of the nominal and the identified values
    on training and validation trials, each replayed in segments with its own free initial
    states fitted (the output-error protocol, for estimates made any other way)."""
    params = vehicle_from_dict(doc, source)
    actuators = list(params.actuators)
    free = _useful_states(STATE_KEYS, params, names, channels)
    below = deep_below(params)
    out = []
    for logs in (trials, validate):
        logs = _as_trials(logs, actuators)
        if not logs:
            out += [{}, []]
            continue
        rep = Replay(logs, segment_length, free, depth_at=depth_at, fit_channels=channels,
                     deep_below=below)
        e_id, S_id, _v, Jx = fit_states(identified_doc, source, names, estimate, rep)
        e_nom = fit_states(doc, source, names, nominal, rep, Jx=Jx, S0=S_id,
                           max_iterations=NOMINAL_ITERATIONS)[0]
        out += list(_compare(rep, e_nom, e_id))
    fit, traces, validation, vtraces = out
    return fit, validation, traces, vtraces


def identify(doc: dict, trials: Sequence, params: Sequence[str], *, source: str = '<dict>',
             validate: Sequence = (), prior: Mapping[str, tuple[float, float]] | None = None,
             segment_length: float = DEFAULT_SEGMENT, free_states=STATE_KEYS,
             channels: Sequence[str] | None = None, depth_at: str = 'cb',
             max_iterations: int = 30, tol_cost: float = 1e-3, tol_step: float = 0.05,
             progress: Progress | None = None, report: bool = True) -> IdentResult:
    """Identify `params` (dotted paths) of the vehicle document `doc` from trial logs.

    trials / validate: TrialLog (any reader) or prepared Trial objects; validation trials
    are not fitted, their fit (free initial states fitted at fixed parameters) is reported.
    prior: {path: (mean, std)} pseudo-measurements (see `empirical_prior`); std 0 fixes the
    parameter at the mean. report=False: the estimates and states only, without the
    nominal model's fit beside them (`fit`, `traces` and `validation` empty; a caller that
    compares models its own way, gap.screen's refinement). Returns an IdentResult;
    IdentificationError when a parameter is not identifiable from the trials.
    """
    t_start = time.perf_counter()
    names = check_parameters(doc, params, source)
    nominal_params = vehicle_from_dict(doc, source)
    actuators = list(nominal_params.actuators)
    train = _as_trials(trials, actuators)
    held = _as_trials(validate, actuators)
    if not train:
        raise IdentificationError('no training trials')
    nominal = np.array([get_value(doc, n, source) for n in names])
    prior = dict(prior or {})
    bad = [k for k in prior if k not in names]
    if bad:
        raise ParameterError(f'prior for `{bad[0]}`, which is not identified')
    # a zero-std prior fixes the parameter: it leaves the fit
    fixed = {n: m for n, (m, s) in prior.items() if s == 0}
    free_names = [n for n in names if n not in fixed]
    if not free_names:
        raise ParameterError('every parameter is fixed by its prior (std 0): nothing to fit')
    # every path written in (a default the file leaves out is computed once, here)
    base_doc = set_values(doc, {**dict(zip(names, nominal)), **fixed}, source)
    data_warn: list[str] = []
    for tr in train + held:
        data_warn.extend(tr.warnings)
    warn: list[str] = []            # the fit's own
    free_states = _useful_states(free_states, nominal_params, names, channels)
    below = deep_below(nominal_params)
    replay = Replay(train, segment_length, free_states, depth_at=depth_at,
                    fit_channels=channels, deep_below=below)
    theta0 = np.array([get_value(base_doc, n, source) for n in free_names])
    theta_prior = {free_names.index(n): (float(m), float(s)) for n, (m, s) in prior.items()
                   if s > 0}

    # the nominal model's fit (its free initial states fitted), also the joint fit's start
    prob = _Problem(base_doc, source, free_names, replay, None)
    solver = _Solver(prob, True, theta_prior, progress, max_iterations, tol_cost, tol_step)
    S0 = replay.chain_guess(prob.params(theta0), solver.guess)
    history: list[dict] = []
    if replay.n_seg >= 2 * WARM_SEGMENTS:
        # warm start on every k-th segment: far from the optimum the steps are short (the
        # model is far from linear there), and each costs a fraction of a full one
        stride = replay.n_seg // WARM_SEGMENTS
        sub = Replay(train, segment_length, free_states, depth_at=depth_at,
                     fit_channels=channels, deep_below=below, stride=stride)
        staged = None if progress is None else \
            (lambda h: progress(dict(h, stage='warm start')))
        warm = _Solver(_Problem(base_doc, source, free_names, sub, None), True, theta_prior,
                       staged, max_iterations, tol_cost, WARM_TOL_STEP, checks=False)
        try:
            out = warm.solve(theta0, S0[sub.seg_ids])
        except (IdentificationError, np.linalg.LinAlgError):
            out = None                 # the full problem says why, if it is one
        if out is not None:
            theta0 = out[0]
            S0 = S0.copy()
            S0[sub.seg_ids] = out[1]
            known = np.zeros(replay.n_seg, dtype=bool)
            known[sub.seg_ids] = True
            S0 = replay.chain_guess(prob.params(theta0), S0, known)
            history = [dict(h, stage='warm start') for h in out[7]]
    theta, S, e, var, F, converged, iterations, hist, Jx = solver.solve(theta0, S0)
    history += hist
    iterations += len([h for h in history if h.get('stage')])
    warm_work = sub.samples_simulated if replay.n_seg >= 2 * WARM_SEGMENTS else 0
    n_t = len(free_names)
    cov = np.linalg.inv(F) if n_t else np.zeros((0, 0))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.outer(se, se) if n_t else cov
    for i in range(n_t):
        for j in range(i + 1, n_t):
            if abs(corr[i, j]) > CORRELATION_WARNING:
                warn.append(f'`{free_names[i]}` and `{free_names[j]}` are correlated '
                            f'(rho = {corr[i, j]:+.3f}): the trials do not tell them apart '
                            'well; their sum or difference is identified, not each one '
                            '(excite them differently, or fix one / give a --prior)')
    if not converged:
        warn.append(f'the fit did not converge in {iterations} iterations (last step '
                    f'{history[-1]["step"]:.3g} standard errors, lambda '
                    f'{history[-1]["lambda"]:.3g})')
    rel_se = [(n, s / abs(v)) for n, s, v in zip(free_names, se, theta) if abs(v) > 0]
    for n, r in rel_se:
        if r > 0.5:
            warn.append(f'`{n}` is poorly determined: standard error {100 * r:.0f}% of its '
                        'estimate')

    # everything in path order, the fixed ones with stderr 0
    est_all = dict(zip(free_names, theta))
    est_all.update(fixed)
    estimate = np.array([est_all[n] for n in names])
    se_all = dict(zip(free_names, se))
    stderr = np.array([se_all.get(n, 0.0) for n in names])
    C = np.eye(len(names))
    pos = [names.index(n) for n in free_names]
    for a, i in enumerate(pos):
        for b, j in enumerate(pos):
            C[i, j] = corr[a, b]
    out_doc = set_values(doc, est_all, source)
    vehicle = vehicle_from_dict(out_doc, source)

    fit, traces, validation, vtraces = {}, [], {}, []
    if report:
        e = prob.residual(prob.predict([theta], [S])[0])       # every channel, fitted or not
        # the nominal model's fit: its own free initial states, the same protocol
        e_nom = fit_states(doc, source, names, nominal, replay, Jx=Jx, S0=S,
                           max_iterations=NOMINAL_ITERATIONS)[0]
        fit, traces = _compare(replay, e_nom, e)
    if held and report:
        vrep = Replay(held, segment_length, free_states, depth_at=depth_at,
                      fit_channels=channels, deep_below=below)
        ev_id, S_v, _v, Jv = fit_states(doc, source, names, estimate, vrep)
        ev_nom = fit_states(doc, source, names, nominal, vrep, Jx=Jv, S0=S_v,
                            max_iterations=NOMINAL_ITERATIONS)[0]
        validation, vtraces = _compare(vrep, ev_nom, ev_id)
    return IdentResult(
        names=names, nominal=nominal, estimate=estimate, stderr=stderr, correlation=C,
        fit=fit, validation=validation, warnings=data_warn + warn, fit_warnings=warn,
        converged=converged,
        iterations=iterations,
        noise_std={c: float(math.sqrt(var[replay.channels.index(c)]))
                   for c in replay.fit_channels},
        history=history, doc=out_doc, vehicle=vehicle, seconds=time.perf_counter() - t_start,
        traces=traces, validation_traces=vtraces, trial_names=[t.name for t in train],
        states=S,
        validation_names=[t.name for t in held],
        replays=(replay.samples_simulated + warm_work)
        / max(1, sum(len(t.t) - 1 for t in train)))
