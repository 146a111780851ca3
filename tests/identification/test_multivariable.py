"""Multivariable identification: the FIR fit against known linear plants, its uncertainty
against the spread over seeds, the gantry's step response against the SISO pipeline, and
the dispatch of identify_plant."""

import numpy as np
import pytest
from scipy.signal import lfilter

from identification import (FIRModel, IdentificationResult, IdentificationValueError, MultiIOData,
                            MultivariableIdentification, StepResponse, excitation_records, fir_fit,
                            identify_multivariable, identify_plant, run_multivariable_experiment)
from plant import CylinderParams, PneumaticCylinder, PneumaticGantry

# A known 2 x 2 plant: integrating diagonal (a lag then an integrator), one stable cross term.
DIAG = ([0.4, 0.0], np.convolve([1.0, -1.0], [1.0, -0.8]))
DIAG2 = ([0.3, 0.0], np.convolve([1.0, -1.0], [1.0, -0.7]))
CROSS = ([0.05, 0.0], [1.0, -0.75])


class LinearPlant:
    """y_i = Σ_j G_ij (u_j − 5) + y0, plus a white disturbance on the increments."""

    n_axes = 2
    Ts = 0.01

    def __init__(self, noise=0.0, seed=0):
        self.tf = [[DIAG, None], [CROSS, DIAG2]]
        self.noise, self.seed = noise, seed
        self.reset()

    def reset(self, x0=None):
        self.rng = np.random.default_rng(self.seed)
        self.walk = np.zeros(2)
        self.filters = {}
        for i, row in enumerate(self.tf):
            for j, tf in enumerate(row):
                if tf is not None:
                    b, a = np.asarray(tf[0], float), np.asarray(tf[1], float)
                    b = np.concatenate([np.zeros(len(a) - len(b)), b])[1:]   # from_tf's b, one sample ahead:
                    b = np.append(b, 0.0)                                     # y(t + 1) after u(t)
                    self.filters[i, j] = [b, a, np.zeros(len(a) - 1)]

    def step(self, u):
        y = np.full(2, 250.0)
        for (i, j), f in self.filters.items():
            out, f[2] = lfilter(f[0], f[1], [float(u[j]) - 5.0], zi=f[2])
            y[i] += out[0]
        self.walk += self.noise * self.rng.standard_normal(2)
        return y + self.walk

    def truth(self, N):
        pairs = [[None if tf is None else StepResponse.from_tf(tf[0], tf[1], N=N) for tf in row] for row in self.tf]
        return StepResponse.from_pairs(pairs)


@pytest.mark.parametrize("design", ["simultaneous", "one_at_a_time"])
def test_the_fir_fit_recovers_a_known_linear_plant(design):
    plant = LinearPlant()
    res = identify_multivariable(plant, design=design, n=1500, N=80, n_taps=60, guard=None)
    truth = plant.truth(80)
    assert res.step_response.g.shape == (80, 2, 2)
    np.testing.assert_allclose(res.step_response.g, truth.g, atol=2e-3 * np.abs(truth.g).max())
    np.testing.assert_array_equal(res.step_response.integrating, [[True, False], [False, True]])
    np.testing.assert_allclose(res.fit_increments, 100.0, atol=0.1)


def test_the_coefficient_std_matches_the_spread_over_seeds():
    finals, stds = [], []
    for seed in range(8):
        plant = LinearPlant(noise=0.05, seed=100 + seed)
        res = identify_multivariable(plant, seed=seed, n=1000, N=40, n_taps=30, guard=None)
        finals.append(res.step_response.g[-1])
        stds.append(res.g_std[-1])
    spread, std = np.std(finals, axis=0, ddof=1), np.mean(stds, axis=0)
    assert np.all(spread < 2.5 * std) and np.all(spread > 0.4 * std)
    truth = LinearPlant().truth(40).g[-1]
    assert np.all(np.abs(np.mean(finals, axis=0) - truth) < 3 * std)


@pytest.fixture(scope="module")
def gantry_ident():
    gantry = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0])
    return {d: identify_multivariable(gantry, seed=0, design=d, n=2000) for d in ("simultaneous", "one_at_a_time")}


