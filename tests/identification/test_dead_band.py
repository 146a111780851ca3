"""estimate_dead_band / dead_band_from_data against the bench's analytic band F_s·factor/(2·b·A)."""

import math

import numpy as np
import pytest

from identification import DeadBand, IOData, IdentificationValueError, dead_band_from_data, estimate_dead_band
from identification.errors import IdentificationTypeError
from plant import HEAVY_BENCH as HEAVY, CylinderParams, PneumaticCylinder
from plant.physics import friction_factor


def analytic_half_width(params, x_m=0.25):
    return params.F_s * friction_factor(x_m, params.as_array()) / (2.0 * params.valve_gain * params.A)


@pytest.mark.parametrize("F_s, F_c", [(80.0, 60.0), (40.0, 30.0), (130.0, 70.0)])
def test_estimate_matches_the_analytic_band_on_benches_without_bumps(F_s, F_c):
    params = CylinderParams(F_s=F_s, F_c=F_c, friction_bumps=())
    db = estimate_dead_band(PneumaticCylinder(params, x0=0.25), seed=1, positions=(150.0, 350.0))
    w = analytic_half_width(params)
    lo, hi = db.widths
    # the ramp (0.25 V/s) reads the band late by its rate times the pressure lag: a few 10 mV at most
    assert w <= hi <= w + 0.03 and w <= lo <= w + 0.03, (w, db)
    assert db.upper_spread < 0.01 and db.lower_spread < 0.01


def test_estimate_sees_the_friction_bump():
    params = CylinderParams()   # bumps of gain 0.4 at 120 and 380 mm
    db = estimate_dead_band(PneumaticCylinder(params), seed=0, positions=(120.0, 250.0), jitter_mm=0.0)
    below, above = db.at(db.positions[0])
    w_bump, w_plain = analytic_half_width(params, db.positions[0] / 1e3), analytic_half_width(params)
    assert w_bump == pytest.approx(1.4 * w_plain, rel=0.01)
    assert above == pytest.approx(w_bump, abs=0.03) and below == pytest.approx(w_bump, abs=0.03)
    assert db.upper_spread > 0.2      # 0.995 V at the bump against 0.71 V away from it
    assert db.widths[1] == pytest.approx(np.median([above, db.at(db.positions[1])[1]]), abs=1e-12)


def test_from_logs_reads_a_recorded_ramp():
    params = CylinderParams(F_s=100.0, F_c=70.0, friction_bumps=())
    cyl = PneumaticCylinder(params, x0=0.25)
    n = 800
    up = 5.0 + np.clip(np.arange(n) * 0.0025 - 0.25, 0.0, None)      # rest, then 0.25 V/s upwards
    down = 5.0 - np.clip(np.arange(n) * 0.0025 - 0.25, 0.0, None)
    us, ys = [], []
    y = cyl.step(5.0, 0.01)
    for seq in (up, np.full(100, 5.0), down):
        y_start = y
        for u in seq:
            us.append(u)
            ys.append(y)
            y = cyl.step(float(u), 0.01)
            if abs(y - y_start) > 5.0:     # well past the breakaway: stop this ramp
                break
    db = dead_band_from_data(IOData(u=np.array(us), y=np.array(ys), Ts=0.01))
    w = analytic_half_width(params)
    assert db.widths[1] == pytest.approx(w, abs=0.03) and db.widths[0] == pytest.approx(w, abs=0.03)


def test_from_logs_without_a_breakaway_names_the_missing_side():
    data = IOData(u=np.full(100, 5.2), y=np.full(100, 250.0), Ts=0.01)
    with pytest.raises(IdentificationValueError, match="both sides"):
        dead_band_from_data(data)


def test_bad_arguments_are_refused():
    cyl = PneumaticCylinder()
    with pytest.raises(IdentificationValueError, match="rate"):
        estimate_dead_band(cyl, rate=0.0)
    with pytest.raises(IdentificationValueError, match="seed"):
        estimate_dead_band(cyl, seed=-1)
    with pytest.raises(IdentificationValueError, match="positions"):
        estimate_dead_band(cyl, positions=())
    with pytest.raises(IdentificationTypeError, match="plant"):
        estimate_dead_band(object())
    with pytest.raises(IdentificationTypeError, match="IOData"):
        dead_band_from_data([np.zeros(3)])
    with pytest.raises(IdentificationValueError, match="surround neutral"):
        DeadBand(lower=5.2, upper=5.7, neutral=5.0)
    assert math.isfinite(DeadBand(lower=4.3, upper=5.7, neutral=5.0).at(100.0)[0])


def test_unstick_measures_past_a_bump_the_move_stalls_on():
    # heavy bench: its 1.49 V band on the 120 mm bump stops the estimate's 1 V move there, so the
    # positions 100 and 150 are both measured on the bump (one merged entry near 126 mm) and at
    # 150 mm the band is interpolated from the bump's (1.33 V against the analytic 1.11 V)
    nominal = np.arange(50.0, 451.0, 50.0)      # the default positions
    stuck = estimate_dead_band(PneumaticCylinder(HEAVY), seed=3, unstick=False)
    db = estimate_dead_band(PneumaticCylinder(HEAVY), seed=3)            # unstick=True, the default
    w150 = analytic_half_width(HEAVY, 0.150)
    assert len(stuck.positions) < len(nominal) and stuck.at(150.0)[1] > 1.15 * w150, stuck   # the defect
    assert len(db.positions) == len(nominal)
    assert all(abs(p - n) <= 5.0 + 2.5 for p, n in zip(db.positions, nominal)), db.positions
    for p, lo, hi in zip(db.positions, db.lower_per_position, db.upper_per_position):
        w = analytic_half_width(HEAVY, p / 1e3)
        assert w - 0.01 <= hi - db.neutral <= w + 0.03 and w - 0.01 <= db.neutral - lo <= w + 0.03, (p, w, db)
    # between the bump's neighbour (about 100 mm, 1.24 V) and 150 mm, no longer inflated by the bump
    for y in (125.0, 150.0):
        assert max(db.at(y)) <= 1.12 * analytic_half_width(HEAVY, 0.150) + 0.03, (y, db.at(y))
    assert max(db.at(150.0)) == pytest.approx(w150, rel=0.06)


def test_unstick_changes_nothing_where_no_move_stalls():
    a = estimate_dead_band(PneumaticCylinder(CylinderParams()), seed=0, unstick=False)
    b = estimate_dead_band(PneumaticCylinder(CylinderParams()), seed=0)
    assert a == b


def test_unstick_must_be_a_bool():
    with pytest.raises(IdentificationTypeError, match="unstick"):
        estimate_dead_band(PneumaticCylinder(), unstick="yes")
