"""The gap report: DIR/report.md and DIR/report.html from a diagnosis document.

    paths = write_report(doc, 'out/gap')      # doc as gap.batch.document() builds it

For a batch, one summary table (a row per trial: verdict, its numbers, held-out gap before and
after), then for each diagnosed trial:
- measured, nominal and corrected model over time, one panel a channel, the held-out part (the
  data the fit never saw) shaded;
- where the residual lives: each channel's share, each degree of freedom's share, and a
  segment x channel heat map of the shares;
- the candidates ranked, their held-out gap before and after.

report.html is self-contained (plots as base64 PNG data URIs, inline CSS, no network) and opens
from disk; a small inline script marks the page once every plot has loaded (`data-plots-loaded`
on <body>, and a console.log of the count). report.md shows the same text and tables with the
plots as PNG files in DIR/plots/. With more than `inline_max` trials, each trial's section is a
page of its own, DIR/trials/NNN_NAME.html (self-contained too), linked from the summary.
"""
from __future__ import annotations

import base64
import html
import io
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.gap.effects import KINDS

# Plot colours. The page's CSS uses none of them, so a screenshot shows plots by their colour.
MEASURED = '#222222'
NOMINAL = '#e6550d'       # orange
CORRECTED = '#1f77b4'     # blue
HELD_OUT = '#ffe8a8'      # light amber, the shaded held-out part
BEFORE = '#9e9e9e'
MAX_CHANNELS = 8          # panels in the time-series figure, largest shares first
MAX_CANDIDATES = 12       # bars in the candidates figure
DPI = 90


# ---- formatting ----------------------------------------------------------------------------

def _num(v, digits: int = 3) -> str:
    if v is None:
        return '-'
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(v):
        return '-'
    return f'{v:.{digits}g}'


def _pct(v) -> str:
    try:
        return f'{100.0 * float(v):.0f}%' if v is not None and math.isfinite(float(v)) else '-'
    except (TypeError, ValueError):
        return '-'


def trial_label(entry: Mapping) -> str:
    """A short name for an entry's trial: the file name, or 'N trials (first, ...)'."""
    name = entry.get('trial')
    if isinstance(name, (list, tuple)):
        first = os.path.basename(str(name[0])) if name else ''
        return f'{len(name)} trials ({first}, ...)' if len(name) > 1 else first
    return os.path.basename(str(name))


def trial_paths(entry: Mapping) -> str:
    name = entry.get('trial')
    return ', '.join(map(str, name)) if isinstance(name, (list, tuple)) else str(name)


def effect_name(effect: str | None, target: str | None) -> str:
    return f'{effect}:{target}' if target else str(effect)


def format_params(effect: str | None, params: Mapping | None, units: Mapping | None = None,
                  target: str | None = None) -> str:
    """'force=-0.42 N', 'x=0 y=0 z=-0.002 m'; a sensor bias in its channel's unit."""
    if not params:
        return ''
    kind = KINDS.get(effect or '')
    unit = kind.unit if kind else ''
    if unit == 'channel units':
        unit = (units or {}).get(target, '') if target else ''
    unit = '' if unit == '1' else unit
    text = ' '.join(f'{k}={_num(v)}' for k, v in params.items())
    return f'{text} {unit}'.rstrip()


def _units(entry: Mapping) -> dict:
    channels = ((entry.get('series') or {}).get('channels') or {})
    return {ch: d.get('unit', '') for ch, d in channels.items() if isinstance(d, Mapping)}


