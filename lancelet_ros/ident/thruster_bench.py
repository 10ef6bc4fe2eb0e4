"""Thruster bench tests (thesis 3.4): duty-to-thrust curves, dead zone, reverse asymmetry,
moment arm, fitted from a bench CSV into the vehicle file.

Bench CSV (a header row, one reading a row, SI):

    thruster   name of the unit in the vehicle file (optional when the file has one unit or
               `thruster=` names it)
    duty       commanded duty fraction, -1..1 (negative: reverse)
    force      N, the load cell's thrust along the unit's thrust direction (negative in
               reverse)
    moment_x, moment_y, moment_z   optional, N m: the moment about the vehicle's CB in body
               axes, as the rig resolves it
    t          optional, s (ignored: readings are taken as settled)

Per unit and side (forward: duty > 0, reverse: duty < 0, magnitudes) the curve is the
vehicle file's kind: zero up to the dead zone d0, then piecewise linear through knots at the
file's own knot duties above d0 (those the bench reached). d0 is found by a grid and then
a bounded search of the least-squares fit over d0, the knot thrusts by non-negative least squares on
their increments (thrust never falls as duty rises, which the loader requires). Both curves
start at deadband = min(d0_forward, d0_reverse), the side with the larger dead zone with a
second zero point at its own d0, so the model's duty remap is the identity and each side
keeps its own dead zone. With moment columns, M = T (r x d + k d) is regressed on T for the
position components across the thrust direction d and the reaction torque k.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar, nnls

from lancelet_ros.errors import InputError
from lancelet_ros.ident.parameters import get_value, set_subtree, set_values
from lancelet_ros.model.params import VehicleParams, vehicle_from_dict


class BenchFileError(InputError):
    """A bench CSV that cannot be used (names the file, the line or column, and why)."""


@dataclass
class SideFit:
    dead_zone: float                  # duty fraction
    curve: np.ndarray                 # (k, 2) duty, thrust (N), the file's form
    rms: float                        # N, residual
    n: int
    max_duty: float


@dataclass
class UnitFit:
    name: str
    forward: SideFit | None
    reverse: SideFit | None
    position: np.ndarray | None = None        # body, m (the along-thrust part kept)
    reaction_torque: float | None = None
    moment_rms: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def asymmetry(self) -> float | None:
        """Reverse over forward thrust at the largest duty both reached."""
        if self.forward is None or self.reverse is None:
            return None
        d = min(self.forward.max_duty, self.reverse.max_duty)
        f = np.interp(d, self.forward.curve[:, 0], self.forward.curve[:, 1])
        r = np.interp(d, self.reverse.curve[:, 0], self.reverse.curve[:, 1])
        return float(r / f) if f > 0 else None


def read_bench_csv(path: str) -> dict[str, np.ndarray]:
    """Columns of a bench CSV; `thruster` as strings, the rest as floats."""
    try:
        with open(path, newline='') as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise FileNotFoundError(f'bench file not found: {path}') from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise BenchFileError(f'{path}: needs a header row and readings')
    header = [c.strip() for c in rows[0]]
    for need in ('duty', 'force'):
        if need not in header:
            raise BenchFileError(f'{path}: missing column `{need}` (have: {", ".join(header)}'
                                 '; expected thruster, duty, force[, moment_x, moment_y, '
                                 'moment_z])')
    cols: dict[str, list] = {h: [] for h in header}
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise BenchFileError(f'{path}: line {i} has {len(row)} values, the header '
                                 f'{len(header)}')
        for h, cell in zip(header, row):
            if h == 'thruster':
                cols[h].append(cell.strip())
                continue
            try:
                cols[h].append(float(cell))
            except ValueError:
                raise BenchFileError(f'{path}: line {i}, column `{h}`: not a number: '
                                     f'{cell!r}') from None
    out = {h: (np.array(v, dtype=object) if h == 'thruster' else np.array(v, dtype=float))
           for h, v in cols.items()}
    if np.any(np.abs(out['duty']) > 1.0 + 1e-9):
        raise BenchFileError(f'{path}: `duty` must be within [-1, 1]')
    return out


def _curve_basis(d: np.ndarray, d0: float, knots: np.ndarray) -> np.ndarray:
    """Columns g_j(d): the piecewise-linear interpolant through (d0, 0), (knots, e_j)
    expressed on the increments (thrust at knot j = sum of increments up to j)."""
    pts = np.concatenate([[d0], knots])
    n = len(knots)
    B = np.zeros((len(d), n))
    for j in range(n):
        vals = np.zeros(n + 1)
        vals[j + 1:] = 1.0               # increment j raises every knot from j on
        B[:, j] = np.interp(d, pts, vals, left=0.0, right=vals[-1])
    return B


def _fit_side(d: np.ndarray, f: np.ndarray, knots_file: np.ndarray) -> SideFit:
    d_max = float(np.max(d))
    knots_all = knots_file[knots_file > 0.0]

    def fit(d0: float):
        knots = knots_all[(knots_all > d0 + 1e-3) & (knots_all <= d_max + 0.05)]
        if len(knots) == 0 or knots[-1] < d_max - 1e-9:
            knots = np.append(knots, min(1.0, d_max)) if (len(knots) == 0 or
                                                          knots[-1] < d_max - 0.05) else knots
        B = _curve_basis(d, d0, knots)
        inc, _rn = nnls(B, f)
        res = f - B @ inc
        return float(res @ res), knots, inc

    # the error is not smooth in d0 (knots enter and leave the curve as d0 passes them):
    # a grid, then a bounded search within one grid step of its best point
    hi = max(min(d_max - 0.05, 0.9), 1e-3)
    grid = np.linspace(0.0, hi, 181)
    sse = [fit(x)[0] for x in grid]
    k = int(np.argmin(sse))
    lo_k, hi_k = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = minimize_scalar(lambda x: fit(x)[0], bounds=(lo_k, hi_k), method='bounded',
                           options={'xatol': 1e-4})
    d0 = float(best.x) if best.fun < sse[k] else float(grid[k])
    sse, knots, inc = fit(d0)
    thrust = np.cumsum(inc)
    curve = np.column_stack([np.concatenate([[d0], knots]), np.concatenate([[0.0], thrust])])
    return SideFit(dead_zone=d0, curve=curve, rms=math.sqrt(sse / len(d)), n=len(d),
                   max_duty=d_max)


def fit_bench(bench: dict[str, np.ndarray], params: VehicleParams, source: str = '<bench>',
              thruster: str | None = None) -> list[UnitFit]:
    """Fits per unit named in the bench (or `thruster`, or the vehicle's only unit)."""
    units = {t.name: t for t in params.thrusters}
    n = len(bench['duty'])
    if 'thruster' in bench:
        names = bench['thruster']
    elif thruster is not None or len(units) == 1:
        names = np.array([thruster or next(iter(units))] * n, dtype=object)
    else:
        raise BenchFileError(f'{source}: no `thruster` column, and {params.name} has '
                             f'{len(units)} units: give the unit (--thruster NAME)')
    unknown = sorted(set(names) - set(units))
    if unknown:
        raise BenchFileError(f'{source}: thruster(s) {", ".join(unknown)} are not units of '
                             f'{params.name} ({", ".join(units)})')
    moments = [c for c in ('moment_x', 'moment_y', 'moment_z') if c in bench]
    out = []
    for name in dict.fromkeys(names):
        m = names == name
        t = units[name]
        d, f = bench['duty'][m], bench['force'][m]
        fit = UnitFit(name, None, None)
        # the file's knot duties past its own dead zone (its first point)
        for side, sel, knots in (('forward', d > 0, t.curve_forward[1:, 0]),
                                 ('reverse', d < 0, t.curve_reverse[1:, 0])):
            if sel.sum() >= 4:
                setattr(fit, side, _fit_side(np.abs(d[sel]), np.abs(f[sel]), knots))
                if getattr(fit, side).max_duty < 0.95:
                    fit.notes.append(f'{name} {side}: the bench reached duty '
                                     f'{getattr(fit, side).max_duty:.2f} only; the curve '
                                     'ends there (thrust held beyond)')
            elif sel.any():
                fit.notes.append(f'{name} {side}: {sel.sum()} reading(s), too few to fit')
        if moments and len(moments) == 3:
            M = np.column_stack([bench[c][m] for c in moments])
            fit.position, fit.reaction_torque, fit.moment_rms = _moment_arm(
                f, M, np.asarray(t.position, float), np.asarray(t.direction, float))
        elif moments:
            fit.notes.append(f'{name}: moment arm needs all of moment_x, moment_y, moment_z')
        out.append(fit)
    return out


def _moment_arm(T: np.ndarray, M: np.ndarray, r0: np.ndarray, d: np.ndarray):
    """M = T (r x d + k d): r across d and k by least squares (r along d is kept)."""
    # unknowns a = (r_perp (3), k); r x d = -[d]x r
    D = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
    A = np.zeros((3 * len(T), 4))
    for i in range(len(T)):
        A[3 * i:3 * i + 3, :3] = -T[i] * D
        A[3 * i:3 * i + 3, 3] = T[i] * d
    a, *_ = np.linalg.lstsq(A, M.ravel(), rcond=None)
    r_perp = a[:3] - (a[:3] @ d) * d
    r = r_perp + (r0 @ d) * d
    res = M.ravel() - A @ a
    return r, float(a[3]), float(math.sqrt(np.mean(res * res)))


def bench_document(doc: dict, fits: list[UnitFit], source: str = '<dict>'
                   ) -> tuple[dict, dict]:
    """(the document with each unit's fitted curves, deadband and moment arm, {path: value}
    of what changed) for `vehicle_file.write_vehicle_file`."""
    values: dict = {}
    out = doc
    for fit in fits:
        base = f'thrusters.units.{fit.name}'
        sides = {s: getattr(fit, s) for s in ('forward', 'reverse') if getattr(fit, s)}
        if sides:
            db = min(s.dead_zone for s in sides.values())
            for side, sf in sides.items():
                curve = sf.curve.copy()
                if sf.dead_zone > db + 1e-3:
                    curve = np.vstack([[db, 0.0], curve])
                else:
                    curve[0, 0] = db
                values[f'{base}.curve.{side}'] = [[round(float(a), 6), float(b)]
                                                  for a, b in curve]
            values[f'{base}.deadband'] = round(float(db), 6)
        if fit.position is not None:
            values[f'{base}.position'] = [float(v) for v in fit.position]
            values[f'{base}.reaction_torque'] = float(fit.reaction_torque)
    for path, v in values.items():
        if isinstance(v, list):
            out = set_subtree(out, path, v, source)
        else:
            get_value(out, path, source)
            out = set_values(out, {path: v}, source)
    vehicle_from_dict(out, source)       # the loader accepts it
    return out, values
