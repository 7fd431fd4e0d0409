"""The zero-phase Butterworth filter, against SciPy's."""

import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from drakecap.errors import DrakecapError
from drakecap.filters import butterworth, low_pass, zero_phase_low_pass


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("cutoff", [0.02, 0.1, 0.45, 0.9])
def test_the_filter_is_scipys(order, cutoff):
    b, a = butterworth(order, cutoff)
    b_scipy, a_scipy = butter(order, cutoff)
    np.testing.assert_allclose(b, b_scipy, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(a, a_scipy, rtol=1e-10, atol=1e-12)
    rng = np.random.default_rng(order)
    values = np.cumsum(rng.normal(size=(240, 5, 3)), axis=0) + 10.0
    ours = zero_phase_low_pass(values, order, cutoff)
    theirs = filtfilt(b_scipy, a_scipy, values, axis=0)
    assert ours.shape == values.shape
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * np.abs(values).max())


def test_low_pass_filters_a_column_and_leaves_what_it_cannot():
    t = np.arange(300) / 60.0
    slow, fast = np.sin(2 * np.pi * 0.5 * t), 0.3 * np.sin(2 * np.pi * 20.0 * t)
    filtered = low_pass(slow + fast, 6.0, 60.0)
    assert np.abs(filtered - slow)[30:-30].max() < 0.01
    np.testing.assert_array_equal(low_pass(slow[:15], 6.0, 60.0), slow[:15])
    with pytest.raises(DrakecapError, match="too few"):
        zero_phase_low_pass(slow[:15], 4, 0.2)
