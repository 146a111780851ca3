"""The pulse stage as the package mpc.friction.pulse: it reproduces the old module's behaviour
bit for bit (recorded before the refactoring, tests/mpc/_mpc_pulse_cases.py), the old module path
is a deprecated alias, the slew limit selects the policy, and a policy class can be given."""

import importlib
import sys
import warnings

import numpy as np
import pytest

import mpc
from mpc import MPCTypeError, PulsePositioner
from mpc.friction import pulse as package
from mpc.friction.pulse import FreePolicy, Phase, SlewLimitedPolicy, Stop

from _mpc_pulse_cases import CASES, RECORDING, default_band, run_case


@pytest.fixture(scope="module")
def band():
    return default_band()


@pytest.fixture(scope="module")
def recording():
    with np.load(RECORDING) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("case", list(CASES))
def test_the_package_reproduces_the_old_module_bit_for_bit(band, recording, case):
    u, y = run_case(case, band)
    np.testing.assert_array_equal(u, recording[case + "/u"])
    np.testing.assert_array_equal(y, recording[case + "/y"])
    assert np.ptp(u) > 0.5          # the case exercises pulses, not only a resting piston


def test_the_old_module_path_is_a_deprecated_alias_of_the_same_objects():
    sys.modules.pop("mpc.pulse", None)
    with pytest.warns(DeprecationWarning, match="mpc.friction.pulse"):
        old = importlib.import_module("mpc.pulse")
    for name in old.__all__:
        assert getattr(old, name) is getattr(package, name), name
    assert mpc.PulsePositioner is package.PulsePositioner


def test_the_slew_limit_selects_the_policy_and_a_given_policy_wins():
    st = PulsePositioner()
    assert type(st.new_state(0.04).policy) is FreePolicy
    assert type(st.new_state(0.04, du=0.5, w=0.715).policy) is SlewLimitedPolicy
    assert type(PulsePositioner(stop_rule=True).new_state(0.04).policy) is SlewLimitedPolicy

    class NoStoppingRule(SlewLimitedPolicy):
        def worth_firing(self, e, d, expected):
            return True

    state = PulsePositioner(policy=NoStoppingRule).new_state(0.04, du=0.5, w=0.715)
    assert type(state.policy) is NoStoppingRule and state.settings.stop_rule
    with pytest.raises(MPCTypeError, match="policy"):
        PulsePositioner(policy=object)
    with pytest.raises(MPCTypeError, match="policy"):
        PulsePositioner(policy=FreePolicy(st))


def test_phases_and_stop_reasons_compare_equal_to_their_names():
    assert Phase.BRAKE == "brake" and str(Phase.PRELOAD) == "preload"
    assert Stop.NO_CLOSER_LANDING == "no closer landing" and f"{Stop.MAX_WORSE}" == "max_worse"


def test_rest_mm_decides_what_counts_as_a_breakaway():
    for rest_mm, moved in ((0.002, True), (0.01, False)):
        state = PulsePositioner().new_state(0.04, rest_mm=rest_mm)
        state.in_flight = package.InFlight(1.0, 0.2, start=100.0, error=1.0, expected=0.5, crossing=False, warm=False)
        state.observe(100.005, 101.0)          # 5 µm
        assert state.maps[1.0].obs[-1].moved is moved
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert state.maps[1.0].fails == (0 if moved else 1)
