"""`lancelet gap bench`: the diagnosis checked on Lancelet cases whose effect it is not told.

    cases = draw_cases(50, seed=1)            # hidden effects, manoeuvres, seeds
    result = run_bench(cases, jobs=2)         # writes the trials, diagnoses them, scores

The generator draws, for each case, a manoeuvre (an offline `lancelet trial`, or now and then a
closed-loop `lancelet sim` run of the node stack) and a hidden effect: none, one of the effect
library's at a random realistic magnitude, or one outside the library (a thruster mounted
askew, a depth sensor that drifts), which the diagnosis should call `unexplained`. It writes
each case as the files a user would bring (trial.csv, or trial.mcap) into a folder and keeps
the labels in memory: the diagnoser is handed the files and the nominal vehicle file only, in
another process, so generator and diagnoser share nothing but the plant's code.

Before the cases, clean trials of each manoeuvre and of the closed-loop mission (REFERENCES
each, other seeds) are the
normal condition the diagnoser is calibrated on (gap.calibrate: what a normal trial's gap
and its candidates' sizes look like), as a user brings reference trials.

Scores: top-1 accuracy (the verdict's effect and target equal the hidden ones; `none` and
`unexplained` count as effects), the confusion matrix, the relative magnitude error of right
verdicts, the median held-out shrink of right verdicts, and false alarms (a verdict other than
`none` on a case with no effect).
"""
from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

VEHICLE = 'lancelet_4jet'
MANEUVERS = ('surge', 'turn_in_place', 'dive', 'zigzag')
SIM_SHARE = 0.1                  # of the cases: closed loop through the node stack
SIM_DURATION = 40.0              # s of the default mission for a closed-loop case
OUTSIDE = ('thruster_misalignment', 'depth_drift')
REFERENCES = 2                   # clean reference trials per manoeuvre (the calibration)


@dataclass(frozen=True)
class Case:
    """One withheld case: how its trial is made and what was hidden in it."""
    index: int
    source: str                  # a manoeuvre name, or 'sim' (the default mission)
    effect: str                  # an effect of gap.effects.KINDS, 'none', or one of OUTSIDE
    target: str | None
    params: dict = field(default_factory=dict)
    seed: int = 0

    @property
    def expected(self) -> str:
        """The verdict a right diagnosis gives: the effect, 'none', or 'unexplained'."""
        return 'unexplained' if self.effect in OUTSIDE else self.effect

    @property
    def spec(self) -> str | None:
        """The `--inject` spec of a library effect (None for none and outside effects)."""
        if self.effect == 'none' or self.effect in OUTSIDE:
            return None
        from lancelet_ros.gap.effects import Effect, format_effect
        return format_effect(Effect(self.effect, self.target, self.params))