def test_the_gantry_identifies_with_an_integrating_diagonal_and_no_resolved_coupling(gantry_ident):
    for res in gantry_ident.values():
        sr = res.step_response
        assert sr.g.shape == (100, 2, 2) and sr.Ts == 0.01
        np.testing.assert_array_equal(sr.integrating, np.eye(2, dtype=bool))
        assert np.all(res.fit_percent > 85.0) and np.all(res.fit_increments > 90.0)
        assert np.all(np.diag(res.cross_ratio) > 100.0)                # the diagonal stands out
        off = res.cross_ratio[~np.eye(2, dtype=bool)]
        assert np.all(off < 3.0)                                       # cross terms within 3 std of 0
    a, b = (gantry_ident[d].step_response.increments[-1] for d in ("simultaneous", "one_at_a_time"))
    np.testing.assert_allclose(np.diag(a), np.diag(b), rtol=0.05)


def test_the_loaded_x_axis_agrees_with_the_siso_pipeline_on_a_cylinder_of_its_mass(gantry_ident):
    siso = identify_plant(PneumaticCylinder(CylinderParams(M=3.0)), Ts=0.01, seed=0, n=2000)
    slope = gantry_ident["one_at_a_time"].step_response.siso(0, 0).steady_state_gain
    assert slope == pytest.approx(siso.step_response.steady_state_gain, rel=0.05)


def test_identify_plant_dispatches_multi_axis_plants_and_keeps_the_siso_result():
    gantry = PneumaticGantry([CylinderParams(), CylinderParams(M=1.0)], carried_by=[None, 0])
    res = identify_plant(gantry, Ts=0.01, seed=0, n=600, N=50)
    assert isinstance(res, MultivariableIdentification) and res.step_response.g.shape == (50, 2, 2)
    assert isinstance(identify_plant(PneumaticCylinder(CylinderParams()), n=600), IdentificationResult)
    with pytest.raises(IdentificationValueError, match="method, order belong to the SISO model"):
        identify_plant(gantry, method="arx", order=2)
    one = identify_plant(PneumaticGantry([CylinderParams()]), n=600, N=30)
    assert one.step_response.g.shape == (30, 1, 1) and one.step_response.integrating.tolist() == [[True]]


def test_designs_and_records_are_checked():
    with pytest.raises(IdentificationValueError, match="design"):
        excitation_records("all", 100, 2, 1.0, 5, 0)
    recs = excitation_records("one_at_a_time", 100, 3, 1.0, 5, 0)
    assert len(recs) == 3 and all(np.count_nonzero(np.any(r != 0, axis=0)) == 1 for r in recs)
    both = excitation_records("simultaneous", 4000, 2, 1.0, 20, 0)[0]
    assert abs(np.corrcoef(both.T)[0, 1]) < 0.1                         # uncorrelated inputs
    with pytest.raises(IdentificationValueError, match="own Ts"):
        identify_multivariable(LinearPlant(), Ts=0.02)
    with pytest.raises(IdentificationValueError, match="validation_seed"):
        identify_multivariable(LinearPlant(), seed=3, validation_seed=3)
    short = MultiIOData(np.full((50, 2), 5.0), np.zeros((50, 2)), 0.01)
    with pytest.raises(IdentificationValueError, match="twice as many"):
        fir_fit([short], n_taps=60)
    with pytest.raises(IdentificationValueError, match="share"):
        fir_fit([short, MultiIOData(np.full((50, 1), 5.0), np.zeros((50, 2)), 0.01)], n_taps=5)
    with pytest.raises(IdentificationValueError, match="shape"):
        MultiIOData(np.zeros(5), np.zeros((5, 1)), 0.01)
    with pytest.raises(IdentificationValueError, match="one excitation column per axis"):
        run_multivariable_experiment(LinearPlant(), np.zeros((10, 3)))
    assert isinstance(fir_fit([MultiIOData(np.random.default_rng(0).normal(5, 1, (300, 2)),
                                           np.zeros((300, 2)), 0.01)], n_taps=5), FIRModel)
