"""H-infinity: stored designs' achieved gamma and margins, off-grid sample times, re-synthesis."""

import importlib.util
import math

import pytest

from controllers.current_loops import MotorNominal
from controllers.current_loops.hinf import load_designs, nearest_design
from controllers.current_loops.hinf_design import discrete_margins
from controllers.design_targets import current_loop_bandwidth_rad_s

PLANT = MotorNominal().axis("q")
HAVE_SLYCOT = (
    importlib.util.find_spec("slycot") is not None and importlib.util.find_spec("control") is not None
)


def test_every_stored_design_has_gamma_below_one_and_margins():
    designs = load_designs()
    assert len(designs) >= 10
    for d in designs:
        assert 0.0 < d.gamma < 1.0  # the weighted S / KS / SG objectives are all met
        m = discrete_margins(d.num_s, d.den_s, PLANT, d.tick_s, n_points=4000)
        assert m["closed_loop_pole_radius"] < 1.0
        assert m["gain_margin_db"] >= 6.0 and m["phase_margin_deg"] >= 45.0
        assert m["bandwidth_rad_s"] == pytest.approx(current_loop_bandwidth_rad_s(d.tick_s), rel=0.06)


def test_reduced_controller_is_more_than_a_pi_and_has_integral_action():
    d = nearest_design(load_designs(), PLANT, 1e-3)
    assert d.den_s[-1] == 0.0  # exact integrator
    assert len(d.den_s) - 1 >= 2 and len(d.num_s) == len(d.den_s)  # order >= 2, biproper


@pytest.mark.parametrize("ts", [6e-5, 3.5e-4, 1.4e-3, 1.8e-3])
def test_off_grid_sample_times_stay_stable_with_margins(ts):
    d = nearest_design(load_designs(), PLANT, ts)
    m = discrete_margins(d.num_s, d.den_s, PLANT, ts, n_points=4000)
    assert m["closed_loop_pole_radius"] < 1.0
    assert m["gain_margin_db"] >= 6.0 and m["phase_margin_deg"] >= 45.0
    assert m["bandwidth_rad_s"] == pytest.approx(current_loop_bandwidth_rad_s(ts), rel=0.25)


def test_unknown_plant_asks_for_a_new_synthesis():
    from controllers.current_loops.plant_model import AxisPlant

    with pytest.raises(ValueError, match="synth_hinf"):
        nearest_design(load_designs(), AxisPlant(0.5, 1e-3), 1e-3)


@pytest.mark.skipif(not HAVE_SLYCOT, reason="python-control/slycot not installed")
@pytest.mark.parametrize("ts", [1e-4, 1e-3])
def test_resynthesis_matches_the_stored_design(ts):
    """hinfsyn again at the stored weight scale; gamma, margins and the discrete controller agree."""
    import json

    from controllers.current_loops.hinf import DATA_FILE
    from controllers.current_loops.hinf_design import reduce_controller, synthesize
    from controllers.current_loops.linear_discrete import poly_eval, tustin

    record = next(d for d in json.loads(DATA_FILE.read_text())["designs"] if d["tick_s"] == ts)
    k, gamma = synthesize(PLANT, ts, record["weight_scale"])
    num_s, den_s = reduce_controller(k, ts)
    assert gamma == pytest.approx(record["gamma"], rel=0.01)
    m_new = discrete_margins(num_s, den_s, PLANT, ts, n_points=4000)
    assert m_new["bandwidth_rad_s"] == pytest.approx(record["bandwidth_rad_s"], rel=0.02)
    assert m_new["phase_margin_deg"] == pytest.approx(record["phase_margin_deg"], abs=1.0)
    wb = current_loop_bandwidth_rad_s(ts)
    kn = tustin(num_s, den_s, ts, wb)
    ko = tustin(record["num_s"], record["den_s"], ts, wb)
    for w in (0.1 * wb, wb, 3 * wb):
        z = complex(math.cos(w * ts), math.sin(w * ts))
        a, b = poly_eval(kn[0], z) / poly_eval(kn[1], z), poly_eval(ko[0], z) / poly_eval(ko[1], z)
        assert abs(a - b) <= 0.01 * abs(b)
