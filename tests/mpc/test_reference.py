"""paper_reference and StepReference."""

import dataclasses
import re

import numpy as np
import pytest

from mpc import MPCValueError, StepReference, paper_reference


def test_paper_reference_shape_like_figure_6():
    ref = paper_reference()
    assert 12.0 <= ref.duration <= 20.0
    levels = [lv for _, _, lv in ref.plateaus]
    assert len(levels) >= 4 and all(0.0 < lv < 500.0 for lv in levels)
    assert max(levels) - min(levels) >= 250.0              # across the stroke
    assert np.any(np.diff(levels) > 0) and np.any(np.diff(levels) < 0)
    assert all(e - s >= 2.0 for s, e, _ in ref.plateaus)   # long enough to settle
    # crosses the friction bumps at 120 and 380 mm
    for bump in (120.0, 380.0):
        assert any(min(a, b) < bump < max(a, b) for a, b in zip(levels[:-1], levels[1:]))


def test_step_reference_is_callable_on_scalars_and_arrays():
    ref = StepReference(levels=(1.0, 2.0, 3.0), durations=(1.0, 0.5, 2.0))
    assert ref(0.0) == 1.0 and ref(0.999) == 1.0 and ref(1.0) == 2.0 and ref(1.6) == 3.0
    assert ref(-1.0) == 1.0 and ref(100.0) == 3.0
    np.testing.assert_array_equal(ref(np.array([0.5, 1.2, 3.0])), [1.0, 2.0, 3.0])
    assert ref.duration == 3.5
    assert ref.plateaus == ((0.0, 1.0, 1.0), (1.0, 1.5, 2.0), (1.5, 3.5, 3.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.levels = (0.0,)


@pytest.mark.parametrize(
    "levels, durations, match",
    [((), (), "levels"), ((1.0,), (1.0, 2.0), "same length"), ((1.0,), (0.0,), "duration"),
     ((float("nan"),), (1.0,), "levels")],
)
def test_step_reference_validation(levels, durations, match):
    with pytest.raises(MPCValueError, match=rf"\b{re.escape(match)}\b"):
        StepReference(levels=levels, durations=durations)


def test_paper_reference_rejects_bad_plateau():
    with pytest.raises(MPCValueError, match=r"\bplateau\b"):
        paper_reference(plateau=-1.0)
