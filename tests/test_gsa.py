"""Global sensitivity (SALib Sobol, Morris) and the tolerance search of mjx_gait.gsa on
models whose answers are known analytically; ``gsa.analyse`` on an analytic stand-in
evaluator (``Evaluator.from_rollout``: JAX, no MJX)."""

import numpy as np
import pytest
from scipy.stats import norm

from mjx_gait import errormodel as em
from mjx_gait import gsa

PI = np.pi


def _model(*specs, name="test"):
    """An error model of non-catalogue factors: (name, distribution params, size)."""
    factors = []
    for fname, params, size in specs:
        dist = "normal" if "sigma" in params else "uniform"
        factors.append(em.make_factor(fname, {"distribution": dist, "size": size, **params},
                                      strict=False))  # fmt: skip
    return em.ErrorModel(tuple(factors), name)


def ishigami(X, a=7.0, b=0.1):
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


ISHIGAMI_S1 = (0.3139, 0.4424, 0.0)
ISHIGAMI_ST = (0.5576, 0.4424, 0.2437)


def test_sobol_indices_of_ishigami():
    model = _model(*[(f"x{i}", {"low": -PI, "high": PI}, 1) for i in (1, 2, 3)])
    s = gsa.sobol_indices(ishigami, model, n=2**13, outputs=["y"])
    assert s.names == ("x1", "x2", "x3") and s.n_evaluations == 2**13 * 5
    np.testing.assert_allclose(s.S1[0], ISHIGAMI_S1, atol=0.02)
    np.testing.assert_allclose(s.ST[0], ISHIGAMI_ST, atol=0.02)
    assert [g for g, _ in s.ranking("y")] == ["x1", "x2", "x3"]
    # the same through a SALib problem in its own space
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-PI, PI]] * 3}
    p = gsa.sobol_indices(ishigami, problem, n=2**13)
    np.testing.assert_allclose(p.S1, s.S1, atol=1e-12)
    np.testing.assert_allclose(p.ST, s.ST, atol=1e-12)


def _linear():
    model = _model(("a", {"mean": 0.0, "sigma": 1.0}, 1),
                   ("b", {"mean": 0.0, "sigma": 0.5}, 10),
                   ("c", {"low": 0.0, "high": 10.0}, 1))  # fmt: skip
    coef = np.concatenate([[3.0], 0.4 * np.arange(1, 11), [0.6]])
    var = coef**2 * model.std**2
    return model, coef, var / var.sum()


def test_sobol_indices_of_a_linear_model_are_the_variance_shares():
    model, coef, share = _linear()
    f = lambda X: X @ coef  # noqa: E731
    cols = gsa.sobol_indices(f, model, n=2**12, groups="column")
    assert cols.names == model.columns and len(cols.names) == 12
    np.testing.assert_allclose(cols.S1[0], share, atol=0.02)
    np.testing.assert_allclose(cols.ST[0], share, atol=0.02)
    fac = gsa.sobol_indices(f, model, n=2**12)  # one group per factor: b's ten are one
    assert fac.names == ("a", "b", "c") and fac.n_evaluations == 2**12 * 5
    grouped = [share[0], share[1:11].sum(), share[11]]
    np.testing.assert_allclose(fac.S1[0], grouped, atol=0.02)
    np.testing.assert_allclose(fac.ST[0], grouped, atol=0.02)
    assert abs(grouped[1] - share[1:11].max()) > 0.2  # grouping changes the answer


def test_sobol_with_feasibility_and_a_constant_output():
    model, coef, _ = _linear()

    def f(X):  # (N, 3): a linear output, feasibility (0/1), a constant
        return np.stack([X @ coef, np.abs(X[:, 0]) <= 1.0, np.ones(len(X))], axis=1)

    s = gsa.sobol_indices(f, model, n=2**12, outputs=("y", "feasible", "one"))
    j = s.outputs.index("feasible")
    assert s.S1[j, 0] == pytest.approx(1.0, abs=0.05)
    assert s.ST[j, 0] == pytest.approx(1.0, abs=0.05)
    assert np.all(np.abs(s.ST[j, 1:]) < 0.02)
    assert list(s.constant) == [False, False, True]
    np.testing.assert_array_equal(s.ST[2], 0.0)
    assert set(s.to_dict()) >= {"S1", "ST", "names", "outputs"}