def verdict_text(entry: Mapping) -> str:
    """One line of what the diagnosis says about a trial (or why it could not say)."""
    if 'error' in entry:
        return f'error: {entry["error"]}'
    v = entry.get('verdict') or {}
    effect = v.get('effect')
    gap = (f'held-out gap {_num(v.get("gap_before"))} -> {_num(v.get("gap_after"))}'
           f' ({_pct(v.get("shrink"))} closed)')
    if effect == 'none':
        return (f'none: the gap is within the noise of the reference trials '
                f'(held-out gap {_num(v.get("gap_before"))})')
    if effect == 'unexplained':
        return (f'unexplained: a significant gap (held-out {_num(v.get("gap_before"))}) that no '
                f'candidate closes on held-out data')
    units = _units(entry)
    text = effect_name(effect, v.get('target'))
    params = format_params(effect, v.get('params'), units, v.get('target'))
    if params:
        text += f' {params}'
    also = v.get('also')
    if also:
        text += f' + {effect_name(also.get("effect"), also.get("target"))}'
        more = format_params(also.get('effect'), also.get('params'), units, also.get('target'))
        text += f' {more}' if more else ''
    if v.get('confidence') is not None:
        text += f', confidence {_num(v.get("confidence"), 2)}'
    return f'{text}; {gap}'


# ---- figures -------------------------------------------------------------------------------

def _figure(width: float, height: float, left: float, right: float, bottom: float,
            top: float, hspace: float = 0.0, wspace: float = 0.0, rows: int = 1, cols: int = 1):
    """A Figure of width x height inches with margins and gaps between panels in inches.
    (Fixed margins: the constrained layout engine doubles the time a report takes.)"""
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg for savefig
    fig = Figure(figsize=(width, height), dpi=DPI)
    panel_h = (height - bottom - top - hspace * (rows - 1)) / rows
    panel_w = (width - left - right - wspace * (cols - 1)) / cols
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / height,
                        top=1.0 - top / height, hspace=hspace / panel_h, wspace=wspace / panel_w)
    return fig


def _label_inches(labels: Sequence[str]) -> float:
    """Room for tick labels at the default 10 pt font, inches."""
    return 0.25 + 0.075 * max((len(str(s)) for s in labels), default=4)


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=DPI)
    return buf.getvalue()


def _display(values: Sequence, unit: str) -> tuple[np.ndarray, str]:
    """Radians shown in degrees; None (a JSON NaN) as NaN."""
    y = np.array([np.nan if v is None else v for v in values], dtype=float)
    if unit in ('rad', 'rad/s'):
        return np.degrees(y), unit.replace('rad', 'deg')
    return y, unit


def series_figure(entry: Mapping) -> bytes | None:
    """Measured, nominal and corrected over time, a panel a channel, held-out part shaded
    (PNG bytes, None when the entry has no series)."""
    fig = series_plot(entry)
    return None if fig is None else _png(fig)


def series_plot(entry: Mapping):
    """The matplotlib Figure of `series_figure`."""
    series = entry.get('series') or {}
    channels = series.get('channels') or {}
    t = series.get('t')
    t = np.asarray([] if t is None else t, dtype=float)
    if not len(t) or not channels:
        return None
    shares = {c['channel']: c.get('share', 0.0)
              for c in (entry.get('where') or {}).get('channels', [])}
    names = sorted(channels, key=lambda c: -(shares.get(c) or 0.0))[:MAX_CHANNELS]
    fig = _figure(9.0, 0.9 + 1.9 * len(names), left=0.85, right=0.15, bottom=0.5, top=0.3,
                  hspace=0.35, rows=len(names))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    split = series.get('split')
    # the held-out intervals (interleaved blocks), else everything after `split`
    held = series.get('held') or ([[split, t[-1]]] if split is not None else [])
    for ax, ch in zip(axes, names):
        data = channels[ch]
        unit = data.get('unit', '')
        for i, (t0, t1) in enumerate(held):
            ax.axvspan(float(t0), float(t1), color=HELD_OUT, lw=0,
                       label='held out' if i == 0 else None)
        for key, color, style, label in (('measured', MEASURED, '-', 'measured'),
                                         ('nominal', NOMINAL, '--', 'nominal model'),
                                         ('corrected', CORRECTED, '-', 'corrected model')):
            if data.get(key) is not None and len(data[key]) == len(t):
                y, shown = _display(data[key], unit)
                ax.plot(t, y, style, color=color, lw=1.6 if key == 'corrected' else 1.1,
                        label=label)
        _, shown = _display([], unit)
        share = f', {_pct(shares[ch])} of the residual' if ch in shares else ''
        ax.set_ylabel(f'{ch} ({shown})' if shown else ch)
        ax.set_title(f'{ch}{share}', loc='left', fontsize=9)
        if ch == 'depth':
            ax.invert_yaxis()        # depth is positive down
        ax.grid(alpha=0.3)
    axes[0].set_xlim(float(t[0]), float(t[-1]))
    axes[0].legend(loc='upper right', fontsize=8, ncol=4)
    axes[-1].set_xlabel('time (s)')
    return fig