def _uniform_signed(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


def _draw_effect(rng: np.random.Generator, jets: Sequence[str], closed_loop: bool):
    """(effect, target, params) at a realistic magnitude for the Lancelet (0.16 N net
    buoyancy, 1.15 N jets, 0.15 s lag, 0.08 dead zone: lancelet_4jet.yaml)."""
    # no `current`: a uniform current changes nothing these trials log (no DVL, no position:
    # the pitot reads through the water, and the replay's fitted initial velocities absorb
    # the drift), so no diagnosis can see it in them; it stays in the library for logs that
    # carry a ground-referenced channel
    kinds = ['none', 'none', 'buoyancy_offset', 'cg_offset', 'thrust_loss', 'thruster_lag',
             'thruster_deadband', 'drag_scale', 'added_mass_scale']
    if not closed_loop:
        # sensor effects act on the logged channels (the node stack's sensor board has no
        # channel faults), and the effects outside the library
        kinds += ['sensor_bias', 'sensor_gain', 'sensor_latency', *OUTSIDE]
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == 'none':
        return 'none', None, {}
    if kind == 'buoyancy_offset':
        return kind, None, {'force': _uniform_signed(rng, 0.08, 0.3)}
    if kind == 'cg_offset':
        axis = rng.choice(['x', 'z'])
        v = {'x': 0.0, 'y': 0.0, 'z': 0.0}
        v[str(axis)] = (_uniform_signed(rng, 0.004, 0.012) if axis == 'x'
                        else -float(rng.uniform(0.002, 0.006)))
        return kind, None, v
    if kind == 'thrust_loss':
        return kind, str(rng.choice(list(jets))), {'fraction': float(rng.uniform(0.25, 0.7))}
    if kind == 'thruster_lag':
        return kind, None, {'time_constant': float(rng.uniform(0.4, 1.0))}
    if kind == 'thruster_deadband':
        return kind, None, {'deadband': float(rng.uniform(0.18, 0.3))}
    if kind == 'drag_scale':
        return kind, None, {'factor': float(rng.choice([rng.uniform(1.6, 2.5),
                                                        rng.uniform(0.4, 0.65)]))}
    if kind == 'added_mass_scale':
        return kind, None, {'factor': float(rng.uniform(1.6, 2.5))}
    if kind == 'sensor_bias':
        ch = str(rng.choice(['depth', 'pitch', 'roll']))
        mag = {'depth': (0.05, 0.2), 'pitch': (0.03, 0.08), 'roll': (0.03, 0.08)}[ch]
        return kind, ch, {'bias': _uniform_signed(rng, *mag)}
    if kind == 'sensor_gain':
        return kind, 'depth', {'gain': float(rng.choice([rng.uniform(0.75, 0.88),
                                                         rng.uniform(1.12, 1.3)]))}
    if kind == 'sensor_latency':
        return kind, str(rng.choice(['depth', 'pitch'])), {'latency': float(
            rng.uniform(0.2, 0.5))}
    if kind == 'thruster_misalignment':
        return kind, str(rng.choice(list(jets))), {'angle': _uniform_signed(rng, 0.15, 0.3)}
    return kind, 'depth', {'rate': _uniform_signed(rng, 0.01, 0.03)}   # depth_drift, m/s


def draw_cases(n: int, seed: int = 0, vehicle: str = VEHICLE,
               sim_share: float = SIM_SHARE) -> list[Case]:
    """`n` cases from one seed (the same seed gives the same cases)."""
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.paths import vehicle_path
    if n < 1:
        raise ValueError(f'--cases must be >= 1, got {n}')
    jets = [t.name for t in load_vehicle(vehicle_path(vehicle)).thrusters]
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        closed = bool(rng.uniform() < sim_share)
        source = 'sim' if closed else str(rng.choice(MANEUVERS))
        effect, target, params = _draw_effect(rng, jets, closed)
        out.append(Case(i, source, effect, target, params, int(rng.integers(1 << 31))))
    return out


# ---- making a case's files ----------------------------------------------------------------

def _outside_params(case: Case, nominal):
    """The truth for an effect outside the library (a thruster's axis turned by `angle` rad
    about the body z axis), or the nominal vehicle."""
    import dataclasses
    if case.effect != 'thruster_misalignment':
        return nominal
    a = case.params['angle']
    rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                    [0.0, 0.0, 1.0]])
    units = tuple(dataclasses.replace(t, direction=rot @ t.direction)
                  if t.name == case.target else t for t in nominal.thrusters)
    return nominal.replace(thrusters=units)


def write_case(case: Case, folder: str, vehicle: str = VEHICLE) -> str:
    """The case's log in `folder` (trial.csv for a manoeuvre, trial.mcap for a closed-loop
    run); returns its path. Nothing of the label is written."""
    os.makedirs(folder, exist_ok=True)
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.paths import vehicle_path
    if case.source == 'sim':
        return _write_sim_case(case, folder, vehicle)
    from lancelet_ros.trials.runner import run_trial
    from lancelet_ros.trials.trial_csv import write_csv
    nominal = load_vehicle(vehicle_path(vehicle))
    truth = _outside_params(case, nominal)
    inject = [case.spec] if case.spec else []
    # the manoeuvre script is built for the nominal vehicle, the plant is the truth
    from lancelet_ros.control.maneuvers import make_maneuver
    man = make_maneuver(case.source, nominal)
    result = run_trial(truth, man, seed=case.seed, inject=inject)
    trial = dict(result.trial)
    if case.effect == 'depth_drift':
        trial['depth'] = trial['depth'] + case.params['rate'] * trial['t']
    return write_csv(os.path.join(folder, 'trial.csv'), trial)


def _write_sim_case(case: Case, folder: str, vehicle: str) -> str:
    from lancelet_ros.cli.main import main as lancelet
    from lancelet_ros.nodes.domains import claim_domain
    # on a domain of the bench's own: on the user's, another stack running there (`make sim`)
    # would fly this case with its commands and readings mixed in
    args = ['sim', '--vehicle', vehicle, '--duration', f'{SIM_DURATION:g}', '--seed',
            str(case.seed % 100_000), '--out', folder, '--quiet',
            '--domain-id', str(claim_domain())]
    if case.spec:
        args += ['--inject', case.spec]
    if lancelet(args) != 0:
        raise RuntimeError(f'case {case.index}: lancelet {" ".join(args)} failed')
    return os.path.join(folder, 'trial.mcap')


def shown(case: Case, path: str) -> Case:
    """The case as its log can show it: a fault of a thruster the manoeuvre never runs (a
    thrust loss, a thruster mounted askew) changes nothing in the log (a turn in place
    drives the side jets only), so the right verdict on it is `none`; every other case as
    drawn."""
    from lancelet_ros.gap.effects import KINDS
    of_thruster = case.effect == 'thruster_misalignment' or \
        (case.effect in KINDS and KINDS[case.effect].target == 'actuator')
    if not of_thruster or not path.endswith('.csv'):
        return case
    from lancelet_ros.trials.reader import read_trial
    from lancelet_ros.trials.trial_csv import CMD_PREFIX
    if np.any(np.asarray(read_trial(path)[CMD_PREFIX + case.target]) != 0.0):
        return case
    import dataclasses
    return dataclasses.replace(case, effect='none', target=None, params={})


