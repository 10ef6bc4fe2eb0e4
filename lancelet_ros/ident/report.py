"""What `lancelet identify` writes: result.json, vehicle.yaml, fit plots, and a text summary."""
from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence

from lancelet_ros.ident.output_error import IdentResult
from lancelet_ros.ident.vehicle_file import format_number, write_vehicle_file

_UNITS = {'depth': 'm', 'roll': 'rad', 'pitch': 'rad', 'yaw': 'rad', 'p': 'rad/s',
          'q': 'rad/s', 'r': 'rad/s', 'u': 'm/s', 'ax': 'm/s^2', 'ay': 'm/s^2', 'az': 'm/s^2'}


def _finite(v):
    """JSON has no inf/nan: None in their place."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def write_result_json(result: IdentResult, path: str) -> str:
    with open(path, 'w') as f:
        json.dump(_finite(result.to_json()), f, indent=2)
        f.write('\n')
    return path


def header_lines(result: IdentResult, trials: Sequence[str]) -> list[str]:
    """Comment lines for the top of the identified vehicle file."""
    lines = [f'identified by `lancelet identify` ({result.method}) from '
             + ', '.join(os.path.basename(t) for t in trials),
             'estimate +- Cramer-Rao standard error (nominal):']
    for n, a, b, s in zip(result.names, result.nominal, result.estimate, result.stderr):
        lines.append(f'  {n} = {format_number(b)} +- {s:.3g} ({format_number(a)})')
    for w in result.fit_warnings:
        lines.append(f'warning: {w}')
    lines.append('')
    return lines


def write_outputs(result: IdentResult, vehicle_path: str, out_dir: str,
                  trials: Sequence[str], plot: bool = True) -> dict[str, str]:
    """DIR/result.json, DIR/vehicle.yaml and (with `plot`) DIR/fit_*.png."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {'json': write_result_json(result, os.path.join(out_dir, 'result.json'))}
    paths['vehicle'] = write_vehicle_file(vehicle_path, result.doc, result.values(),
                                          os.path.join(out_dir, 'vehicle.yaml'),
                                          header_lines(result, trials))
    if plot and result.traces:
        paths.update(plot_fits(result, out_dir))
    return paths


def plot_fits(result: IdentResult, out_dir: str, limit: int = 8) -> dict[str, str]:
    """One PNG per trial (at most `limit` of each kind): measured, nominal and identified,
    a panel per channel, fitted channels first."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = {}
    groups = (('fit', result.traces, result.trial_names),
              ('validate', result.validation_traces, result.validation_names))
    for kind, traces, names in groups:
        for i, (trace, name) in enumerate(zip(traces[:limit], names[:limit])):
            chans = list(trace)
            n = len(chans)
            cols = 2 if n > 4 else 1
            rows = math.ceil(n / cols)
            fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 1.9 * rows + 0.8),
                                     sharex=True, squeeze=False)
            for ax, c in zip(axes.T.ravel() if cols > 1 else axes.ravel(), chans):
                t, y, nom, ide = trace[c]
                ax.plot(t, y, '.', ms=1.5, color='0.45', label='measured')
                ax.plot(t, nom, lw=0.9, color='tab:orange', label='nominal')
                ax.plot(t, ide, lw=0.9, color='tab:blue', label='identified')
                ax.set_ylabel(f'{c} [{_UNITS.get(c, "")}]', fontsize=8)
                ax.tick_params(labelsize=7)
                ax.grid(alpha=0.3)
            for ax in axes.ravel()[n:]:
                ax.set_visible(False)
            axes.ravel()[0].legend(fontsize=7, loc='best')
            for ax in axes[-1]:
                ax.set_xlabel('t [s]', fontsize=8)
            stage = 'training' if kind == 'fit' else 'validation (not fitted)'
            fig.suptitle(f'{os.path.basename(name)}: {stage}, replayed in segments from the '
                         'measured state', fontsize=9)
            fig.tight_layout()
            stem = os.path.splitext(os.path.basename(name))[0] or f'trial{i}'
            path = os.path.join(out_dir, f'{kind}_{i}_{stem}.png')
            fig.savefig(path, dpi=110)
            plt.close(fig)
            out[f'{kind}_{i}'] = path
    return out


def summary(result: IdentResult) -> str:
    """The text `lancelet identify` prints."""
    w = max(len(n) for n in result.names)
    lines = [f'{"parameter":{w}s}  {"nominal":>11s}  {"estimate":>11s}  {"stderr":>9s}']
    for n, a, b, s in zip(result.names, result.nominal, result.estimate, result.stderr):
        lines.append(f'{n:{w}s}  {a:11.5g}  {b:11.5g}  {s:9.3g}')
    lines.append('fit (NRMS: RMS error / RMS deviation from the start), nominal -> identified:')
    for label, fit in (('training', result.fit), ('validation', result.validation)):
        if fit:
            lines.append(f'  {label}: ' + ', '.join(
                f'{c} {v["nrms_nominal"]:.3g} -> {v["nrms_identified"]:.3g}'
                for c, v in fit.items()))
    lines.append(f'{"converged" if result.converged else "NOT converged"} in '
                 f'{result.iterations} iterations, {result.seconds:.2f} s')
    return '\n'.join(lines)