def where_figure(entry: Mapping) -> bytes | None:
    """Channel shares, DOF shares and the segment x channel heat map of the residual."""
    where = entry.get('where') or {}
    channels = [c for c in where.get('channels', []) if c.get('share') is not None]
    dofs = [d for d in where.get('dof', []) if d.get('share') is not None]
    segments = [s for s in where.get('segments', []) if s.get('share') is not None]
    panels = [p for p, have in (('channels', channels), ('dof', dofs), ('segments', segments))
              if have]
    if not panels:
        return None
    labels = [c['channel'] for c in channels] + [d['dof'] for d in dofs]
    gap = _label_inches(labels) + 0.3
    widths = [1.6 if p == 'segments' else 1.0 for p in panels]
    fig = _figure(3.6 * sum(widths) + gap * len(panels), 3.4, left=gap, right=0.2, bottom=0.75,
                  top=0.3, wspace=gap, cols=len(panels))
    axes = fig.subplots(1, len(panels), squeeze=False, width_ratios=widths)[0]
    for ax, panel in zip(axes, panels):
        if panel in ('channels', 'dof'):
            rows = channels if panel == 'channels' else dofs
            key = 'channel' if panel == 'channels' else 'dof'
            names = [str(r[key]) for r in rows][::-1]
            values = [100.0 * float(r['share']) for r in rows][::-1]
            ax.barh(names, values, color=CORRECTED if panel == 'channels' else NOMINAL)
            ax.set_xlabel('share of the residual (%)')
            ax.set_title('channels' if panel == 'channels' else 'degrees of freedom',
                         loc='left', fontsize=9)
            ax.set_xlim(0, max(100.0, max(values) * 1.05))
            ax.grid(axis='x', alpha=0.3)
            continue
        spans = sorted({(float(s['t_start']), float(s['t_end'])) for s in segments})
        names = list(dict.fromkeys(str(s['channel']) for s in segments))
        grid = np.full((len(names), len(spans)), np.nan)
        for s in segments:
            grid[names.index(str(s['channel'])),
                 spans.index((float(s['t_start']), float(s['t_end'])))] = 100.0 * s['share']
        image = ax.imshow(grid, aspect='auto', cmap='magma_r', vmin=0.0,
                          interpolation='nearest')
        ax.set_yticks(range(len(names)), names)
        step = max(1, len(spans) // 8)
        ticks = list(range(0, len(spans), step))
        ax.set_xticks(ticks, [f'{spans[i][0]:.0f}-{spans[i][1]:.0f}' for i in ticks],
                      rotation=30, fontsize=8)
        ax.set_xlabel('segment (s)')
        ax.set_title('segment x channel', loc='left', fontsize=9)
        if grid.size <= 48:
            for (r, c), v in np.ndenumerate(grid):
                if np.isfinite(v):
                    ax.text(c, r, f'{v:.0f}', ha='center', va='center', fontsize=7,
                            color='white' if v > 0.6 * np.nanmax(grid) else 'black')
        fig.colorbar(image, ax=ax, label='share (%)')
    return _png(fig)


def candidates_figure(entry: Mapping) -> bytes | None:
    """The candidates ranked, held-out gap before and after each, best at the top."""
    rows = [c for c in (entry.get('candidates') or []) if c.get('gap_after') is not None]
    rows = rows[:MAX_CANDIDATES]
    if not rows:
        return None
    names = [effect_name(c.get('effect'), c.get('target')) for c in rows]
    fig = _figure(8.0, 1.0 + 0.38 * len(rows), left=_label_inches(names), right=0.5,
                  bottom=0.5, top=0.4)
    ax = fig.subplots()
    y = np.arange(len(rows))[::-1]
    before = [float(c.get('gap_before') or np.nan) for c in rows]
    after = [float(c['gap_after']) for c in rows]
    ax.barh(y + 0.2, before, height=0.38, color=BEFORE, label='gap before')
    ax.barh(y - 0.2, after, height=0.38, color=CORRECTED, label='gap after (held out)')
    for yi, c, a in zip(y, rows, after):
        ax.text(a, yi - 0.2, f' {_pct(c.get("shrink"))}', va='center', fontsize=8)
    ax.set_yticks(y, names)
    ax.set_xlabel('held-out normalised RMS gap')
    ax.set_title('candidates, best at the top', loc='left', fontsize=9)
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=2, frameon=False)
    ax.grid(axis='x', alpha=0.3)
    return _png(fig)


