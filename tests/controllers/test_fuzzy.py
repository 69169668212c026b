"""Fuzzy inference of Table 1: rule table, memberships, exact inference vs scikit-fuzzy, fast path vs exact."""

import numpy as np
import pytest

from controllers.coupling import fuzzy_gains
from controllers.fuzzy import (
    OUTPUT_RANGES,
    RULES,
    SET_NAMES,
    FuzzyGainTable,
    FuzzyPidInference,
    default_gain_table,
    memberships,
    memberships_array,
    set_centres,
)

# Table 1 of the paper, transcribed independently of the module (row = e, column = de, Kp/Ki/Kd).
PAPER_TABLE_1 = """
NB | PB/NB/PS PM/NB/PS PM/NM/Z  PS/NM/Z  PS/NS/Z  Z/Z/NS   Z/Z/NM
NM | PM/NB/PS PM/NM/Z  PS/NM/Z  PS/NS/Z  Z/Z/NS   Z/Z/NM   NS/Z/NM
NS | PM/NM/Z  PS/NS/Z  PS/NS/Z  Z/Z/NS   Z/Z/NM   NS/Z/NM  NS/PS/NM
Z  | PS/NM/Z  PS/NS/Z  Z/Z/NS   Z/Z/NM   NS/Z/NM  NS/PS/NM NM/PS/NM
PS | PS/NS/Z  Z/Z/NS   Z/Z/NM   NS/Z/NM  NS/PS/NM NM/PS/NM NM/PM/NM
PM | Z/Z/NS   Z/Z/NM   NS/Z/NM  NS/PS/NM NM/PS/NM NM/PM/NM NB/PM/NS
PB | Z/Z/NM   NS/Z/NM  NS/Z/NM  NS/PS/NM NM/PM/NM NB/PM/NS NB/PB/NS
"""


def _paper_cells():
    cells = {}
    for line in PAPER_TABLE_1.strip().splitlines():
        row, rest = (part.strip() for part in line.split("|"))
        for col, cell in zip(SET_NAMES, rest.split()):
            cells[(row, col)] = tuple(cell.split("/"))
    return cells


PAPER_CELLS = _paper_cells()
CENTRES = set_centres(-3.0, 3.0)


def _set_centroid(k_out: int, set_index: int, points: int = 200001) -> float:
    """Centroid of one output set, by a much finer grid than the module's."""
    lo, hi = OUTPUT_RANGES[k_out]
    y = np.linspace(lo, hi, points)
    mu = memberships_array(y, lo, hi)[set_index]
    return float(np.trapezoid(mu * y, y) / np.trapezoid(mu, y))


@pytest.mark.parametrize("e_name", SET_NAMES)
@pytest.mark.parametrize("de_name", SET_NAMES)
def test_every_rule_cell_as_printed(e_name, de_name):
    i, j = SET_NAMES.index(e_name), SET_NAMES.index(de_name)
    printed = PAPER_CELLS[(e_name, de_name)]
    assert tuple(SET_NAMES[s] for s in RULES[i][j]) == printed
    # at the two set centres only this rule fires, with strength 1: the output is its consequents' centroids
    gains = fuzzy_gains(CENTRES[i], CENTRES[j])
    for k in range(3):
        expected = _set_centroid(k, SET_NAMES.index(printed[k]))
        lo, hi = OUTPUT_RANGES[k]
        assert abs(gains[k] - expected) <= 2e-5 * (hi - lo), (k, gains[k], expected)


def test_memberships_shapes():
    # Z-type at the left end, S-type at the right end, triangles between; at most two sets non-zero
    for x in np.linspace(-3, 3, 601):
        mu = memberships(float(x), -3.0, 3.0)
        assert sum(m > 0 for m in mu) <= 2
        assert all(0.0 <= m <= 1.0 for m in mu)
    assert memberships(-3.0, -3, 3)[0] == 1.0 and memberships(-2.5, -3, 3)[0] == pytest.approx(0.5)
    assert memberships(-2.75, -3, 3)[0] == pytest.approx(1 - 2 * 0.25**2)  # spline, not linear
    assert memberships(2.75, -3, 3)[6] == pytest.approx(1 - 2 * 0.25**2)
    assert memberships(0.5, -3, 3)[3] == pytest.approx(0.5) and memberships(0.5, -3, 3)[4] == pytest.approx(
        0.5
    )
    xs = np.linspace(-3, 3, 1201)
    scalar = np.array([memberships(float(x), -3, 3) for x in xs]).T
    np.testing.assert_allclose(memberships_array(xs, -3, 3), scalar, atol=1e-12)


def test_outputs_in_domains_and_inputs_clipped():
    for e, de in [(-3, -3), (3, 3), (-3, 3), (3, -3), (0.3, -0.7)]:
        for k, g in enumerate(fuzzy_gains(e, de)):
            lo, hi = OUTPUT_RANGES[k]
            assert lo <= g <= hi
    assert fuzzy_gains(-10.0, 7.0) == fuzzy_gains(-3.0, 3.0)
    table = default_gain_table()
    assert table.gains(-10.0, 7.0) == pytest.approx(table.gains(-3.0, 3.0), abs=1e-12)
    with pytest.raises(ValueError):
        fuzzy_gains(float("nan"), 0.0)
    with pytest.raises(ValueError):
        table.gains(0.0, float("nan"))


