"""What is computed once and kept in the cache folder between runs."""

import numpy as np
import pytest

from drakecap.io.cache import kept_array


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKECAP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_a_kept_array_is_computed_once_per_input(empty_cache):
    calls = []

    def compute(value):
        calls.append(value)
        return np.array([value, 2.0 * value])

    first = kept_array("lengths", [b"model A"], lambda: compute(1.0))
    again = kept_array("lengths", [b"model A"], lambda: compute(99.0))
    other = kept_array("lengths", [b"model B"], lambda: compute(3.0))
    np.testing.assert_array_equal(first, [1.0, 2.0])
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(other, [3.0, 6.0])
    assert calls == [1.0, 3.0]
    assert not list(empty_cache.rglob("*.part"))


def test_a_cache_that_cannot_be_written_or_read_costs_a_computation(empty_cache):
    empty_cache.write_text("a file where the folder should be")
    assert kept_array("lengths", [b"model A"], lambda: np.ones(2)).tolist() == [1.0, 1.0]
    empty_cache.unlink()
    kept_array("lengths", [b"model A"], lambda: np.ones(2))
    entry, = (empty_cache / "computed").glob("lengths-*.npy")
    entry.write_bytes(b"half a file")
    assert kept_array("lengths", [b"model A"], lambda: np.full(2, 5.0)).tolist() == [5.0, 5.0]
