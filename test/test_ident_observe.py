"""The observation model against the sensor models it stands for: what the identification and
the gap diagnosis compare a replay with must be what the sensors would have read."""
import numpy as np
import pytest
from _ident_fixtures import lancelet_doc, sensor_logs

from lancelet_ros.ident.observe import Observer
from lancelet_ros.ident.parameters import vehicle_with
from lancelet_ros.model.vehicle import Vehicle


@pytest.mark.parametrize('duty', [0.0, 0.1, 0.4])
def test_the_pitot_channel_is_the_mean_the_pitot_reads_through_its_noise(duty):
    # at rest, and steady at a low and a cruise speed (deep, all jets at one duty): the
    # pitot's logged speed averages to the model's reading of the same plant states; at rest
    # that is the rectified pressure noise, about 0.1 m/s, not zero
    params = vehicle_with(lancelet_doc(), {})
    v = Vehicle(params)
    x0 = v.initial_state(position=(0.0, 0.0, -3.0))
    dt, sub = 0.02, 4
    U = np.full((1500, len(v.actuators)), duty)
    x0[13:] = duty
    logs = list(sensor_logs(params, U, dt, [1, 2, 3], x0, sub=sub))
    steady = slice(1000, 1500)
    measured = np.mean([np.mean(np.asarray(log['u'])[steady]) for log in logs])
    tr = v.simulate(x0, np.repeat(U, sub, axis=0), dt / sub)
    X = tr.x[::sub]
    model = Observer.from_params(params).channels(X[steady], None, ['u'])['u']
    assert float(np.mean(model)) == pytest.approx(measured, abs=0.01)
    if duty == 0.0:
        assert measured > 0.05                      # what a model reading zero would miss