def verdicts_figure(entries: Sequence[Mapping]) -> bytes | None:
    """How many trials got each verdict (a batch's first picture)."""
    from lancelet_ros.gap.batch import verdict_of
    if len(entries) < 2:
        return None
    counts: dict[str, int] = {}
    for e in entries:
        counts[verdict_of(e)] = counts.get(verdict_of(e), 0) + 1
    names = sorted(counts, key=lambda k: (-counts[k], k))
    fig = _figure(7.0, 0.9 + 0.35 * len(names), left=_label_inches(names), right=0.3,
                  bottom=0.5, top=0.3)
    ax = fig.subplots()
    ax.barh(names[::-1], [counts[n] for n in names][::-1],
            color=[BEFORE if n == 'error' else CORRECTED for n in names][::-1])
    ax.set_xlabel('trials')
    ax.set_title('verdicts', loc='left', fontsize=9)
    ax.grid(axis='x', alpha=0.3)
    return _png(fig)


# ---- the document as blocks, written as Markdown and as HTML -------------------------------

@dataclass
class Image:
    alt: str
    file: str              # path relative to the report folder
    png: bytes


@dataclass
class Table:
    header: list[str]
    rows: list[list]       # a cell: text, or (text, link)


@dataclass
class Section:
    title: str
    anchor: str
    # ('h', text), ('p', text), ('code', text), ('a', text, href), Table, Image
    blocks: list = field(default_factory=list)


def _slug(i: int, entry: Mapping) -> str:
    stem = os.path.splitext(trial_label(entry))[0]
    return f'{i + 1:03d}_' + (re.sub(r'[^A-Za-z0-9_.-]+', '_', stem).strip('_') or 'trial')


def trial_figures(entry: Mapping) -> dict[str, bytes | None]:
    """The PNGs of one trial's section: 'series', 'where', 'candidates' (None: no data)."""
    if 'error' in entry:
        return {}
    return {'series': series_figure(entry), 'where': where_figure(entry),
            'candidates': candidates_figure(entry)}


def _all_figures(entries: Sequence[Mapping], jobs: int) -> list[dict]:
    """trial_figures of every entry, on `jobs` processes when there are several."""
    jobs = min(jobs, sum('error' not in e for e in entries))
    if jobs <= 1:
        return [trial_figures(e) for e in entries]
    from concurrent.futures import ProcessPoolExecutor

    from lancelet_ros.gap.batch import _context
    with ProcessPoolExecutor(jobs, mp_context=_context()) as pool:
        return list(pool.map(trial_figures, entries, chunksize=4))


