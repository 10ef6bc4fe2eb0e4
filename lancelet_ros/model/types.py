"""What a simulation returns and how it fails, shared by the vehicle, its integrators and the
batch runner (none of them imports another for these)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lancelet_ros.errors import InputError


class SimulationError(InputError):
    """A NaN/inf input or state, or a diverged integration; names the time and the state."""

    def __init__(self, message: str, t: float, x: np.ndarray, u: np.ndarray | None = None):
        self.t, self.x, self.u = float(t), np.array(x, dtype=float), u
        state = np.array2string(self.x, precision=4, max_line_width=200)
        text = f'{message} at t = {self.t:.6g} s; state x = {state}'
        if u is not None:
            text += f'; input u = {np.array2string(np.asarray(u), precision=4)}'
        super().__init__(text)


@dataclass
class Trajectory:
    """Samples of a simulation; u[k] is the input held from t[k] to t[k+1]."""
    t: np.ndarray            # (N,) s
    x: np.ndarray            # (N, n_state)
    u: np.ndarray            # (N, n_u)
    nu_dot: np.ndarray       # (N, 6) body accelerations at the samples
    thrust: np.ndarray       # (N, n_thr) N
    nu_r: np.ndarray         # (N, 6) velocity relative to the water
