"""trial.png: what a user looks at first after a trial (matplotlib, Agg, no display needed).

Six panels against time, truth (line) and measurement (dots) overlaid where both exist:
depth; roll, pitch, yaw; body rates p, q, r; speed u; commands; true thrust.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np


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