def test_morris_ranks_the_dominant_factor_first():
    model = _model(*[(f"x{i}", {"low": 0.0, "high": 1.0}, 1) for i in (1, 2, 3)])
    f = lambda X: 10 * X[:, 0] + X[:, 1] + 0.1 * X[:, 2] ** 2  # noqa: E731
    m = gsa.morris_screen(f, model, trajectories=16, outputs=["y"])
    assert [g for g, _ in m.ranking("y")] == ["x1", "x2", "x3"]
    # linear in x1 over the [tail, 1 − tail] range: μ* = 10 × (1 − 2·tail) per range sweep
    assert m.mu_star[0, 0] == pytest.approx(10 * 0.98, rel=1e-6)
    # on the hobby model, per servo and per factor
    hobby = em.load("hobby")
    sl = hobby.slices()
    knee = hobby.columns.index("offset[r_knee]")
    g = lambda X: 5 * X[:, knee] + X[:, sl["latency"].start] / 10  # noqa: E731
    per_col = gsa.morris_screen(g, hobby, trajectories=8, groups="column")
    assert per_col.ranking()[0][0] == "offset[r_knee]"
    per_fac = gsa.morris_screen(g, hobby, trajectories=8)
    assert per_fac.names == hobby.factor_names
    assert [n for n, _ in per_fac.ranking()[:2]] == ["offset", "latency"]


def _tol_model():
    return _model(("x", {"mean": 0.0, "sigma": 1.0}, 1), ("y", {"mean": 0.0, "sigma": 0.45}, 1))


def _both_within_one(X):
    return (np.abs(X[:, 0]) <= 1) & (np.abs(X[:, 1]) <= 1)


def test_tolerance_matches_the_analytic_answer():
    # x ~ N(0, s²): P(|x| <= 1) = 2Φ(1/s) − 1 >= 0.95  ⇔  s <= 1/1.96
    model = _tol_model()
    calls = []

    def f(X):
        calls.append(len(X))
        return _both_within_one(X)

    zero = gsa.tolerance(f, model, n=4096, rounds=4, others="zero")
    # one call a round, both groups; s = 0 of both (every column at zero) is one set of rows
    assert len(calls) == 4 and calls[0] == (2 * 8 - 1) * 4096
    x, y = zero
    assert x.group == "x" and x.status == "ok" and x.monotone
    assert x.scale == pytest.approx(1 / 1.96, abs=3e-3)
    assert y.sigma[0] == pytest.approx(1 / 1.96, abs=3e-3)  # y's σ in its own unit
    assert y.scale == pytest.approx(1 / 1.96 / 0.45, abs=1e-2)
    assert x.k >= 0.95 * x.n and x.interval[0] < x.fraction < x.interval[1]
    # with y at its nominal spread, x must leave room for y's own failures
    p_y = 2 * norm.cdf(1 / 0.45) - 1  # 0.974
    s_x = 1 / norm.ppf((1 + 0.95 / p_y) / 2)
    nominal = gsa.tolerance(_both_within_one, model, n=4096, rounds=4)
    assert nominal[0].scale == pytest.approx(s_x, abs=3e-3)
    assert nominal[0].scale < x.scale - 0.05  # 0.444 < 0.510
    again = gsa.tolerance(_both_within_one, model, n=4096, rounds=4)
    assert again == nominal  # reproducible
    # on the exact lower bound instead of the fraction: a smaller σ
    lower = gsa.tolerance(_both_within_one, model, groups=["x"], n=4096, rounds=4,
                          others="zero", confidence=0.9)  # fmt: skip
    assert lower[0].scale < x.scale