def _trial_section(i: int, entry: Mapping, figures: Mapping[str, bytes | None]) -> Section:
    slug = _slug(i, entry)
    sec = Section(f'{i + 1}. {trial_label(entry)}', f'trial-{i + 1:03d}')
    sec.blocks.append(('code', trial_paths(entry)))
    if 'error' in entry:
        sec.blocks.append(('p', f'Not diagnosed: {entry["error"]}'))
        return sec
    sec.blocks.append(('p', 'Verdict: ' + verdict_text(entry)))
    png = figures.get('series')
    if png:
        sec.blocks.append(('h', 'Measured, nominal and corrected'))
        sec.blocks.append(Image(f'{trial_label(entry)}: measured, nominal and corrected model, '
                                f'held-out part shaded', f'plots/{slug}_series.png', png))
    where = entry.get('where') or {}
    sec.blocks.append(('h', 'Where the residual lives'))
    png = figures.get('where')
    if png:
        sec.blocks.append(Image(f'{trial_label(entry)}: shares of the residual',
                                f'plots/{slug}_where.png', png))
    if where.get('channels'):
        sec.blocks.append(Table(['channel', 'share'],
                                [[c.get('channel'), _pct(c.get('share'))]
                                 for c in where['channels']]))
    if where.get('dof'):
        sec.blocks.append(Table(['degree of freedom', 'share'],
                                [[d.get('dof'), _pct(d.get('share'))] for d in where['dof']]))
    if where.get('segments'):
        top = sorted(where['segments'], key=lambda s: -(s.get('share') or 0.0))[:5]
        sec.blocks.append(Table(['segment (s)', 'channel', 'share'],
                                [[f'{_num(s.get("t_start"))} - {_num(s.get("t_end"))}',
                                  s.get('channel'), _pct(s.get('share'))] for s in top]))
    candidates = entry.get('candidates') or []
    if candidates:
        sec.blocks.append(('h', 'Candidates, ranked'))
        png = figures.get('candidates')
        if png:
            sec.blocks.append(Image(f'{trial_label(entry)}: candidates, held-out gap before '
                                    f'and after', f'plots/{slug}_candidates.png', png))
        units = _units(entry)
        sec.blocks.append(Table(
            ['rank', 'effect', 'params', 'gap before', 'gap after', 'shrink', 'score'],
            [[str(r + 1), effect_name(c.get('effect'), c.get('target')),
              format_params(c.get('effect'), c.get('params'), units, c.get('target')),
              _num(c.get('gap_before')), _num(c.get('gap_after')), _pct(c.get('shrink')),
              _num(c.get('score'))] for r, c in enumerate(candidates)]))
    timing = entry.get('timing') or {}
    if timing:
        sec.blocks.append(('p', (f'Diagnosed in {_num(timing.get("seconds"))} s; its '
                                f'simulation amounts to {_num(timing.get("replays"))} '
                                'replays of the trial.')))
    return sec


