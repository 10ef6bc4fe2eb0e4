"""The project's Savitzky-Golay filter (ident/savgol.py) against scipy's, which it replaces in
the diagnosis and identification to spare their processes the import of scipy.signal."""
import numpy as np
import pytest
from scipy.signal import savgol_filter as scipy_savgol

from lancelet_ros.ident.savgol import savgol_filter


@pytest.mark.parametrize('n', [9, 10, 60])          # edges meeting, odd and even
@pytest.mark.parametrize('window, polyorder', [(3, 1), (5, 1), (7, 1), (7, 3), (9, 2), (5, 0)])
def test_it_gives_scipys_values_inside_and_at_both_edges(n, window, polyorder):
    y = np.cumsum(np.random.default_rng(n + window).normal(size=n))
    for deriv in range(polyorder + 2):
        want = scipy_savgol(y, window, polyorder, deriv=deriv, delta=0.02, mode='interp')
        got = savgol_filter(y, window, polyorder, deriv=deriv, delta=0.02)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.max(np.abs(want)))


def test_a_polynomial_of_its_order_comes_back_exactly_with_its_derivative():
    t = np.arange(40) * 0.05
    y = 1.0 - 2.0 * t + 0.5 * t ** 3
    np.testing.assert_allclose(savgol_filter(y, 7, 3, delta=0.05), y, atol=1e-9)
    np.testing.assert_allclose(savgol_filter(y, 7, 3, deriv=1, delta=0.05),
                               -2.0 + 1.5 * t ** 2, atol=1e-9)


@pytest.mark.parametrize('args, word', [((np.zeros(10), 4, 1), 'odd'),
                                        ((np.zeros(10), 5, 5), 'polyorder'),
                                        ((np.zeros(4), 5, 1), 'longer'),
                                        ((np.zeros((3, 3)), 3, 1), '1-D')])
def test_bad_arguments_are_named(args, word):
    with pytest.raises(ValueError, match=word):
        savgol_filter(*args)