def test_tolerance_of_every_error_at_once_matches_the_analytic_answer():
    # x ~ N(0, s²), y ~ N(0, (0.8 s)²), independent: P(both within 1) is the product
    from scipy.optimize import brentq

    def p(s):
        return (2 * norm.cdf(1 / s) - 1) * (2 * norm.cdf(1 / (0.8 * s)) - 1)

    s_all = brentq(lambda s: p(s) - 0.95, 0.1, 2.0)  # 0.487
    model = _model(("x", {"mean": 0.0, "sigma": 1.0}, 1), ("y", {"mean": 0.0, "sigma": 0.8}, 1))
    x, y, both = gsa.tolerance(_both_within_one, model, groups=["x", "y", gsa.ALL], n=4096,
                               rounds=4, others="zero")  # fmt: skip
    assert both.group == "all" and both.status == "ok" and both.unit == "1"  # one unit here
    assert both.scale == pytest.approx(s_all, abs=3e-3)
    assert both.sigma == pytest.approx((s_all, 0.8 * s_all), abs=3e-3)
    assert x.scale == pytest.approx(1 / 1.96, abs=3e-3)  # each alone: 0.510 and 0.638
    assert both.scale < min(x.scale, y.scale) - 0.015  # every error at once: a tighter trim
    # "all" scales only the varying columns, whatever the other groups are held at
    (again,) = gsa.tolerance(_both_within_one, model, groups=[gsa.ALL], n=4096, rounds=4)
    assert again == both


def test_a_tolerance_below_the_grid_is_reported_as_a_bound():
    # |x| <= 0.01 with x ~ N(0, s²) needs s <= 0.0051, below the search's smallest step
    model = _tol_model()
    (t,) = gsa.tolerance(lambda X: np.abs(X[:, 0]) <= 0.01, model, groups=["x"], n=256,
                         rounds=2, points=5, others="zero")  # fmt: skip
    assert t.status == "ok" and t.scale == 0.0 and 0 < t.bracket[1] <= 0.1
    doc = {"tolerance": {"target": 0.95, "n": 256, "others": "zero", "groups": [t.to_dict()]}}
    assert f"< {t.bracket[1]:.3g} 1" in gsa.format_report(doc)  # x's σ is 1: a bound, not 0

    def never(X):
        raise AssertionError("a check at s = 0 would check nothing")

    assert gsa.tolerance_checks(never, model, [t], "zero", 64) == []


def test_tolerance_reports_the_edges():
    model = _tol_model()
    always = gsa.tolerance(lambda X: np.ones(len(X), bool), model, n=64, s_max=2.0)
    assert [t.status for t in always] == ["beyond_max", "beyond_max"]
    assert always[0].scale == 2.0 and always[0].bracket == (2.0, None)
    never = gsa.tolerance(lambda X: np.zeros(len(X), bool), model, n=64)
    assert [t.status for t in never] == ["fails_at_zero"] * 2 and never[0].scale == 0.0


def test_bad_input_gives_one_line_errors():
    model = _tol_model()
    for call, match in (
        (lambda: gsa.sobol_indices(lambda X: X[:3, 0], model, n=64), "must return"),
        (lambda: gsa.sobol_indices(lambda X: X[:, 0], model, n=64, groups=["a"]), "1 names"),
        (lambda: gsa.morris_screen(lambda X: X[:, 0], model, tail=0.6), "tail"),
        (lambda: gsa.tolerance(lambda X: X[:, 0], model, n=64), "0/1"),
        (lambda: gsa.tolerance(_both_within_one, model, groups=["z"], n=64), "no factor"),
        (lambda: gsa.tolerance(_both_within_one, model, others="mean"), "others"),
    ):
        with pytest.raises(ValueError, match=match) as e:
            call()
        assert "\n" not in str(e.value)


def test_tolerance_per_column_finds_the_servo_to_trim():
    hobby = em.load("hobby")
    knee = hobby.columns.index("offset[l_knee]")
    feasible = lambda X: np.abs(X[:, knee]) <= 1.0  # noqa: E731  only the left knee matters
    per_col = gsa.tolerance(feasible, hobby, groups="column", n=1024, rounds=3, s_max=4.0)
    by = {t.group: t for t in per_col}
    assert len(per_col) == hobby.D  # every column varies in hobby
    assert by["offset[l_knee]"].status == "ok" and by["offset[l_knee]"].unit == "deg"
    # |offset| <= 1° with offset ~ N(0, (0.5 s)²): s <= 2 / 1.96
    assert by["offset[l_knee]"].scale == pytest.approx(2 / 1.96, abs=0.02)
    assert by["offset[l_knee]"].sigma[0] == pytest.approx(1 / 1.96, abs=0.01)
    others = [t for g, t in by.items() if g != "offset[l_knee]"]
    assert all(t.status == "beyond_max" for t in others)
    # a factor and a column by name; the factor scales all ten offsets together
    two = gsa.tolerance(feasible, hobby, groups=["offset", "offset[l_knee]"], n=1024)
    assert two[0].scale == pytest.approx(two[1].scale, abs=0.02) and len(two[0].sigma) == 10


