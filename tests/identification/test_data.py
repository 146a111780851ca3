import re

import numpy as np
import pytest

from identification import IOData


def make(n=100):
    rng = np.random.default_rng(0)
    return IOData(5.0 + rng.standard_normal(n), 250.0 + np.cumsum(rng.standard_normal(n)), 0.01, description="x")


def test_iodata_is_frozen_and_read_only():
    d = make()
    with pytest.raises(AttributeError, match="'Ts'"):
        d.Ts = 0.02  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        d.u[0] = 1.0


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(u=np.ones(5), y=np.ones(4), Ts=0.01), "equal lengths"),
        (dict(u=[1.0, np.nan, 2.0], y=[1.0, 2.0, 3.0], Ts=0.01), "u must be finite"),
        (dict(u=[1.0, 2.0, 3.0], y=[1.0, np.inf, 3.0], Ts=0.01), "y must be finite"),
        (dict(u=np.ones((3, 2)), y=np.ones((3, 2)), Ts=0.01), "u must be 1-D"),
        (dict(u=[1.0, 2.0], y=[1.0, 2.0], Ts=0.0), "Ts"),
        (dict(u=[1.0, 2.0], y=[1.0, 2.0], Ts=-1.0), "Ts"),
        (dict(u=[1.0], y=[1.0], Ts=0.01), "at least 2"),
    ],
)
def test_invalid_iodata_raises_value_error_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"\b{re.escape(name)}\b"):
        IOData(**kwargs)


def test_detrend_removes_means_or_given_offsets_and_returns_them():
    d = make()
    dd, (uo, yo) = d.detrend()
    assert abs(dd.u.mean()) < 1e-12 and abs(dd.y.mean()) < 1e-12
    assert np.allclose(dd.u + uo, d.u) and np.allclose(dd.y + yo, d.y)
    d5, (uo5, yo5) = d.detrend(u_offset=5.0, y_offset=0.0)
    assert (uo5, yo5) == (5.0, 0.0)
    assert np.allclose(d5.u, d.u - 5.0) and np.array_equal(d5.y, d.y)


def test_split_partitions_the_samples_in_order():
    d = make(100)
    a, b = d.split(0.7)
    assert (a.n, b.n) == (70, 30)
    assert np.array_equal(np.concatenate([a.u, b.u]), d.u)
    assert a.Ts == d.Ts
    with pytest.raises(ValueError, match=r"\bfraction\b"):
        d.split(1.0)
    with pytest.raises(ValueError, match=r"\bfraction\b"):
        d.split(0.001)


def test_save_and_load_round_trip_keeps_samples_and_metadata(tmp_path):
    d = IOData([4.0, 5.0, 6.0], [1.0, 2.0, 4.0], 0.02, description="bench run", u_unit="V", y_unit="mm")
    p = tmp_path / "run.npz"
    d.save(p)
    e = IOData.load(p)
    assert np.array_equal(e.u, d.u) and np.array_equal(e.y, d.y)
    assert (e.Ts, e.description, e.u_unit, e.y_unit) == (0.02, "bench run", "V", "mm")


def test_load_rejects_a_foreign_npz(tmp_path):
    p = tmp_path / "other.npz"
    np.savez(p, a=np.ones(3))
    with pytest.raises(ValueError, match="not an IOData"):
        IOData.load(p)
