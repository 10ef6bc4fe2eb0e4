"""The gap report: what report.md and report.html show for hand-built diagnosis entries, and
that report.html renders with every plot in a real headless browser (Debian's chromium).

The entries are what a diagnosis of a vehicle carrying extra weight would give: the measured
depth drifts down (1.2 cm/s of sinking) away from the nominal model's dive, a buoyancy offset
closes most of the held-out gap, extra drag (the effect that hides it) only part of it.
"""
import base64
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from lancelet_ros.gap import batch, report

SPLIT = 28.0          # s, start of the held-out part
DURATION = 40.0       # s


def sinking_entry(path='trials/AddWeight_0.csv', seed=0, drift=0.012):
    """A diagnosed trial: the nominal dive to 1 m, the measured depth sinking `drift` m/s
    more, a buoyancy offset of -0.45 N as the verdict."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, DURATION + 1e-9, 0.1)
    dive = np.where(t > 2.0, 1.0 - np.exp(-(t - 2.0) / 6.0), 0.0)            # m
    depth_meas = dive + drift * t + rng.normal(0.0, 0.005, t.size)
    pitch_nom = np.where(t > 2.0, 0.08 * np.exp(-(t - 2.0) / 3.0), 0.0)      # rad
    pitch_meas = pitch_nom + 0.01 + rng.normal(0.0, 0.002, t.size)
    u_nom = np.where(t > 2.0, 0.3 * (1.0 - np.exp(-(t - 2.0) / 2.0)), 0.0)   # m/s
    series = {'t': t.tolist(), 'split': SPLIT, 'channels': {
        'depth': {'measured': depth_meas.tolist(), 'nominal': dive.tolist(),
                  'corrected': (dive + 0.0118 * t).tolist(), 'unit': 'm'},
        'pitch': {'measured': pitch_meas.tolist(), 'nominal': pitch_nom.tolist(),
                  'corrected': (pitch_nom + 0.009).tolist(), 'unit': 'rad'},
        'u': {'measured': (0.97 * u_nom + rng.normal(0, 0.004, t.size)).tolist(),
              'nominal': u_nom.tolist(), 'corrected': (0.975 * u_nom).tolist(), 'unit': 'm/s'},
    }}
    spans = [(0.0, 2.0), (2.0, 15.0), (15.0, 28.0), (28.0, 40.0)]
    cells = {'depth': [0.01, 0.18, 0.30, 0.37], 'pitch': [0.0, 0.05, 0.02, 0.02],
             'u': [0.0, 0.03, 0.01, 0.01]}
    segments = [{'t_start': a, 't_end': b, 'channel': ch, 'share': cells[ch][k]}
                for ch in cells for k, (a, b) in enumerate(spans)]

    def candidate(effect, target, params, after, score):
        return {'effect': effect, 'target': target, 'params': params, 'gap_before': 0.62,
                'gap_after': after, 'shrink': 1.0 - after / 0.62, 'score': score}

    candidates = [candidate('buoyancy_offset', None, {'force': -0.45}, 0.07, -812.0),
                  candidate('drag_scale', None, {'factor': 1.6}, 0.38, -401.0),
                  candidate('sensor_bias', 'depth', {'bias': 0.25}, 0.41, -377.0),
                  candidate('cg_offset', None, {'x': 0.0, 'y': 0.0, 'z': -0.002}, 0.55, -90.0),
                  candidate('thrust_loss', 'jet2', {'fraction': 0.1}, 0.6, -12.0)]
    best = candidates[0]
    return {'trial': path,
            'where': {'channels': [{'channel': 'depth', 'share': 0.86},
                                   {'channel': 'pitch', 'share': 0.09},
                                   {'channel': 'u', 'share': 0.05}],
                      'segments': segments,
                      'dof': [{'dof': d, 'share': s} for d, s in (
                          ('heave', 0.78), ('pitch', 0.12), ('surge', 0.06), ('roll', 0.02),
                          ('sway', 0.01), ('yaw', 0.01))]},
            'candidates': candidates,
            'verdict': {k: best[k] for k in ('effect', 'target', 'params', 'gap_before',
                                             'gap_after', 'shrink')} | {'confidence': 0.94},
            'series': series,
            'timing': {'seconds': 14.2, 'replays': 180.0}}


def normal_entry(path='trials/Normal_3.csv'):
    entry = sinking_entry(path, seed=1, drift=0.0)
    entry['verdict'] = {'effect': 'none', 'target': None, 'params': {}, 'confidence': 0.9,
                        'gap_before': 0.04, 'gap_after': 0.04, 'shrink': 0.0}
    return entry


def batch_doc(entries):
    return batch.plain(batch.document('config/vehicles/lancelet_4jet.yaml', None, entries,
                                      31.5))


def _pngs_in_html(text):
    return re.findall(r'<img alt="[^"]*" src="data:image/png;base64,([A-Za-z0-9+/=]+)">', text)


PNG = b'\x89PNG\r\n\x1a\n'


def _read(path):
    with open(path) as f:
        return f.read()


# ---- the text ------------------------------------------------------------------------------

def test_verdict_lines_say_effect_numbers_and_the_held_out_gap():
    entry = sinking_entry()
    assert report.verdict_text(entry) == ('buoyancy_offset force=-0.45 N, confidence 0.94; '
                                          'held-out gap 0.62 -> 0.07 (89% closed)')
    entry['verdict'].update(effect='sensor_bias', target='depth', params={'bias': 0.25},
                            also={'effect': 'thrust_loss', 'target': 'jet2',
                                  'params': {'fraction': 0.1}})
    assert report.verdict_text(entry).startswith(
        'sensor_bias:depth bias=0.25 m + thrust_loss:jet2 fraction=0.1, confidence 0.94;')
    assert report.verdict_text(normal_entry()).startswith('none: the gap is within the noise')
    entry['verdict'].update(effect='unexplained', gap_before=0.5)
    assert report.verdict_text(entry).startswith('unexplained: a significant gap (held-out 0.5)')
    assert report.verdict_text({'trial': 'x.csv', 'error': 'x.csv: truncated at row 12'}) == \
        'error: x.csv: truncated at row 12'


def test_the_markdown_has_a_summary_row_per_trial_and_a_section_with_plots_per_trial(
        tmp_path):
    entries = [sinking_entry(), {'trial': 'trials/broken.csv',
                                 'error': 'trials/broken.csv: no column `depth`'},
               normal_entry()]
    paths = report.write_report(batch_doc(entries), str(tmp_path))
    md = _read(paths['md'])
    head = md.split('<a id="trial-001">')[0]
    rows = [line for line in head.splitlines() if re.match(r'\| [0-9]+ \|', line)]
    assert len(rows) == 3
    assert '[AddWeight_0.csv](#trial-001) | buoyancy_offset | force=-0.45 N | 0.94 | 0.62 | ' \
           '0.07 | 89% |' in rows[0]
    assert '| error | trials/broken.csv: no column `depth` |' in rows[1]
    assert '| none |' in rows[2]
    assert '3 diagnosed unit(s): buoyancy_offset 1, none 1; 1 error(s); 31.5 s.' in md
    for k, name in ((1, 'AddWeight_0'), (3, 'Normal_3')):
        for kind in ('series', 'where', 'candidates'):
            ref = f'plots/{k:03d}_{name}_{kind}.png'
            assert f']({ref})' in md
            with open(tmp_path / ref, 'rb') as f:
                assert f.read(8) == PNG
    assert '](plots/002_' not in md                 # the error entry has no plots
    assert 'Not diagnosed: trials/broken.csv: no column `depth`' in md
    # candidates ranked as given, the hidden-behind effect second
    first = md.split('<a id="trial-001">')[1]
    ranks = re.findall(r'\| ([0-9]) \| (\S+) \| .* \| 0.62 \| ([0-9.]+) \|', first)
    assert ranks[:3] == [('1', 'buoyancy_offset', '0.07'), ('2', 'drag_scale', '0.38'),
                         ('3', 'sensor_bias:depth', '0.41')]
    assert len(paths['plots']) == 7                 # 3 per diagnosed trial + the verdicts


def test_the_html_is_self_contained_and_escapes_what_it_is_given(tmp_path):
    entries = [sinking_entry(), {'trial': 'a<b>.csv', 'error': 'a<b>.csv: <script>x</script>'}]
    text = _read(report.write_report(batch_doc(entries), str(tmp_path))['html'])
    assert '<script>x</script>' not in text and '&lt;script&gt;x&lt;/script&gt;' in text
    images = _pngs_in_html(text)
    assert len(images) == text.count('<img ') == 4   # series, where, candidates, verdicts
    assert all(base64.b64decode(b)[:8] == PNG for b in images)
    assert f'data-plots="{len(images)}"' in text
    assert not re.search(r'(src|href)="(?!data:|#)', text)   # nothing fetched, no link out
    assert 'http:' not in text and 'https:' not in text and '<link' not in text


def test_each_panel_shades_the_held_out_part_from_the_split_to_the_end():
    fig = report.series_plot(sinking_entry())
    axes = fig.axes
    assert [ax.get_title(loc='left') for ax in axes] == [
        'depth, 86% of the residual', 'pitch, 9% of the residual', 'u, 5% of the residual']
    assert axes[0].yaxis_inverted()                   # depth positive down
    assert axes[1].get_ylabel() == 'pitch (deg)'      # radians shown in degrees
    for ax in axes:
        assert ax.get_xlim() == (0.0, DURATION)
        [span] = [p for p in ax.patches if p.get_label() == 'held out']
        assert (span.get_x(), span.get_x() + span.get_width()) == (SPLIT, DURATION)
        labels = {line.get_label(): line for line in ax.get_lines()}
        assert set(labels) == {'measured', 'nominal model', 'corrected model'}
    pitch = {line.get_label(): line.get_ydata() for line in axes[1].get_lines()}
    # the corrected model's 0.009 rad offset, in degrees
    assert np.mean(pitch['corrected model'] - pitch['nominal model']) == pytest.approx(
        np.degrees(0.009))


def test_a_large_batch_gets_a_page_per_trial_linked_from_the_summary(tmp_path):
    entries = [sinking_entry('trials/a/trial.csv'), normal_entry('trials/b/trial.csv')]
    paths = report.write_report(batch_doc(entries), str(tmp_path), inline_max=1)
    summary = _read(paths['html'])
    assert len(_pngs_in_html(summary)) == 1         # only the verdict counts
    links = re.findall(r'<a href="(trials/[^"]+)">', summary)
    assert links == ['trials/001_trial.html', 'trials/002_trial.html']
    assert [os.path.relpath(p, tmp_path) for p in paths['pages']] == links
    for link in links:
        page = _read(tmp_path / link)
        assert len(_pngs_in_html(page)) == 3 and '<a href="../report.html">' in page


# ---- in a real browser ---------------------------------------------------------------------

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--hide-scrollbars']


def _chromium(html_path, tmp_path, *action):
    profile = tmp_path / 'profile'
    profile.mkdir(exist_ok=True)
    cmd = [CHROMIUM, *FLAGS, f'--user-data-dir={profile}', '--enable-logging=stderr', '--v=0',
           '--virtual-time-budget=5000', *action, f'file://{html_path}']
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, 'HOME': str(tmp_path)})


def render(html_path, tmp_path):
    """(the DOM after scripts, console lines, screenshot as an RGB array) of a page."""
    import matplotlib.image
    dom = _chromium(html_path, tmp_path, '--dump-dom')
    assert dom.returncode == 0, dom.stderr[-2000:]
    shot = tmp_path / 'shot.png'
    run = _chromium(html_path, tmp_path, f'--screenshot={shot}', '--window-size=1200,1600')
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    console = [line for line in (dom.stderr + run.stderr).splitlines() if 'CONSOLE' in line]
    return dom.stdout, console, matplotlib.image.imread(str(shot))[..., :3]


def _share_of(rgb, hex_color, tol=0.03):
    c = np.array([int(hex_color[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    return float((np.abs(rgb - c).max(axis=2) < tol).mean())


@pytest.mark.skipif(CHROMIUM is None, reason='no chromium on this machine (.ci/run installs '
                                             "Debian's chromium where apt-get exists)")
def test_report_html_renders_every_plot_in_headless_chromium(tmp_path):
    doc = batch_doc([sinking_entry(), normal_entry()])
    html_path = report.write_report(doc, str(tmp_path / 'out'))['html']
    dom, console, rgb = render(html_path, tmp_path)
    # the page's own script counted every plot decoded (naturalWidth > 0)
    assert 'data-plots="7"' in dom and 'data-plots-loaded="7"' in dom
    assert 'all 7 plots loaded' in dom
    assert any('lancelet report: 7 of 7 plots loaded' in line for line in console), console
    # the screenshot is a page, not a blank: text, and the plots' own colours
    assert rgb.std() > 0.05
    assert _share_of(rgb, '#ffffff') < 0.95
    assert _share_of(rgb, report.CORRECTED) > 1e-3        # bars and the corrected model
    assert _share_of(rgb, report.HELD_OUT) > 1e-3         # the shaded held-out part


@pytest.mark.skipif(CHROMIUM is None, reason='no chromium on this machine')
def test_a_plot_that_does_not_decode_is_caught_by_the_page(tmp_path):
    """The same check fails on a page whose first plot is not a PNG."""
    html_path = report.write_report(batch_doc([sinking_entry()]), str(tmp_path / 'out'))['html']
    text = _read(html_path)
    first = _pngs_in_html(text)[0]
    broken = base64.b64encode(b'not a png' * 10).decode()
    with open(html_path, 'w') as f:
        f.write(text.replace(first, broken, 1))
    dom = _chromium(html_path, tmp_path, '--dump-dom').stdout
    assert 'data-plots="3"' in dom and 'data-plots-loaded="2"' in dom
    assert '1 of 3 plots did not load' in dom


def test_the_report_of_the_json_file_drawn_on_two_processes_is_the_same_report(tmp_path):
    """From the --json file (a JSON round trip) and with the plots drawn on 2 processes, the
    report is byte for byte the one drawn here from memory."""
    doc = batch_doc([sinking_entry(), normal_entry()])
    a = report.write_report(doc, str(tmp_path / 'a'))
    b = report.write_report(json.loads(json.dumps(doc)), str(tmp_path / 'b'), jobs=2)
    assert _read(a['md']) == _read(b['md'])
    assert _read(a['html']) == _read(b['html'])
