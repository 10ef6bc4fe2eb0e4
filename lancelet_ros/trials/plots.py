"""The figures a user looks at first (matplotlib, Agg, no display needed).

trial.png (`lancelet trial`, `plot_trial`): six panels against time, truth (line) and
measurement (dots) overlaid where both exist: depth; roll, pitch, yaw; body rates p, q, r;
speed u; commands; true thrust.
plots.png (`lancelet sim`, `plot_run`): depth, attitude, speed, jet thrust and duty from a
recording's arrays (`recording.recorded_arrays`), truth solid, estimate dashed.
"""
from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np

_preload: threading.Thread | None = None


def preload() -> None:
    """Import matplotlib (Agg) in a background thread, for a caller with other work first:
    `lancelet sim` starts it before building the node stack, whose set-up (module imports,
    DDS discovery) hides the half second matplotlib takes to import, so the plot at the end of
    the run does not wait for it. Idempotent; plot_run and plot_trial work without it."""
    global _preload
    if _preload is None:
        _preload = threading.Thread(target=_import_matplotlib, name='matplotlib-import',
                                    daemon=True)
        _preload.start()


def _import_matplotlib() -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot


def plot_trial(trial: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray], path: str,
               title: str = '') -> str:
    """Write the overview figure to `path` (PNG); returns the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t, tt = trial['t'], truth['t']
    fig, ax = plt.subplots(6, 1, figsize=(10, 14), sharex=True)
    meas = {'s': 2, 'alpha': 0.5}

    ax[0].plot(tt, truth['depth'], 'k-', label='true')
    ax[0].scatter(t, trial['depth'], c='tab:blue', label='static port', **meas)
    ax[0].invert_yaxis()
    ax[0].set_ylabel('depth (m)')

    colors = ('tab:red', 'tab:green', 'tab:blue')
    for c, name in zip(colors, ('roll', 'pitch', 'yaw')):
        ax[1].plot(tt, np.degrees(truth[name]), '-', color=c, label=f'{name} true')
        ax[1].scatter(t, np.degrees(trial[name]), color=c, **meas)
    ax[1].set_ylabel('attitude (deg, ZYX)')

    for c, name in zip(colors, ('p', 'q', 'r')):
        ax[2].plot(tt, np.degrees(truth[name]), '-', color=c, label=f'{name} true')
        ax[2].scatter(t, np.degrees(trial[name]), color=c, **meas)
    ax[2].set_ylabel('rate (deg/s)')

    ax[3].plot(tt, truth['u'], 'k-', label='u true')
    ax[3].plot(tt, truth['v'], '-', color='0.6', label='v true')
    ax[3].plot(tt, truth['w'], '--', color='0.6', label='w true')
    ax[3].scatter(t, trial['u'], c='tab:blue', label='u pitot', **meas)
    ax[3].set_ylabel('speed (m/s)')

    for name in trial:
        if name.startswith('cmd_'):
            ax[4].step(t, trial[name], where='post', label=name[4:])
    ax[4].set_ylabel('command (duty / rad)')

    for name in truth:
        if name.startswith('thrust_'):
            ax[5].plot(tt, truth[name], label=name[7:])
    ax[5].set_ylabel('thrust (N)')
    ax[5].set_xlabel('t (s)')

    for a in ax:
        a.grid(True, alpha=0.3)
        handles, _labels = a.get_legend_handles_labels()
        if handles:
            a.legend(loc='upper right', fontsize=7, ncol=min(4, len(handles)),
                     markerscale=3)
    fig.suptitle(title or 'trial', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_run(path: str, a: dict, trial: dict, truth: dict, segments: list[dict],
             title: str) -> str:
    """plots.png: depth, attitude, speed, thrust and duty; truth solid, estimate dashed."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from lancelet_ros.model import quaternion as Q
    fig, ax = plt.subplots(5, 1, figsize=(11, 14), sharex=True)
    tt = a['truth_t']
    ax[0].plot(tt, -a['truth_pos'][:, 2], 'k-', lw=1.2, label='true')
    ax[0].plot(a['est_t'], a['est_depth'], '--', color='tab:blue', lw=1, label='estimate')
    sp = [(t, float(kv['setpoint_depth'])) for t, kv in a['control'] if 'setpoint_depth' in kv]
    if sp:
        ax[0].plot(*zip(*sp), '.', color='tab:orange', ms=2, label='setpoint')
    ax[0].invert_yaxis()
    ax[0].set_ylabel('depth (m)')

    e_true = Q.to_euler(a['truth_q']) if len(tt) else np.zeros((0, 3))
    e_est = Q.to_euler(a['att_q']) if len(a['att_t']) else np.zeros((0, 3))
    for j, (name, c) in enumerate(zip(('roll', 'pitch', 'yaw'),
                                      ('tab:red', 'tab:green', 'tab:blue'))):
        ax[1].plot(tt, np.degrees(np.unwrap(e_true[:, j])), '-', color=c, lw=1.2,
                   label=f'{name} true')
        ax[1].plot(a['att_t'], np.degrees(np.unwrap(e_est[:, j])), '--', color=c, lw=1,
                   label=f'{name} estimate')
    ax[1].set_ylabel('attitude (deg, ZYX, unwrapped)')

    ax[2].plot(truth['t'], truth['u'], 'k-', lw=1.2, label='u true (ground)')
    ax[2].plot(a['est_t'], a['est_speed'], '--', color='tab:blue', lw=1,
               label='speed estimate (pitot)')
    ax[2].plot(a['est_t'], a['est_depth_rate'], ':', color='tab:purple', lw=1,
               label='depth rate estimate')
    ax[2].set_ylabel('speed (m/s)')

    for j, name in enumerate(n for n in truth if n.startswith('thrust_')):
        ax[3].plot(a['jets_t'], a['jets_thrust'][:, j], lw=1, label=f'{name[7:]} true')
    ax[3].set_ylabel('jet thrust (N)')
    for name, values in trial.items():
        if name.startswith('cmd_'):
            ax[4].step(trial['t'], values, where='post', lw=1, label=name[4:])
    ax[4].set_ylabel('duty (motor/duty)')
    ax[4].set_xlabel('t (s)')
    names = [(s['t'], s['segment'] or s['mode']) for s in segments]
    for a_ in ax:
        for t, _ in names:
            a_.axvline(t, color='0.7', lw=0.6)
        a_.grid(True, alpha=0.3)
        h, _ = a_.get_legend_handles_labels()
        if h:
            a_.legend(loc='upper right', fontsize=7, ncol=min(3, len(h)))
    for t, n in names:
        ax[0].text(t, ax[0].get_ylim()[1], n, fontsize=6, rotation=90, va='top', ha='right')
    fig.suptitle(title, fontsize=10)
    # fixed margins (what tight_layout gives this figure): tight_layout draws the whole
    # figure once more to measure it, 40% of the plot's time
    fig.subplots_adjust(left=0.08, right=0.98, top=0.96, bottom=0.04, hspace=0.08)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
