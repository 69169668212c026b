"""SaDE and jDE: reproducibility, budget, bounds, against scipy's DE; the vectorised tuning objective."""

import math

import numpy as np
import pytest

from controllers.current_loops import MotorNominal, make_current_loop
from controllers.current_loops.reference_plant import simulate_axis
from controllers.current_loops.stsmc import st_gain_bounds
from controllers.jde import jde
from controllers.sade import sade
from controllers.tuning import OfflineScenario, evaluate_gains


def sphere(x):
    return np.sum(x * x, axis=1)


def rastrigin(x):
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def scipy_de(f, bounds, pop, generations, seed):
    from scipy.optimize import differential_evolution

    d = len(bounds)
    assert pop % d == 0
    res = differential_evolution(
        lambda x: f(x.T),
        bounds,
        popsize=pop // d,
        maxiter=generations,
        tol=0.0,
        atol=0.0,
        polish=False,
        seed=seed,
        vectorized=True,
        updating="deferred",
        init="random",
    )
    return res.fun


def test_sade_is_reproducible_and_counts_its_budget():
    bounds = [(-5.12, 5.12)] * 4
    a = sade(rastrigin, bounds, pop=30, generations=20, seed=7)
    b = sade(rastrigin, bounds, pop=30, generations=20, seed=7)
    c = sade(rastrigin, bounds, pop=30, generations=20, seed=8)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and a.history == b.history
    assert not np.array_equal(a.x, c.x)
    assert a.nfev == 30 * 21 and len(a.history) == 20
    assert all(h2 <= h1 for h1, h2 in zip(a.history, a.history[1:]))
    assert a.fun == pytest.approx(float(rastrigin(a.x[None, :])[0]))


def test_sade_respects_bounds():
    seen = []

    def f(x):
        seen.append(x.copy())
        return np.sum((x - 10.0) ** 2, axis=1)  # optimum outside the box: clipping must hold

    res = sade(f, [(-1.0, 1.0), (0.0, 2.0)], pop=10, generations=15, seed=0)
    allx = np.concatenate(seen)
    assert allx[:, 0].min() >= -1.0 and allx[:, 0].max() <= 1.0
    assert allx[:, 1].min() >= 0.0 and allx[:, 1].max() <= 2.0
    assert res.x == pytest.approx([1.0, 2.0], abs=1e-3)


def test_sade_strategy_probability_learns_after_a_learning_period():
    res = sade(sphere, [(-5.0, 5.0)] * 5, pop=20, generations=60, seed=1, learning_period=20)
    p = res.info["p_rand1"]
    assert p[0] == 0.5 and len(set(p)) > 1 and all(0.0 <= v <= 1.0 for v in p)


@pytest.mark.parametrize(
    "name,f,dim",
    [
        ("sphere", sphere, 10),
        ("rastrigin", rastrigin, 10),
        ("sphere", sphere, 2),
        ("rastrigin", rastrigin, 2),
    ],
)
def test_sade_matches_or_beats_scipy_de_at_equal_budget(name, f, dim):
    """10 seeds, pop 30 x 50 generations each (1530 evaluations), median best value. 'Matches' =
    within 25 % or 1e-4 absolute (in 2-D both reach the optimum to < 1e-5: measured 6e-12 vs 4e-15 on
    sphere, 1e-6 vs 5e-10 on Rastrigin; in 10-D measured 0.042 vs 0.041 sphere, 33.6 vs 43.4 Rastrigin)."""
    bounds = [(-5.12, 5.12)] * dim
    ours = np.median([sade(f, bounds, pop=30, generations=50, seed=s).fun for s in range(10)])
    theirs = np.median([scipy_de(f, bounds, 30, 50, s) for s in range(10)])
    assert ours <= 1.25 * theirs + 1e-4


def test_jde_is_reproducible_and_improves():
    bounds = [(-5.12, 5.12)] * 5
    a = jde(sphere, bounds, pop=20, generations=40, seed=3)
    b = jde(sphere, bounds, pop=20, generations=40, seed=3)
    assert a.fun == b.fun and np.array_equal(a.x, b.x)
    assert a.history[-1] < 0.01 * a.history[0]


@pytest.mark.parametrize("disc", ["explicit", "implicit"])
def test_vectorised_objective_equals_the_scalar_law_on_the_reference_plant(disc):
    """The SADE objective simulates N controllers with numpy; each must equal the plain-Python law object
    run by the reference plant simulator, tick by tick (same kernel), to 1e-9 relative."""
    motor = MotorNominal()
    plant = motor.axis("q")
    ts = 1e-3
    sc = OfflineScenario()
    b = st_gain_bounds(plant.l_h)
    gains = np.array([[b.gamma_min, b.beta_min], [2 * b.gamma_min, 5 * b.beta_min]])
    scores = evaluate_gains(gains, plant, ts, discretisation=disc, scenario=sc)
    i_ref, dist = sc.signals(ts)
    for row, (g, be) in enumerate(gains):
        loop = make_current_loop("stsmc", "q", motor, ts, stsmc_discretisation=disc, gamma=g, beta=be)
        run = simulate_axis(
            loop,
            plant,
            ts,
            i_ref.size,
            lambda t: i_ref[int(round(t / ts))],
            lambda t: dist[int(round(t / ts))],
            v_limit_v=sc.v_limit_v,
            v_ff_v=sc.back_emf_v,
        )
        iae = ts * sum(abs(r - i) for r, i in zip(run.i_ref_a, run.i_a))
        effort = ts * sum(abs(v) for v in run.v_v)
        assert scores.iae[row] == pytest.approx(iae, rel=1e-9)
        assert scores.effort[row] == pytest.approx(effort, rel=1e-9)
        assert scores.j[row] == pytest.approx(iae + 0.1 * effort, rel=1e-9)


def test_effort_term_dominates_the_objective():
    """The note the issue asks for, measured: b int|u| is most of J for any gains in the box."""
    plant = MotorNominal().axis("q")
    b = st_gain_bounds(plant.l_h)
    g = np.array([[b.gamma_min, b.beta_min], [b.gamma_max, b.beta_max]])
    s = evaluate_gains(g, plant, 1e-4, discretisation="implicit")
    assert np.all(0.1 * s.effort > 0.75 * s.j)
    assert math.isclose(s.effort[0], s.effort[1], rel_tol=0.02)