def test_centroid_resolution_converged():
    rng = np.random.default_rng(1)
    e, de = rng.uniform(-3, 3, 300), rng.uniform(-3, 3, 300)
    coarse = FuzzyPidInference(1001).gains_grid(e, de)
    fine = FuzzyPidInference(20001).gains_grid(e, de)
    for k, (lo, hi) in enumerate(OUTPUT_RANGES):
        assert np.abs(coarse[k] - fine[k]).max() <= 1e-5 * (hi - lo)


def test_scalar_and_vector_exact_agree():
    rng = np.random.default_rng(2)
    e, de = rng.uniform(-3.5, 3.5, 200), rng.uniform(-3.5, 3.5, 200)
    vec = FuzzyPidInference().gains_grid(e, de)
    scalar = np.array([fuzzy_gains(a, b) for a, b in zip(e, de)]).T
    np.testing.assert_allclose(vec, scalar, rtol=0, atol=1e-12)


def _skfuzzy_system():
    skfuzzy = pytest.importorskip("skfuzzy")
    from skfuzzy import control as ctrl

    def add_sets(var, lo, hi):
        c = set_centres(lo, hi)
        u = var.universe
        var["NB"] = skfuzzy.zmf(u, c[0], c[1])
        for k in range(1, 6):
            var[SET_NAMES[k]] = skfuzzy.trimf(u, [c[k - 1], c[k], c[k + 1]])
        var["PB"] = skfuzzy.smf(u, c[5], c[6])

    e = ctrl.Antecedent(np.linspace(-3, 3, 601), "e")
    de = ctrl.Antecedent(np.linspace(-3, 3, 601), "de")
    add_sets(e, -3, 3)
    add_sets(de, -3, 3)
    outs = []
    for name, (lo, hi) in zip(("kp", "ki", "kd"), OUTPUT_RANGES):
        var = ctrl.Consequent(np.linspace(lo, hi, 2001), name, defuzzify_method="centroid")
        add_sets(var, lo, hi)
        outs.append(var)
    rules = [
        ctrl.Rule(e[r] & de[c], [outs[k][PAPER_CELLS[(r, c)][k]] for k in range(3)])
        for r in SET_NAMES
        for c in SET_NAMES
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_exact_matches_scikit_fuzzy():
    sim = _skfuzzy_system()
    rng = np.random.default_rng(3)
    pts = [(a, b) for a in np.linspace(-3, 3, 7) for b in np.linspace(-3, 3, 7)]
    pts += [tuple(p) for p in rng.uniform(-3, 3, (15, 2))]
    worst = [0.0, 0.0, 0.0]
    for a, b in pts:
        sim.input["e"] = float(a)
        sim.input["de"] = float(b)
        sim.compute()
        ours = fuzzy_gains(float(a), float(b))
        for k, name in enumerate(("kp", "ki", "kd")):
            lo, hi = OUTPUT_RANGES[k]
            worst[k] = max(worst[k], abs(sim.output[name] - ours[k]) / (hi - lo))
    # measured here: at most 1.3e-5 of each range (skfuzzy integrates its own 2001-point grid its own way)
    assert max(worst) <= 1e-4, worst


@pytest.mark.slow
def test_fast_path_within_1p5_percent_of_exact_on_dense_grid():
    table = default_gain_table()
    axis = np.linspace(-3.05, 3.05, 101)  # not aligned with the 0.1 table grid, covers the clip
    ee, dd = (g.ravel() for g in np.meshgrid(axis, axis, indexing="ij"))
    exact = FuzzyPidInference().gains_grid(ee, dd)
    fast = np.array([table.gains(float(a), float(b)) for a, b in zip(ee, dd)]).T
    errors = [np.abs(exact[k] - fast[k]).max() / (hi - lo) for k, (lo, hi) in enumerate(OUTPUT_RANGES)]
    assert max(errors) <= 0.015, errors
    # finer table: smaller error (the error is interpolation error, not a bug at the nodes)
    finer = FuzzyGainTable(points=121)
    fast2 = np.array([finer.gains(float(a), float(b)) for a, b in zip(ee[::7], dd[::7])]).T
    errors2 = [np.abs(exact[k][::7] - fast2[k]).max() / (hi - lo) for k, (lo, hi) in enumerate(OUTPUT_RANGES)]
    assert max(errors2) < max(errors)


def test_fast_path_exact_at_nodes():
    table = default_gain_table()
    for a in (-3.0, -1.3, 0.0, 0.7, 2.9):
        for b in (-2.2, 0.0, 3.0):
            assert table.gains(a, b) == pytest.approx(fuzzy_gains(a, b), abs=1e-9)
