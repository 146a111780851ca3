import numpy as np
import pytest

from ident_helpers import A_INT, A_STABLE, A_STAR, B_INC, B_STABLE, LinearPlant
from identification import IdentificationResult, identify_plant
from mpc import StepResponse


def test_pipeline_recovers_a_noise_free_integrating_plant_exactly():
    plant = LinearPlant(A_INT, B_INC)
    res = identify_plant(plant, Ts=0.01, seed=0, order=2, n=2000, method="arx")
    assert isinstance(res, IdentificationResult)
    assert np.allclose(res.model.a, A_INT, atol=1e-9) and np.allclose(res.model.b, B_INC, atol=1e-9)
    res_oe = identify_plant(plant, Ts=0.01, seed=0, order=2, n=2000)  # default: OE
    assert res_oe.model.method == "oe" and np.allclose(res_oe.model.f, A_STAR, atol=1e-8)
    assert res_oe.fit_percent >= 99.9
    assert res.fit_percent >= 99.9 and res.fit_increments >= 99.9
    sr = res.step_response
    assert isinstance(sr, StepResponse) and sr.integrating and sr.N == 100
    assert np.isclose(sr.increments[-1], B_INC.sum() / A_STAR.sum(), rtol=1e-6)
    # two separate experiments with different excitation
    est, val = res.data.estimation, res.data.validation
    assert est.n == val.n == 2000 and not np.array_equal(est.u, val.u)
    assert "seed=0" in est.description and "seed=1" in val.description
    assert np.all(np.abs(est.y - 250.0) < 240.0)


def test_pipeline_with_measurement_noise_oe_fits_and_arx_increment_form_is_biased():
    # white position noise becomes (1 - q^-1) e on the increments: ARX's equation error
    # is coloured and its estimate biased, OE's simulation error is not
    res = identify_plant(LinearPlant(A_INT, B_INC, out_noise=0.05, seed=3), order=2, n=3000, method="oe", orders=[1, 2, 3])
    res_arx = identify_plant(LinearPlant(A_INT, B_INC, out_noise=0.05, seed=3), order=2, n=3000, method="arx")
    true_gain = B_INC.sum() / A_STAR.sum()
    assert res.fit_percent > 99.0
    assert abs(res.step_response.increments[-1] - true_gain) < 0.01 * true_gain
    assert res_arx.fit_percent < res.fit_percent - 3.0
    assert abs(res_arx.step_response.increments[-1] - true_gain) > 0.05 * true_gain
    assert res.selection is not None and len(res.selection.rows) == 3
    assert res.selection.order[:2] == (2, 2)


def test_pipeline_on_a_stable_plant_uses_the_direct_form():
    plant = LinearPlant(A_STABLE, B_STABLE, x0=0.1)
    res = identify_plant(plant, order=2, n=1500, integrating=False, kp=None, guard=None, x0=0.1, method="oe")
    assert not res.step_response.integrating
    assert np.allclose(res.model.f, A_STABLE, atol=1e-8)
    assert res.model.y_offset == pytest.approx(100.0)
    assert res.fit_percent > 99.9


def test_pipeline_rejects_bad_arguments():
    plant = LinearPlant(A_INT, B_INC)
    with pytest.raises(ValueError, match=r"\border\b"):
        identify_plant(plant, order=0)
    with pytest.raises(ValueError, match=r"\bvalidation_seed\b"):
        identify_plant(plant, seed=3, validation_seed=3)
    with pytest.raises(ValueError, match=r"\bmethod\b"):
        identify_plant(plant, method="armax")


class _Unstable:
    """``y(t+1) = 1.05·y(t) + (u − 5)``: a pole at 1.05, which no loop of kp = 0.003 holds."""

    def __init__(self):
        self.y = 100.0

    def reset(self, *args):
        self.y = 100.0

    def step(self, u, Ts):
        self.y = 1.05 * self.y + (u - 5.0)
        return self.y


def test_an_unstable_plant_is_reported_as_unstable_not_as_poor_excitation():
    from identification import IdentificationValueError

    with pytest.raises(IdentificationValueError, match=r"^the plant is unstable in the estimation experiment: "
                                                       r"its output left the guard range \[60, 440\]"):
        identify_plant(_Unstable(), Ts=0.01, seed=0, n=600)
    with pytest.raises(IdentificationValueError, match=r"^the plant is unstable .*grew from"):
        identify_plant(_Unstable(), Ts=0.01, seed=0, n=600, guard=None)
