"""Plotting helper and bench demo."""

import numpy as np
import pytest

from plant import PlantValueError
from plant.demo import run_bench_demo
from plant.plotting import plot_bench


def test_bench_demo_writes_a_png_plot(tmp_path):
    path = run_bench_demo(tmp_path / "out")
    assert path.parent == tmp_path / "out" and path.suffix == ".png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 10_000


def test_plot_bench_draws_position_pressures_and_command():
    t = np.linspace(0, 1, 11)
    fig = plot_bench(t, 250 + t, 4e5 + t, 4e5 - t, 5 + t)
    axes = fig.axes
    assert len(axes) == 3
    assert len(axes[1].get_lines()) == 2
    np.testing.assert_allclose(axes[0].get_lines()[0].get_ydata(), 250 + t)
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_plot_bench_rejects_mismatched_lengths():
    with pytest.raises(PlantValueError, match=r"\bP2\b"):
        plot_bench([0, 1], [0, 1], [1, 2], [1], [5, 5])