def test_second_order_indices_of_a_product():
    # y = x1 x2 with x ~ U(-1, 1): all variance is the interaction, S12 = 1, S1 = S2 = 0
    model = _model(*[(f"x{i}", {"low": -1.0, "high": 1.0}, 1) for i in (1, 2)])
    s = gsa.sobol_indices(lambda X: X[:, 0] * X[:, 1], model, n=2**12, second_order=True)
    assert s.n_evaluations == 2**12 * (2 * 2 + 2)
    np.testing.assert_allclose(s.S1[0], 0.0, atol=0.03)
    np.testing.assert_allclose(s.ST[0], 1.0, atol=0.03)
    assert s.S2[0, 0, 1] == pytest.approx(1.0, abs=0.05)


def test_held_factors_cost_no_rows():
    hobby = em.load("hobby")
    sl = hobby.slices()["offset"]
    coef = np.arange(1.0, 11.0)
    f = lambda X: X[:, sl] @ coef  # noqa: E731
    alone = hobby.only("offset")
    s = gsa.sobol_indices(f, alone, n=2**10, groups="column")
    assert s.names == hobby.columns[sl] and s.n_evaluations == 2**10 * (10 + 2)
    np.testing.assert_allclose(s.ST[0], coef**2 / np.sum(coef**2), atol=0.02)
    m = gsa.morris_screen(f, alone, trajectories=4, groups="column")
    assert m.names == hobby.columns[sl] and m.n_evaluations == 4 * (10 + 1)
    assert m.ranking()[0][0] == "offset[l_ankle_roll]"  # the largest coefficient
    two = gsa.sobol_indices(f, hobby.only("offset", "latency"), n=2**8)
    assert two.names == ("offset", "latency") and two.n_evaluations == 2**8 * (2 + 2)
    # one group of ten: SALib would ungroup it silently, so it is refused
    for call in (gsa.sobol_indices, gsa.morris_screen):
        with pytest.raises(ValueError, match="only one group varies"):
            call(f, alone)


def test_a_direct_monte_carlo_at_the_stated_sigma_lands_in_the_interval():
    # the done-when check, on the analytic model: fresh samples (another seed) of the
    # model scaled to the tolerance found give a feasible fraction inside its exact interval
    model = _tol_model()
    for t in gsa.tolerance(_both_within_one, model, n=2048, rounds=3):
        fresh = model.scaled({t.group: t.scale}).sample(2048, seed=99)
        p = np.mean(_both_within_one(fresh))
        assert t.interval[0] <= p <= t.interval[1], (t, p)


def test_sobol_indices_are_reproducible():
    model, coef, _ = _linear()
    a = gsa.sobol_indices(lambda X: X @ coef, model, n=2**9, seed=4)
    b = gsa.sobol_indices(lambda X: X @ coef, model, n=2**9, seed=4)
    np.testing.assert_array_equal(a.ST, b.ST)
    np.testing.assert_array_equal(a.S1_conf, b.S1_conf)
    c = gsa.sobol_indices(lambda X: X @ coef, model, n=2**9, seed=5)
    assert not np.array_equal(a.ST, c.ST)


# ------------------------------------------------------------------ analyse on an evaluator
# A stand-in evaluator (analytic, through Evaluator.from_rollout) on the hobby model's 34
# columns: the heading turns 5 deg per degree of the right hip roll's centring offset and
# nothing else matters, so feasibility (|R_d| <= 5 deg) is |offset[r_hip_roll]| <= 1 deg:
# with σ = 0.5 s deg, P = 2 Φ(2 / s) − 1 >= 0.95 ⇔ s <= 2 / 1.96 = 1.020.