def _summary_section(doc: Mapping, links: Sequence[str], verdicts_png: bytes | None) -> Section:
    entries = doc.get('trials') or []
    summary = doc.get('summary') or {}
    sec = Section('Sim-to-real gap diagnosis', 'summary')
    sec.blocks.append(('p', f'Vehicle: {doc.get("vehicle")}'))
    cal = doc.get('calibration')
    if cal:
        refs = cal.get('references') or []
        how = 'from the cache' if cal.get('cached') else 'calibrated in this run'
        sec.blocks.append(('p', f'Nominal model calibrated on {len(refs)} reference trial(s), '
                                f'{how}' + (f' ({cal["cache_file"]})'
                                            if cal.get('cache_file') else '') + '.'))
    counts = ', '.join(f'{k} {n}' for k, n in (summary.get('verdicts') or {}).items())
    sec.blocks.append(('p', (f'{len(entries)} diagnosed unit(s): {counts or "no verdict"}; '
                            f'{summary.get("errors", 0)} error(s); '
                            f'{_num(summary.get("seconds"))} s.')))
    if verdicts_png:
        sec.blocks.append(Image('verdict counts', 'plots/verdicts.png', verdicts_png))
    rows = []
    for i, e in enumerate(entries):
        v = e.get('verdict') or {}
        name = (trial_label(e), links[i])
        if 'error' in e:
            rows.append([str(i + 1), name, 'error', e['error'], '-', '-', '-', '-'])
            continue
        params = format_params(v.get('effect'), v.get('params'), _units(e), v.get('target'))
        if v.get('also'):
            params += f' + {effect_name(v["also"].get("effect"), v["also"].get("target"))}'
        rows.append([str(i + 1), name, effect_name(v.get('effect'), v.get('target')), params,
                     _num(v.get('confidence'), 2), _num(v.get('gap_before')),
                     _num(v.get('gap_after')), _pct(v.get('shrink'))])
    sec.blocks.append(Table(['#', 'trial', 'verdict', 'params (or error)', 'confidence', 'gap before',
                             'gap after', 'shrink'], rows))
    sec.blocks.append(('p', ('Gaps are normalised RMS residuals on the held-out part of each '
                            'trial (data the fit did not see); shrink = 1 - after / before.')))
    return sec


def _md(sections: Sequence[Section], level: int = 1) -> str:
    def cell(c) -> str:
        text, link = c if isinstance(c, tuple) else (c, None)
        text = str('' if text is None else text).replace('|', '\\|').replace('\n', ' ')
        return f'[{text}]({link})' if link else text

    out = []
    for k, sec in enumerate(sections):
        out.append(f'<a id="{sec.anchor}"></a>\n')
        out.append(f'{"#" * (level if k == 0 else level + 1)} {sec.title}\n')
        for b in sec.blocks:
            if isinstance(b, Table):
                out.append('| ' + ' | '.join(b.header) + ' |')
                out.append('|' + '---|' * len(b.header))
                out += ['| ' + ' | '.join(cell(c) for c in row) + ' |' for row in b.rows]
                out.append('')
            elif isinstance(b, Image):
                out.append(f'![{b.alt}]({b.file})\n')
            elif b[0] == 'h':
                out.append(f'{"#" * (level + 2)} {b[1]}\n')
            elif b[0] == 'code':
                out.append(f'`{b[1]}`\n')
            elif b[0] == 'a':
                out.append(f'[{b[1]}]({b[2]})\n')
            else:
                out.append(f'{b[1]}\n')
    return '\n'.join(out)


CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 1.5em auto;
       padding: 0 1em; color: #111; background: #fff; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.3em; border-top: 1px solid #ccc; padding-top: .6em; }
