"""Model tools: the coefficient and derivative table, and modular composition.

    lancelet model coefficients --vehicle FILE [--speed U] [--json OUT]
    lancelet model compose --sections A1,M1,B2 [--reference REF] [--library DIR] --out FILE
    lancelet model compose --report DIR [--seed N]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os

from lancelet_ros.errors import CommandError

# the model code (numba kernels, scipy) is imported by the functions that use it, so that
# building the `lancelet` parser stays cheap

# sub-subcommand -> (function adding its arguments, function running it); `compose` joins here
ACTIONS: dict = {}


def _add_coefficients(p: argparse.ArgumentParser) -> None:
    p.add_argument('--vehicle', required=True, metavar='FILE',
                   help='vehicle file (path, or a name in config/vehicles/)')
    p.add_argument('--speed', type=float, default=None, metavar='U',
                   help='trim speed, m/s (default: hydrodynamics.trim_speed of the file)')
    p.add_argument('--json', metavar='OUT', help='also write the table as JSON to OUT')


def coefficients_table(vehicle: str, speed: float | None = None) -> dict:
    """The JSON document of `lancelet model coefficients`.

    'overridden': {name: {'value', 'replaces'}} the file's `coefficients:` entries (the value
    the model would have without that entry, the other overrides applied); for a lumped vehicle
    'added_mass_correction' and 'empirical' are None and 'lumped' holds its section.
    """
    from lancelet_ros.model.added_mass import added_mass
    from lancelet_ros.model.derivatives import derivative_table
    from lancelet_ros.model.hydrodynamics import water_model
    from lancelet_ros.model.params import load_vehicle
    params = load_vehicle(vehicle)
    if speed is not None and not speed > 0:
        raise CommandError(f'--speed must be > 0 m/s, got {speed}')
    model = water_model(params, trim_speed=speed)
    table = derivative_table(model, speed)
    doc = {
        'vehicle': params.name,
        'kind': params.kind,
        'speed': table['speed'],
        'total': table['total'],
        'damping': table['damping'],
        'overridden': {k: {'value': o.value, 'replaces': o.replaces}
                       for k, o in model.overrides.items()},
        'added_mass_correction': None,
        'empirical': None,
    }
    if params.lumped is not None:
        lu = params.lumped
        doc['lumped'] = {'volume': lu.volume, 'height': lu.height,
                         'added_mass': lu.added_mass.tolist(),
                         'linear_damping': lu.linear_damping.tolist(),
                         'quadratic_damping': lu.quadratic_damping.tolist()}
        return doc
    corr = {}
    for method in ('none', 'lamb'):
        hydro = dataclasses.replace(params.hydro, elongation_correction=method)
        M_A = added_mass(params.replace(hydro=hydro), model.geometry).M_A
        corr[method] = {'Y_vdot': -float(M_A[1, 1]), 'M_qdot': -float(M_A[4, 4]),
                        'Y_rdot': -float(M_A[1, 5])}
    co = model.coefficients
    doc['added_mass_correction'] = {'used': params.hydro.elongation_correction, **corr}
    doc['empirical'] = {'C_ss': co.C_ss, 'Re': co.Re, 'C_d': co.C_d, 'C_dc': co.C_dc,
                        'C_ydbeta': co.C_ydbeta, 'x_cp': co.x_cp,
                        'fin_C_Lalpha': list(co.fin_C_Lalpha),
                        'x_cb_minus_centroid': model.geometry.cb_error()}
    return doc


def _print_table(doc: dict) -> None:
    from lancelet_ros.model.derivatives import KEYS, PRESTERO_REMUS100, UNITS
    remus = doc['vehicle'].startswith('remus')
    over = doc['overridden']
    source = 'hull geometry' if doc['kind'] == 'hull' else 'lumped section'
    print(f"{doc['vehicle']}: hydrodynamic derivatives about u = {doc['speed']:g} m/s "
          f"(body FLU, Prestero's notation, SI; rates per rad; linear terms at rest)")
    head = f"{'name':8s} {'total':>11s} {'damping':>11s}  {'unit':9s}"
    if remus:
        head += f" {'Prestero':>10s} {'total/P':>8s}"
    if over:
        head += f"  file's coefficients: (replaces the {source}'s)"
    print(head)
    for k in KEYS:
        t, d = doc['total'][k], doc['damping'][k]
        line = f'{k:8s} {t:11.4g} {d:11.4g}  {UNITS[k]:9s}'
        if remus:
            ref = PRESTERO_REMUS100.get(k)
            line += (f' {ref:10.4g} {t / ref:8.3f}' if ref is not None
                     else f" {'-':>10s} {'':8s}")
        if k in over:
            line += f"  * overridden {over[k]['value']:.4g} (replaces {over[k]['replaces']:.4g})"
        print(line.rstrip())
    if over:
        print(f"* {len(over)} term(s) from the file's `coefficients:`: {', '.join(over)} "
              "(the scales multiply them: total = value at scales 1)")
    c = doc['added_mass_correction']
    if c is not None:
        print(f"added mass, strip theory uncorrected / Lamb-corrected, hull + fins "
              f"(the file uses {c['used']}):")
        for k in ('Y_vdot', 'M_qdot', 'Y_rdot'):
            print(f"  {k:8s} {c['none'][k]:10.4g} / {c['lamb'][k]:10.4g}  {UNITS[k]}")
    e = doc['empirical']
    if e is not None:
        print(f"empirical: C_ss {e['C_ss']:.4g} (Re {e['Re']:.3g}), C_d {e['C_d']:.4g}, "
              f"C_dc {e['C_dc']:.3g}, C_ydbeta {e['C_ydbeta']:.4g}/rad at x_cp "
              f"{e['x_cp']:.4g} m, fin C_Lalpha "
              f"{', '.join(f'{v:.3g}' for v in e['fin_C_Lalpha']) or '-'}; "
              f"x_cb - centroid of volume {e['x_cb_minus_centroid'] * 1e3:+.1f} mm")
    if doc.get('lumped') is not None:
        lu = doc['lumped']
        print(f"lumped: volume {lu['volume']:.4g} m^3, height {lu['height']:.4g} m "
              "(no hull: added mass and damping from the file)")


def _run_coefficients(args) -> int:
    doc = coefficients_table(args.vehicle, args.speed)
    _print_table(doc)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(doc, f, indent=2)
        print(f'wrote {args.json}')
    return 0


ACTIONS['coefficients'] = (_add_coefficients, _run_coefficients,
                           'hydrodynamic coefficient and derivative table')


def _add_compose(p: argparse.ArgumentParser) -> None:
    p.add_argument('--sections', metavar='A1,M1,B1',
                   help='sections nose first, tail last, appendages anywhere (config/sections/)')
    p.add_argument('--reference', metavar='REF',
                   help='identified vehicle file of a reference configuration (the '
                        'vehicle.yaml `lancelet identify` writes from a composed one): predict '
                        'by the standard reference model method; default: geometry alone')
    p.add_argument('--library', metavar='DIR', help='section library (default config/sections)')
    p.add_argument('--name', help='vehicle name (default lancelet_<sections>)')
    p.add_argument('--out', metavar='FILE', help='vehicle file to write')
    p.add_argument('--json', metavar='OUT', help='also write the coefficients as JSON')
    p.add_argument('--report', metavar='DIR',
                   help='run the verification on A1B1, A2B1, A1B2, A2B2 (synthetic trials, '
                        'identification): DIR/report.md, report.json, plots')
    p.add_argument('--seed', type=int, default=1, help='--report: first noise seed')
    p.add_argument('--no-plot', action='store_true', help='--report: no figures')


def _fmt(c) -> str:
    return '  '.join(f'{v:10.4g}' for v in c.as_dict().values())


def _run_compose(args) -> int:
    from lancelet_ros.modular.axes import KINDS
    if args.report:
        if args.sections or args.out or args.reference:
            raise CommandError('--report runs its own configurations: give it without '
                               '--sections, --reference and --out')
        from lancelet_ros.cli.compose_report import relative_errors, run_report
        rep = run_report(args.report, seed=args.seed, library=args.library,
                         plot=not args.no_plot, progress=lambda s: print(s, flush=True))
        err = relative_errors(rep)
        print(f"{'config':6s} {'coefficient':11s} {'predicted':>10s} {'geometry':>10s} "
              f"{'identified':>10s} {'pred err':>9s} {'geo err':>9s}")
        for cfg, coefs in rep.items():
            for c, v in coefs.items():
                pe, ge = err[cfg][c]
                print(f"{cfg:6s} {c:11s} {v['predicted']:10.4g} {v['geometry']:10.4g} "
                      f"{v['identified']:10.4g} {100 * pe:+8.1f}% {100 * ge:+8.1f}%")
        for name in ('report.md', 'report.json', 'details.json'):
            print(f'wrote {os.path.join(args.report, name)}')
        return 0
    if not args.sections:
        raise CommandError('give --sections A1,M1,B1 (or --report DIR)')
    if not args.out:
        raise CommandError('give --out FILE for the composed vehicle file')
    from lancelet_ros.modular.compose import compose, write_vehicle
    comp = compose(args.sections, reference=args.reference, library=args.library,
                   name=args.name)
    d = comp.family.d
    h = comp.hull
    print(f'{comp.doc["name"]}: {", ".join(comp.names)}; hull a {h.a:g}, b {h.b:g}, c {h.c:g} m '
          f'(l {h.length:.4g} m, d {h.d:g} m), CB {h.x_cb:.4g} m aft of the nose; m '
          f'{comp.m:.4g} kg, r_G {[round(float(v), 5) for v in comp.r_G]} m')
    print(f"normal-force axes, A_f = pi d^2/4, reference length d = {d:g} m:")
    print(f"{'':22s}" + '  '.join(f'{k:>10s}' for k in KINDS))
    for p in comp.placements:
        if p.section.is_hull:
            print(f'  {p.name:4s} about its joint {_fmt(p.own)}')
    print(f"  {'geometry, about CB':20s}{_fmt(comp.geometry)}")
    if comp.method == 'reference':
        for o in comp.offsets:
            if o.section != o.replaced:
                print(f'  offset {o.section or "-"} for {o.replaced or "-"}: '
                      f'{_fmt(o.offset)}')
    for plane, c in comp.coefficients.items():
        print(f"  {comp.method + ', ' + plane:20s}{_fmt(c)}")
    write_vehicle(comp, args.out)
    print(f'wrote {args.out}')
    if args.json:
        doc = {'vehicle': comp.doc['name'], 'sections': comp.names, 'method': comp.method,
               'coefficients': {p: c.as_dict() for p, c in comp.coefficients.items()},
               'geometry': comp.geometry.as_dict(),
               'sections_about_joints': {p.name: p.own.as_dict() for p in comp.placements
                                         if p.section.is_hull},
               'offsets': [{'role': o.role, 'section': o.section, 'replaced': o.replaced,
                            **o.offset.as_dict()} for o in comp.offsets],
               'terms': comp.doc['coefficients']}
        with open(args.json, 'w') as f:
            json.dump(doc, f, indent=2)
        print(f'wrote {args.json}')
    return 0


ACTIONS['compose'] = (_add_compose, _run_compose,
                      'compose a vehicle file from sections (thesis ch. 5)')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='model_command', required=True)
    for name, (add, run_, help_) in ACTIONS.items():
        p = sub.add_parser(name, help=help_)
        add(p)
        p.set_defaults(model_run=run_)


def run(args) -> int:
    return args.model_run(args)