# ---- scoring ---------------------------------------------------------------------------------

def _label(effect: str, target: str | None) -> str:
    return f'{effect}:{target}' if target else effect


def _magnitude(params: dict) -> float:
    return float(np.linalg.norm(list(params.values()))) if params else 0.0


def score(cases: Sequence[Case], entries: Sequence[dict]) -> dict:
    """Top-1 accuracy, confusion matrix, magnitude error, shrink and false alarms of the
    diagnoses `entries` (one per case, in order) against the hidden effects."""
    confusion: dict[str, dict[str, int]] = {}
    right, shrinks, mag_err, false_alarms, errors = 0, [], [], 0, 0
    rows = []
    for case, entry in zip(cases, entries):
        truth = _label(case.expected, case.target if case.expected == case.effect else None)
        if 'error' in entry:
            got, verdict = 'error', {}
            errors += 1
        else:
            verdict = entry['verdict']
            got = _label(verdict['effect'], verdict.get('target'))
        confusion.setdefault(truth, {}).setdefault(got, 0)
        confusion[truth][got] += 1
        ok = got == truth
        right += ok
        if case.effect == 'none' and got != 'none':
            false_alarms += 1
        if ok and case.expected not in ('none', 'unexplained'):
            shrinks.append(verdict['shrink'])
            true_m = _magnitude(case.params)
            if true_m > 0:
                mag_err.append(abs(_magnitude(verdict['params']) - true_m) / true_m)
        rows.append({'case': case.index, 'source': case.source, 'hidden': truth,
                     'hidden_params': case.params, 'verdict': got,
                     'verdict_params': verdict.get('params'), 'right': bool(ok),
                     'shrink': verdict.get('shrink'), 'gap_before': verdict.get('gap_before'),
                     'gap_after': verdict.get('gap_after'),
                     'best_candidate': verdict.get('best_candidate'),
                     'error': entry.get('error')})
    n = len(cases)
    n_none = sum(c.effect == 'none' for c in cases)
    return {'cases': n, 'top1': right / n if n else float('nan'),
            'false_alarm_rate': false_alarms / n_none if n_none else 0.0,
            'false_alarms': false_alarms, 'none_cases': n_none, 'errors': errors,
            'median_shrink_right': float(np.median(shrinks)) if shrinks else None,
            'median_magnitude_error_right': float(np.median(mag_err)) if mag_err else None,
            'confusion': confusion, 'rows': rows,
            'targets': {'top1': '>= 0.95', 'false_alarm_rate': '<= 0.05',
                        'median_shrink_right': '>= 0.8'}}


def run_bench(cases: int | Sequence[Case], seed: int = 0, jobs: int = 1,
              progress: Callable[[str], None] | None = None, vehicle: str = VEHICLE,
              folder: str | None = None) -> dict:
    """Draw (if `cases` is a number), write, diagnose and score; returns the score dict with
    the cases and the seconds spent making and diagnosing them."""
    import time

    from lancelet_ros.gap import batch
    drawn = draw_cases(cases, seed, vehicle) if isinstance(cases, int) else list(cases)
    tmp = None
    if folder is None:
        tmp = tempfile.TemporaryDirectory(prefix='lancelet-gap-bench-')
        folder = tmp.name
    try:
        t0 = time.perf_counter()
        paths = []
        for i, case in enumerate(drawn):
            paths.append(write_case(case, os.path.join(folder, f'case_{case.index:03d}'),
                                    vehicle))
            drawn[i] = shown(case, paths[-1])
            if progress:
                progress(f'made case {case.index + 1} of {len(drawn)} ({case.source})')
        # the normal condition, as a user would bring it: clean trials of each manoeuvre
        refs = [write_case(Case(-1 - k, m, 'none', None, {}, seed=10_000 + k),
                           os.path.join(folder, f'reference_{m}_{k}'), vehicle)
                for m in MANEUVERS + ('sim',) for k in range(REFERENCES)]
        t1 = time.perf_counter()
        from lancelet_ros.gap.calibrate import calibrate, options_from
        from lancelet_ros.paths import vehicle_path
        _, info = calibrate(vehicle_path(vehicle), refs, None, jobs, progress)
        options = options_from(info)
        t_cal = time.perf_counter()
        entries = batch.run([[p] for p in paths], vehicle_path(vehicle), options,
                            jobs=jobs, progress=progress)
        t2 = time.perf_counter()
    finally:
        if tmp is not None:
            tmp.cleanup()
    out = score(drawn, entries)
    out.update({'seed': seed, 'vehicle': vehicle, 'make_seconds': t1 - t0,
                'calibration_seconds': t_cal - t1, 'calibration': info,
                'diagnose_seconds': t2 - t_cal,
                'seconds_per_case': (t2 - t_cal) / max(1, len(drawn)),
                'hidden': [asdict(c) for c in drawn]})
    return out