def _offset_only_rollout(design, env):
    import jax.numpy as jnp

    from mjx_gait.outcome import Outcome

    hip = env[2]  # offset[r_hip_roll] [deg], column 2 of hobby
    return Outcome(100.0 + 0.0 * hip, 0.0 * hip, 5.0 * hip, 215.0 + 0.0 * hip,
                   jnp.array(240, jnp.int32))  # fmt: skip


def test_analyse_finds_the_one_error_that_matters_and_its_tolerance():
    import mjx_gait as mg

    hobby = em.load("hobby")
    assert hobby.columns[2] == "offset[r_hip_roll]"
    ev = mg.Evaluator.from_rollout(_offset_only_rollout, params=hobby.parameters())
    doc = gsa.analyse(ev, mg.PRESETS["mjx-ro0"], hobby, sobol_n=256, morris_trajectories=4,
                      tolerance_n=1024, check_n=1024, s_max=2.0)  # fmt: skip
    s = doc["sobol"]
    j_r, j_f = s["outputs"].index("r_d"), s["outputs"].index("feasible")
    i_off = s["names"].index("offset")
    for j in (j_r, j_f):
        assert s["ST"][j][i_off] > 0.9
        assert max(v for i, v in enumerate(s["ST"][j]) if i != i_off) < 0.05
    m = doc["morris"]
    mu = m["mu_star"][m["outputs"].index("r_d")]
    assert m["names"][int(np.argmax(mu))] == "offset[r_hip_roll]"
    tol = {t["group"]: t for t in doc["tolerance"]["groups"]}
    assert tol["offset"]["status"] == "ok"
    # the answer 1.020, to the grid of the second round (bracket (1, 2) / 6)
    assert 1.020 - 1 / 6 - 1e-9 <= tol["offset"]["scale"] <= 1.020 + 0.02
    assert tol["offset"]["sigma"][2] == pytest.approx(0.5 * tol["offset"]["scale"])
    assert all(t["status"] == "beyond_max" for g, t in tol.items() if g not in ("offset", "all"))
    # the whole model x s: only the offset matters, so the same answer on the same samples
    assert list(tol)[-1] == "all" and tol["all"]["unit"] == "mixed"
    assert tol["all"]["scale"] == tol["offset"]["scale"] and tol["all"]["k"] == tol["offset"]["k"]
    assert len(tol["all"]["sigma"]) == hobby.D
    assert [c["group"] for c in doc["checks"]] == ["offset", "all"]
    for check in doc["checks"]:  # each on its own fresh samples, at its own scale
        assert check["agrees"]
        lo, hi = check["interval_95"]
        assert lo <= 2 * norm.cdf(2 / check["scale"]) - 1 <= hi  # the true P at that scale
    # a chosen subset of groups (benchmarks/tolerance_fine.py): the same rows on the same
    # common samples; each check on fresh samples seeded by the group, not by its place in
    # the list asked for, so the offset's check is the one of the whole table
    some = gsa.analyse(ev, mg.PRESETS["mjx-ro0"], hobby, parts=("tolerance",), tolerance_n=1024,
                       check_n=1024, s_max=2.0, tolerance_groups=["torque", "offset"])  # fmt: skip
    assert [t["group"] for t in some["tolerance"]["groups"]] == ["torque", "offset"]
    assert some["tolerance"]["groups"][1] == tol["offset"]
    assert [c["group"] for c in some["checks"]] == ["offset"] and some["checks"][0]["agrees"]
    assert some["checks"][0] == doc["checks"][0]
    assert gsa.check_index(hobby, "offset") != gsa.check_index(hobby, "all")
    rows = doc["collapse"]["rows"]  # 256 fresh samples each
    assert list(rows) == ["all", "floor only", "offset only", "stiffness only", "torque only",
                          "torso_mass only", "latency only"]  # fmt: skip
    p_true = 2 * norm.cdf(2.0) - 1  # 0.954 at hobby's own σ
    for name in ("all", "offset only"):
        assert rows[name]["interval_95"][0] <= p_true <= rows[name]["interval_95"][1]
    assert all(rows[n]["fraction"] == 1.0 for n in rows if n not in ("all", "offset only"))
    # the report and the CSV carry the same table
    report = gsa.format_report(doc)
    assert "offset" in report and f"model x {tol['all']['scale']:.3g}" in report
    assert gsa.tolerance_csv(doc).count("\n") == 9  # header, 7 factors, all