h3 { font-size: 1.05em; margin-bottom: .3em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .2em .6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
code { background: #f4f4f4; padding: .1em .3em; word-break: break-all; }
img { max-width: 100%; height: auto; display: block; margin: .4em 0; }
#plot-status { color: #555; font-size: .85em; }
"""

SCRIPT = """
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-plots-loaded', String(ok));
  document.body.setAttribute('data-plots-checked', 'true');
  var status = document.getElementById('plot-status');
  if (status) {
    status.textContent = ok === imgs.length ? 'all ' + ok + ' plots loaded'
                                            : (imgs.length - ok) + ' of ' + imgs.length
                                              + ' plots did not load';
  }
  console.log('lancelet report: ' + ok + ' of ' + imgs.length + ' plots loaded');
});
"""


def _html(sections: Sequence[Section], title: str) -> str:
    """A self-contained page: CSS, plots and script inline."""
    esc = html.escape

    def cell(c) -> str:
        text, link = c if isinstance(c, tuple) else (c, None)
        text = esc(str('' if text is None else text))
        return f'<a href="{esc(link)}">{text}</a>' if link else text

    n_images = sum(isinstance(b, Image) for s in sections for b in s.blocks)
    out = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
           f'<title>{esc(title)}</title>', f'<style>{CSS}</style></head>',
           f'<body data-plots="{n_images}" data-plots-loaded="0">',
           '<p id="plot-status">checking plots...</p>']
    for k, sec in enumerate(sections):
        tag = 'h1' if k == 0 else 'h2'
        out.append(f'<section id="{esc(sec.anchor)}"><{tag}>{esc(sec.title)}</{tag}>')
        for b in sec.blocks:
            if isinstance(b, Table):
                out.append('<table><thead><tr>' + ''.join(f'<th>{esc(h)}</th>' for h in b.header)
                           + '</tr></thead><tbody>')
                out += ['<tr>' + ''.join(f'<td>{cell(c)}</td>' for c in row) + '</tr>'
                        for row in b.rows]
                out.append('</tbody></table>')
            elif isinstance(b, Image):
                data = base64.b64encode(b.png).decode('ascii')
                out.append(f'<img alt="{esc(b.alt)}" src="data:image/png;base64,{data}">')
            elif b[0] == 'h':
                out.append(f'<h3>{esc(b[1])}</h3>')
            elif b[0] == 'code':
                out.append(f'<p><code>{esc(b[1])}</code></p>')
            elif b[0] == 'a':
                out.append(f'<p><a href="{esc(b[2])}">{esc(b[1])}</a></p>')
            else:
                out.append(f'<p>{esc(b[1])}</p>')
        out.append('</section>')
    out += [f'<script>{SCRIPT}</script>', '</body></html>', '']
    return '\n'.join(out)


def _write(path: str, data: str | bytes) -> str:
    mode = 'wb' if isinstance(data, bytes) else 'w'
    with open(path, mode) as f:
        f.write(data)
    return path


def write_report(doc: Mapping, out_dir: str, inline_max: int = 10, jobs: int = 1) -> dict:
    """Write report.md, report.html (and plots/, and trials/ for a batch of more than
    `inline_max` units) into out_dir, drawing the plots on `jobs` processes (about 1 s of
    matplotlib a trial); returns {'md', 'html', 'plots': [...], 'pages': [...]}."""
    entries = list(doc.get('trials') or [])
    os.makedirs(os.path.join(out_dir, 'plots'), exist_ok=True)
    figures = _all_figures(entries, jobs)
    sections = [_trial_section(i, e, f) for i, (e, f) in enumerate(zip(entries, figures))]
    paged = len(entries) > inline_max
    links = [f'trials/{_slug(i, e)}.html' if paged else f'#{sections[i].anchor}'
             for i, e in enumerate(entries)]
    verdicts_png = verdicts_figure(entries)
    summary = _summary_section(doc, links, verdicts_png)
    plots = []
    for sec in [summary] + sections:
        for b in sec.blocks:
            if isinstance(b, Image):
                plots.append(_write(os.path.join(out_dir, b.file), b.png))
    md_links = [f'#{s.anchor}' for s in sections]
    md = _md([_summary_section(doc, md_links, verdicts_png)] + sections)
    pages = []
    if paged:
        os.makedirs(os.path.join(out_dir, 'trials'), exist_ok=True)
        for link, sec in zip(links, sections):
            back = Section(sec.title, sec.anchor,
                           [('a', 'back to the summary', '../report.html')] + sec.blocks)
            pages.append(_write(os.path.join(out_dir, link), _html([back], sec.title)))
        page = _html([summary], 'Sim-to-real gap diagnosis')
    else:
        page = _html([summary] + sections, 'Sim-to-real gap diagnosis')
    return {'md': _write(os.path.join(out_dir, 'report.md'), md),
            'html': _write(os.path.join(out_dir, 'report.html'), page),
            'plots': plots, 'pages': pages}
