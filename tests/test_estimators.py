"""The sampled and sigma-point estimators and the chance-constrained robust objective
(docs/robust.md "Estimators") on analytic models whose answers are known, with a fake
evaluator (no MJX: each test runs in milliseconds)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import binomtest, norm

from mjx_gait import robust, search
from mjx_gait import uncertainty as unc
from mjx_gait.robust.stages import describe_start
from mjx_gait.rollout import FLOOR

N = 240


class Out(NamedTuple):
    y_d: np.ndarray
    x_d: np.ndarray
    r_d: np.ndarray
    z_h: np.ndarray
    n_s: np.ndarray


def outcome(u, r_d=None, y_d=None, standing=None):
    """Outcomes (B, P) with R_d / Y_d given as arrays of u (P, n); the rest feasible."""
    p = len(u)
    z = np.zeros((1, p))
    return Out(
        y_d=z + (100.0 if y_d is None else y_d),
        x_d=z,
        r_d=z + (0.0 if r_d is None else r_d),
        z_h=z + 215.0,
        n_s=(np.full((1, p), N) if standing is None else np.where(standing, N, 10)[None]),
    )


SIG = 0.01
U0 = 0.1


# ------------------------------------------------------------- V-shaped response


def test_a_v_shaped_response_fosm_sees_nothing_the_samples_see_its_moments():
    """R_d = k |u − u0| (rounded at the tip over ε = 1e-7, so that it has a slope there, 0),
    u ~ N(u0, σ²): FOSM's σ is 0, the true mean is kσ√(2/π) and the true std kσ√(1 − 2/π)."""
    k = 1000.0  # deg per unit friction: 10 deg at 1 σ

    def f(u):
        return k * jnp.sqrt((u[0] - U0) ** 2 + 1e-14)

    jac = jax.jacfwd(f)(jnp.array([U0, 0.1]))
    out0 = Out(*(np.array([v]) for v in (100.0, 0.0, float(f(jnp.array([U0, 0.1]))), 215.0)),
               n_s=np.array([N]))  # fmt: skip
    jac4 = np.zeros((1, 4, 2))
    jac4[0, 2] = np.asarray(jac)
    fo = unc.fosm_from(out0, jac4, [U0, 0.1], [SIG, SIG], N)
    assert fo.std.r_d[0] == 0.0

    u = unc.qmc_floors(4096, [U0, 0.1], [SIG, SIG], seed=3, params=FLOOR)
    est = unc.estimate_from(outcome(u, r_d=k * np.abs(u[:, 0] - U0)), u, None, N)
    assert est.mean.r_d[0] == pytest.approx(k * SIG * np.sqrt(2 / np.pi), rel=0.01)
    assert est.std.r_d[0] == pytest.approx(k * SIG * np.sqrt(1 - 2 / np.pi), rel=0.01)
    # |R_d| <= 5 deg <=> |u - u0| <= 0.5 σ: P = 2Φ(0.5) − 1
    assert est.feasible_fraction[0] == pytest.approx(2 * norm.cdf(0.5) - 1, abs=0.01)


def test_a_v_shaped_response_sigma_points_give_the_quadratures_values():
    """Three points 0, ±√3σ with weights 2/3, 1/6, 1/6 (UT and GH agree for one axis):
    mean kσ/√3, std kσ√(2/3) — not zero, unlike FOSM."""
    k = 1000.0
    for rule in ("ut", "gh"):
        pts, w = unc.sigma_points([U0], [SIG], rule)
        out = outcome(pts, r_d=k * np.abs(pts[:, 0] - U0))
        est = unc.estimate_from(out, pts, w, N, method=f"sigma-{rule}")
        assert est.mean.r_d[0] == pytest.approx(k * SIG / np.sqrt(3), rel=1e-9)
        assert est.std.r_d[0] == pytest.approx(k * SIG * np.sqrt(2 / 3), rel=1e-9)
        assert est.feasible_fraction[0] == pytest.approx(2 / 3)  # only the centre is feasible


def _two_sided(mean, std, limit):
    return norm.cdf((limit - mean) / std) - norm.cdf((-limit - mean) / std)


def test_central_differences_on_a_linear_model_give_fosms_moments_and_the_gaussian_chance():
    """Three axes; R_d and X_d linear in disjoint ones: the cd estimate's mean and std are
    the exact ones, its chance the product of the two Gaussian probabilities, and that
    chance is what a large quasi-random sample of the same model counts."""
    mean, sigma = np.array([0.1, 0.1, 1.0]), np.array([0.01, 0.02, 0.1])
    a = np.array([300.0, -100.0, 0.0])  # deg per unit of each axis
    b = np.array([0.0, 0.0, 150.0])  # mm per unit

    def model(u):
        p = len(u)
        return Out(y_d=np.full((1, p), 120.0), x_d=(8.0 + (u - mean) @ b)[None],
                   r_d=(1.5 + (u - mean) @ a)[None], z_h=np.full((1, p), 215.0),
                   n_s=np.full((1, p), N))  # fmt: skip

    pts, _ = unc.sigma_points(mean, sigma, "cd")
    assert pts.shape == (7, 3)
    np.testing.assert_array_equal(pts[0], mean)
    np.testing.assert_allclose(pts[1:4] - mean, np.diag(sigma), atol=1e-15)
    np.testing.assert_allclose(pts[4:] - mean, -np.diag(sigma), atol=1e-15)
    est = unc.central_from(model(pts), pts, N)
    s_r, s_x = np.linalg.norm(a * sigma), np.linalg.norm(b * sigma)
    assert est.mean.r_d[0] == pytest.approx(1.5) and est.std.r_d[0] == pytest.approx(s_r)
    assert est.mean.x_d[0] == pytest.approx(8.0) and est.std.x_d[0] == pytest.approx(s_x)
    want = _two_sided(1.5, s_r, 5.0) * _two_sided(8.0, s_x, 30.0)
    assert 0.3 < want < 0.95  # both limits in play
    assert est.feasible_fraction[0] == pytest.approx(want, rel=1e-9)
    assert est.feasible_lower[0] == est.feasible_fraction[0] and est.method == "sigma-cd"
    u = unc.sample_parameters(20000, mean, sigma, 3, None)
    counted = unc.estimate_from(model(u), u, None, N).feasible_fraction[0]
    assert counted == pytest.approx(want, abs=0.01)


def test_central_differences_see_a_v_at_the_mean_and_count_falls():
    """FakeEvaluator's heading is a V in the friction with its tip at the mean, where FOSM's
    σ is 0.  The cd estimate's second difference gives it the std kσ, and the chance
    2Φ(5/(kσ)) − 1, which is the exact feasible probability of the V (|u| ≤ 5/k); a sample
    counts the same.  A point that falls scales the chance by the share that stands."""
    c = cfg(estimator="sigma", sigma_rule="cd", bands="none")
    f = robust.SampledObjective(FakeEvaluator(), c)
    assert len(f.points) == 5  # the floor's two parameters: 2·2 + 1
    d = np.zeros((2, 4, 5))
    d[:, 1, 0], d[:, 2, 0] = 3.0, 36.0  # walks on every point
    d[1, 2, 0] = 5.0  # falls above friction 0.105: on the +σ friction point
    e = f.estimate(d)[0]
    k = 1000.0 * (1 - 0.95 * 3.0 / 6.9)
    exact = 2 * norm.cdf(5.0 / (k * SIG)) - 1
    assert 0.2 < exact < 0.9
    assert e.std.r_d[0] == pytest.approx(k * SIG) and e.mean.r_d[0] == 0.0
    assert e.feasible_fraction[0] == pytest.approx(exact, rel=1e-9)
    u = unc.qmc_floors(4096, [U0, 0.1], [SIG, SIG], seed=3, params=FLOOR)
    counted = unc.estimate_from(FakeEvaluator()(d[:1], u[None]), u, None, N)
    assert counted.feasible_fraction[0] == pytest.approx(exact, abs=0.01)
    via = unc.sigma_point_estimate(d, [U0, 0.1], [SIG, SIG], "cd", evaluator=FakeEvaluator())
    np.testing.assert_array_equal(via.feasible_fraction, e.feasible_fraction)
    assert e.standing_fraction[1] == pytest.approx(4 / 5)
    assert e.feasible_fraction[1] == pytest.approx(exact * 4 / 5, rel=1e-9)
    # F: the chance's shortfall at the chance weight, no sample noise
    ev = f(d[:1])
    assert ev.value[0] == pytest.approx(-(200 - 9.0) + 500 * (0.9 - exact))
    with pytest.raises(ValueError, match="chance_softness does not apply to sigma_rule 'cd'"):
        cfg(estimator="sigma", sigma_rule="cd", chance_softness=0.1)
    assert robust.estimator_record(c)["floors"] == 5
    assert robust.estimator_record(c)["sigma_rule"] == "cd"
    with pytest.raises(ValueError, match="sigma_rule must be one of ut, gh, cd"):
        cfg(estimator="sigma", sigma_rule="xx")


def test_a_linear_model_all_three_estimators_agree():
    a, b = 300.0, -40.0  # mm per unit friction, per unit restitution
    mean, sigma = np.array([U0, 0.1]), np.array([SIG, 2 * SIG])
    true_std = np.hypot(a * sigma[0], b * sigma[1])

    def y(u):
        return 150.0 + a * (u[..., 0] - mean[0]) + b * (u[..., 1] - mean[1])

    jac4 = np.zeros((1, 4, 2))
    jac4[0, 0] = np.asarray(jax.jacfwd(lambda u: y(u))(jnp.asarray(mean)))
    out0 = Out(np.array([150.0]), np.zeros(1), np.zeros(1), np.array([215.0]), np.array([N]))
    fo = unc.fosm_from(out0, jac4, mean, sigma, N)
    assert fo.std.y_d[0] == pytest.approx(true_std, rel=1e-12)
    for rule in ("ut", "gh"):
        pts, w = unc.sigma_points(mean, sigma, rule)
        est = unc.estimate_from(outcome(pts, y_d=y(pts)), pts, w, N)
        assert est.mean.y_d[0] == pytest.approx(150.0, abs=1e-9)
        assert est.std.y_d[0] == pytest.approx(true_std, rel=1e-9)
    u = unc.qmc_floors(1024, mean, sigma, seed=0, params=FLOOR)
    est = unc.estimate_from(outcome(u, y_d=y(u)), u, None, N)
    assert est.mean.y_d[0] == pytest.approx(150.0, abs=0.01 * true_std)
    assert est.std.y_d[0] == pytest.approx(true_std, rel=0.01)


def test_a_step_response_gives_the_normal_cdf_as_the_feasible_fraction():
    """Feasible iff u < c (R_d jumps to 10 deg above c): P = Φ((c − u0)/σ)."""
    c = U0 + 0.7 * SIG
    u = unc.qmc_floors(2048, [U0, 0.1], [SIG, SIG], seed=5, params=FLOOR)
    est = unc.estimate_from(outcome(u, r_d=np.where(u[:, 0] < c, 0.0, 10.0)), u, None, N)
    assert est.feasible_fraction[0] == pytest.approx(norm.cdf(0.7), abs=0.005)
    assert est.standing_fraction[0] == 1.0
    # falls count as infeasible, and in the standing fraction
    fell = u[:, 1] > 0.1 + SIG
    est = unc.estimate_from(outcome(u, standing=~fell), u, None, N)
    assert est.standing_fraction[0] == pytest.approx(norm.cdf(1.0), abs=0.005)
    assert est.feasible_fraction[0] == est.standing_fraction[0]


# ------------------------------------------------------------- the bound and the floors


def test_qmc_floors_are_normal_deterministic_and_truncated():
    u = unc.qmc_floors(1024, [U0, 0.1], [SIG, SIG], seed=7, params=FLOOR)
    assert u.shape == (1024, 2)
    np.testing.assert_array_equal(u, unc.qmc_floors(1024, [U0, 0.1], [SIG, SIG], 7, FLOOR))
    assert not np.array_equal(u, unc.qmc_floors(1024, [U0, 0.1], [SIG, SIG], 8, FLOOR))
    # QMC: the mean is much closer than a random sample's 0.01/√1024 = 3.1e-4
    assert np.abs(u.mean(0) - 0.1).max() < 3e-5
    assert u.std(0) == pytest.approx([SIG, SIG], rel=0.03)
    wide = unc.qmc_floors(512, [0.05, 0.5], [0.05, 0.4], seed=1, params=FLOOR)  # 1 σ from 0
    assert (wide[:, 0] > 0).all() and ((wide[:, 1] > 0) & (wide[:, 1] < 1)).all()
    # a normal truncated at 0: only the valid half of N(0.05, 0.05²) below 0 is cut
    assert (wide[:, 0] < 0.05).mean() == pytest.approx(
        (norm.cdf(0) - norm.cdf(-1)) / (1 - norm.cdf(-1)), abs=0.04
    )


def test_sigma_points_integrate_the_second_moments_exactly():
    mean, sigma = np.array([0.1, 0.1, 1.0]), np.array([0.01, 0.02, 0.1])
    for rule, count in (("ut", 7), ("gh", 27)):
        pts, w = unc.sigma_points(mean, sigma, rule)
        assert pts.shape == (count, 3) and w.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(w @ pts, mean, rtol=1e-12)
        cov = (pts - mean).T @ np.diag(w) @ (pts - mean)
        np.testing.assert_allclose(cov, np.diag(sigma**2), atol=1e-15)


def test_floor_streams_never_share_a_seed():
    opt = {robust.floor_seed(robust.OPTIMIZER_STREAM, s, i) for s in range(4) for i in range(50)}
    val = {robust.floor_seed(robust.VALIDATION_STREAM, s) for s in (2024, 0, 1, 2, 3)}
    tune = {robust.floor_seed(robust.TUNING_STREAM, s) for s in (2024, 0, 1, 2, 3)}
    assert len(opt) == 200 and len(tune) == 5 and not opt & val and not tune & (opt | val)
    streams = (robust.OPTIMIZER_STREAM, robust.VALIDATION_STREAM, robust.TUNING_STREAM)
    assert len(set(streams)) == 3


# ------------------------------------------------------------- the robust objective


class _ValuesOnly:
    """What the stand-in evaluators below share: ``engine.Evaluator``'s attributes of a
    values-only engine on the floor's two parameters, N steps."""

    n_output_steps = N
    params = FLOOR
    n_params = 2
    nominal = np.array([0.1, 0.1])
    engine = "c"
    gives_jacobians = False
    model = None


class FakeEvaluator(_ValuesOnly):
    """An evaluator with the package's call signature whose outputs are analytic in the
    design and the floor: R_d = slope·|u_f − 0.1| with a slope of 1000 deg per unit friction
    that design[1, 0] (bounds 0..6.9 deg) flattens to 50 (a "V" the optimizer can flatten),
    Y_d = 200 − design[1, 0]² mm (the flat V costs speed), falls above friction
    0.1 + 0.001·design[2, 0] (bounds 0..36.3).  Records every env it is given."""

    def __init__(self):
        self.calls = []

    def __call__(self, designs, env):
        d = np.asarray(designs, float)
        e = np.asarray(env, float)
        self.calls.append((d.shape[0], e.shape))
        e = np.broadcast_to(e, (d.shape[0],) + e.shape[1:])
        f = e[..., 0]
        slope = 1000.0 * (1.0 - 0.95 * d[:, 1, 0:1] / 6.9)
        r = slope * np.abs(f - 0.1)
        y = 200.0 - d[:, 1, 0:1] ** 2 + 0 * f
        stand = f < 0.1 + 0.001 * d[:, 2, 0:1]
        z = np.zeros_like(f)
        return Out(y_d=y + z, x_d=z, r_d=r, z_h=z + 215.0, n_s=np.where(stand, N, 50))


def cfg(**kw):
    c = dict(robust.DEFAULTS, **search.DEFAULTS, mean=[0.1, 0.1], sigma=[0.01, 0.01])
    c.update(
        robust_iterations=30,
        floors=16,
        screen=4,
        renew_every=10,
        seed=0,
        robust_step_start=0.1,
        robust_step_end=0.01,
        target=0.9,  # 16 of 16 give the exact 80 % bound 0.2^(1/16) = 0.904
        confidence=0.8,
        chance_weight=500.0,
    )
    c.update(kw)
    return robust.complete_config(c)


def test_two_proposals_see_the_same_floors_in_one_call():
    ev = FakeEvaluator()
    f = robust.SampledObjective(ev, cfg(screen=16))
    f.renew(0)
    d = np.zeros((2, 4, 5))
    d[:, 2, 0] = 10.0
    ev2 = f.estimate(d)
    assert ev.calls == [(2, (1, 16, 2))]  # one call, one (1, P, n) env shared by both rows
    np.testing.assert_array_equal(ev2[0].values.r_d[0], ev2[0].values.r_d[1])


def test_screening_runs_the_rest_of_the_floors_only_for_proposals_feasible_on_all():
    ev = FakeEvaluator()
    f = robust.SampledObjective(ev, cfg())
    f.renew(0)
    good = np.zeros((4, 5))
    good[1, 0], good[2, 0] = 6.9, 36.0  # flat heading, stands to friction 0.136
    bad = np.zeros((4, 5))  # V of 1000 deg per unit: fails most floors
    r = f(np.stack([good, bad]))
    assert ev.calls == [(2, (1, 4, 2)), (2, (1, 12, 2))]  # the second call: the one passer
    assert list(r.outcome["floors"]) == [16, 4]
    assert r.outcome["feasible_fraction"][0] == 1.0 and r.outcome["feasible_fraction"][1] < 1
    # 16 of 16 feasible: the exact 80 % bound 0.904 >= 0.9, robust-feasible, no penalty; the
    # screened-out design is never robust-feasible and pays its shortfall on the 4 floors
    assert list(r.feasible) == [True, False]
    assert r.outcome["feasible_lower"][0] == pytest.approx(0.2 ** (1 / 16))
    assert r.value[0] == pytest.approx(-(200 - 6.9**2))
    assert r.value[0] < r.value[1]


def test_the_chance_constraint_is_met_only_with_enough_feasible_floors():
    ev = FakeEvaluator()
    good = np.zeros((1, 4, 5))
    good[0, 1, 0], good[0, 2, 0] = 6.9, 36.0
    f = robust.SampledObjective(ev, cfg(floors=64, screen=16, target=0.95))
    f.renew(0)
    r = f(good)
    assert r.outcome["feasible_lower"][0] == pytest.approx(unc.exact_lower(64, 64, 0.8))
    assert r.feasible[0] and r.value[0] == pytest.approx(-(200 - 6.9**2))
    good[0, 2, 0] = 18.0  # now falls above friction 0.118: 1.8 σ, about 3.6 % of floors
    r = f(good)
    # the screen is the 16 most extreme floors: it catches the tail failures, so the
    # design never runs the other 48
    assert not r.feasible[0] and r.outcome["floors"][0] == 16
    assert r.outcome["feasible_fraction"][0] < 1
    z = np.sum(((f.points - 0.1) / 0.01) ** 2, axis=1)
    assert z[:16].min() >= z[16:].max()


def test_renewal_draws_a_new_set_per_stage_and_the_same_set_again_for_a_stage():
    f = robust.SampledObjective(FakeEvaluator(), cfg())
    assert [f.stage_of(i) for i in (0, 1, 10, 11, 20, 21)] == [0, 0, 0, 1, 1, 2]
    f.renew(0)
    a = f.points.copy()
    f.renew(1)
    assert not np.array_equal(a, f.points)
    f.renew(0)
    np.testing.assert_array_equal(a, f.points)
    g = robust.SampledObjective(FakeEvaluator(), cfg(renew_every=0))
    assert g.stage_of(500) == 0


def _run(c, **kw):
    f = robust.SampledObjective(FakeEvaluator(), c)
    start = np.zeros((4, 5))
    start[2, 0] = 5.0
    return search.run(f, start, method="sa", iterations=c["robust_iterations"], seed=3,
                      config=robust.robust_config(c), **kw)  # fmt: skip


def test_the_sampled_robust_search_is_deterministic_and_resumes_exactly():
    c = cfg(robust_iterations=30, renew_every=7)
    full = _run(c)
    assert full == _run(c)
    snaps = []
    with pytest.raises(KeyboardInterrupt):

        def stop(snap):
            snaps.append(snap)
            if snap["iteration"] == 12:  # mid-stage (stages change at 8, 15, 22, 29)
                raise KeyboardInterrupt

        _run(c, checkpoint=stop, checkpoint_every=4)
    assert snaps[-1]["iteration"] == 12
    resumed = _run(c, resume=snaps[-1])
    assert resumed == full


def test_renewal_rescores_the_current_design_on_the_new_floors():
    """After a renewal the kernel's current F is that of the new floor set."""
    c = cfg(robust_iterations=9, renew_every=4, screen=16)
    f = robust.SampledObjective(FakeEvaluator(), c)
    start = np.zeros((4, 5))
    start[1, 0], start[2, 0] = 3.0, 5.0
    seen = []
    out = search.run(f, start, method="sa", iterations=9, seed=1, config=robust.robust_config(c),
                     progress=lambda p: seen.append((p.iteration, f.stage)))  # fmt: skip
    assert [s for _, s in seen] == [0, 0, 0, 0, 1, 1, 1, 1, 2]
    # the design it returns, scored on the last stage's floors, has the recorded F if it is
    # the kernel's best on that set: F of the best can only come from one of the sets
    best = np.asarray(out["best"]["design"])
    values = []
    for stage in range(3):
        f.renew(stage)
        values.append(float(f(best[None]).value[0]))
    assert any(v == pytest.approx(out["best"]["objective"], abs=1e-3) for v in values)


def test_a_sampled_search_flattens_the_v_and_meets_the_chance_constraint():
    """From a V of 1000 deg per unit friction that falls on half the floors, the search
    finds designs meeting the chance constraint: the optimizer sees the whole V."""
    c = cfg(robust_iterations=120, floors=64, screen=16, renew_every=25, target=0.95)
    out = _run(c)
    assert out["best"]["feasible"]
    o = out["best"]["outcome"]
    assert o["feasible_lower"] >= 0.95 and o["floors"] == 64


def test_a_speed_floor_is_a_constraint_on_the_mean_y_d():
    """``min_y_d`` [mm]: the design that holds on every floor (Y_d 200 − 6.9² = 152.4 mm) is
    robust-feasible at F = −μ_Yd under a floor of 150 mm; under 160 mm it is not, and pays
    ``MIN_Y_D_WEIGHT`` per mm short.  The record carries the floor only where one is set;
    a negative floor and a floor with FOSM are refused in one line."""
    d = np.zeros((1, 4, 5))
    d[0, 1, 0], d[0, 2, 0] = 6.9, 36.0
    got = {}
    for floor in (0.0, 150.0, 160.0):
        f = robust.SampledObjective(FakeEvaluator(), cfg(screen=16, min_y_d=floor))
        f.renew(0)
        got[floor] = f(d)
    y = 200 - 6.9**2
    for floor in (0.0, 150.0):
        assert got[floor].feasible[0] and got[floor].value[0] == pytest.approx(-y)
    assert not got[160.0].feasible[0]
    assert got[160.0].value[0] == pytest.approx(-y + robust.MIN_Y_D_WEIGHT * (160 - y))
    assert got[160.0].outcome["feasible_lower"][0] == pytest.approx(0.2 ** (1 / 16))
    assert "min_y_d" not in robust.estimator_record(cfg())
    rec = robust.estimator_record(cfg(min_y_d=120.0))
    assert rec["min_y_d"] == 120.0 and rec["min_y_d_weight"] == robust.MIN_Y_D_WEIGHT
    with pytest.raises(ValueError, match="min_y_d must be >= 0 mm"):
        cfg(min_y_d=-1.0)
    with pytest.raises(ValueError, match="min_y_d applies to the sample and sigma"):
        cfg(min_y_d=100.0, estimator="fosm", portfolio=False)


def test_a_sampled_search_with_a_speed_floor_stays_above_it():
    """The search that flattens the V trades Y_d for it (Y_d = 200 − design[1, 0]² mm); with
    a floor of 185 mm every robust-feasible design it reports walks at least 185 mm, and its
    best is faster than the best of the same search without the floor."""
    c = cfg(robust_iterations=120, floors=64, screen=16, renew_every=25, target=0.8)
    free = _run(c)
    held = _run(dict(c, min_y_d=185.0))
    assert free["best"]["feasible"] and free["best"]["outcome"]["y_d"] < 185.0
    for row in held["history"]:
        assert row["outcome"]["y_d"] >= 185.0 or not row["feasible"]
    assert held["best"]["outcome"]["y_d"] >= 185.0 > free["best"]["outcome"]["y_d"]


def test_the_margin_is_each_constraint_in_units_of_its_limit_and_nonnegative_where_feasible():
    """``objective.margin``: min((30 − |X_d|)/30, (5 − |R_d|)/5, (Z_h − 200)/15.9), the
    height's scale the standing robot's margin; −inf for a fall or a NaN; m ≥ 0 exactly
    where ``objective.feasible`` holds."""
    from mjx_gait import objective as obj
    from mjx_gait.model import STANDING_HIP_HEIGHT_MM

    assert obj.Z_SCALE_MM == pytest.approx(STANDING_HIP_HEIGHT_MM - obj.Z_MIN_MM)

    o = Out(y_d=np.array([100.0, 100.0, 100.0, 100.0, np.nan]),
            x_d=np.array([15.0, -3.0, 0.0, 0.0, 0.0]),
            r_d=np.array([1.0, -4.0, 0.0, 0.0, 0.0]),
            z_h=np.array([215.9, 215.9, 198.41, 215.9, 215.9]),
            n_s=np.array([N, N, N, 10, N]))  # fmt: skip
    m = obj.margin(o, N)
    np.testing.assert_allclose(m[:3], [0.5, 0.2, -0.1], atol=1e-12)
    assert m[3] == -np.inf and m[4] == -np.inf
    rng = np.random.default_rng(5)
    r = Out(y_d=np.full(400, 100.0), x_d=rng.normal(0, 30, 400), r_d=rng.normal(0, 5, 400),
            z_h=rng.normal(215, 20, 400), n_s=np.where(rng.random(400) < 0.1, 10, N))  # fmt: skip
    np.testing.assert_array_equal(obj.margin(r, N) >= 0, obj.feasible(r, N))


def test_a_soft_chance_sees_a_sample_move_before_it_crosses_its_limit():
    """On FakeEvaluator's V (R_d = slope·|u − 0.1|): two designs of the same count of
    feasible floors, the second with a flatter V, have the same hard L but a larger soft L,
    so F prefers the second only with ``chance_softness`` > 0; at τ → 0 the soft L is the
    hard one; robust-feasibility and the recorded L are the count's at any τ."""
    d = np.zeros((2, 4, 5))
    d[:, 2, 0] = 36.0  # standing on every floor
    d[0, 1, 0], d[1, 1, 0] = 3.0, 3.2  # slopes 587 and 560 deg per unit friction
    got = {}
    for tau in (0.0, 1e-9, 0.1):
        f = robust.SampledObjective(
            FakeEvaluator(), cfg(screen=16, bands="none", chance_softness=tau)
        )
        f.renew(0)
        got[tau] = f(d)
    hard = got[0.0]
    pts = f.points[:, 0]
    counts = [int(np.sum(s * np.abs(pts - 0.1) <= 5.0)) for s in (587.0, 560.0)]
    assert counts[0] == counts[1] < 16  # the same count, and not all feasible
    lower = hard.outcome["feasible_lower"]
    assert lower[0] == lower[1] and hard.value[1] - hard.value[0] == pytest.approx(
        (3.0**2 - 3.2**2) * -1.0
    )  # only the speed differs: the flatter V is slower
    np.testing.assert_allclose(got[1e-9].value, hard.value)
    soft = got[0.1]
    assert soft.value[1] < soft.value[0]  # the soft chance pays for the flatter V
    for g in got.values():
        np.testing.assert_array_equal(g.feasible, hard.feasible)
        np.testing.assert_array_equal(g.outcome["feasible_lower"], lower)
    # sigma points: L_τ is the quadrature-weighted mean of the sigmoids (FakeEvaluator's
    # Z_h 215 mm gives the height's margin 15/15.9; X_d is 0)
    from scipy.special import expit

    g = robust.SampledObjective(FakeEvaluator(), cfg(estimator="sigma", bands="none",
                                                     chance_softness=0.1))  # fmt: skip
    r = 1000.0 * (1 - 0.95 * 3.0 / 6.9) * np.abs(g.points[:, 0] - 0.1)
    lower = expit(np.minimum(1 - r / 5, 15 / 15.9) / 0.1) @ g.weights
    assert 0 < lower < 0.9  # the shortfall term is in play
    assert g(d[:1]).value[0] == pytest.approx(-(200 - 9.0) + 500 * (0.9 - lower))
    assert "chance_softness" not in robust.estimator_record(cfg())
    assert robust.estimator_record(cfg(chance_softness=0.1))["chance_softness"] == 0.1
    with pytest.raises(ValueError, match="chance_softness must be >= 0"):
        cfg(chance_softness=-0.1)
    with pytest.raises(ValueError, match="chance_softness applies to the sample and sigma"):
        cfg(chance_softness=0.1, estimator="fosm", portfolio=False)


class FallsOn(_ValuesOnly):
    """An evaluator that falls (N_s = 10) exactly on the floors whose friction is in
    ``bad`` and walks feasibly (Y_d 150 mm, X_d = R_d = 0, Z_h 215 mm) on every other one;
    records the env shape of every call."""

    def __init__(self, bad=()):
        self.bad = np.asarray(bad, float)
        self.calls = []

    def __call__(self, designs, env):
        d, e = np.asarray(designs, float), np.asarray(env, float)
        self.calls.append((d.shape[0], e.shape))
        f = np.broadcast_to(e, (d.shape[0],) + e.shape[1:])[..., 0]
        z = np.zeros_like(f)
        return Out(y_d=z + 150.0, x_d=z, r_d=z, z_h=z + 215.0,
                   n_s=np.where(np.isin(f, self.bad), 10, N))  # fmt: skip


def _objective(bad_at, **kw):
    """A ``SampledObjective`` on its first floor set whose stand-in falls on the floors at
    the given indices of that (extreme-first) set."""
    ev = FallsOn()
    f = robust.SampledObjective(ev, cfg(**kw))
    f.renew(0)
    ev.bad = f.points[list(bad_at), 0]
    assert len(set(ev.bad)) == len(bad_at)  # distinct frictions: the pattern is exact
    return f, ev


def test_a_low_target_does_not_pass_a_design_on_its_screen_alone():
    """--target 0.8 --confidence 0.7: one failure on the 8-floor screen leaves L >= 0.8
    reachable (31/32 gives 0.925), so the design runs on all 32 floors and is judged there:
    it falls on 7 of them (25/32: 0.722 < 0.8) and is not robust-feasible.  (Scored on the
    screen alone, 7 of 8 feasible gave Wilson's 0.801 >= 0.8: robust-feasible.)"""
    f, ev = _objective([0, 10, 12, 14, 16, 18, 20], floors=32, screen=8, target=0.8,
                       confidence=0.7)  # fmt: skip
    r = f(np.zeros((1, 4, 5)))
    assert ev.calls == [(1, (1, 8, 2)), (1, (1, 24, 2))]
    assert r.outcome["floors"][0] == 32 and r.outcome["feasible_fraction"][0] == 25 / 32
    assert r.outcome["feasible_lower"][0] == pytest.approx(unc.exact_lower(25, 32, 0.7))
    assert not r.feasible[0]


def test_one_failure_on_the_screen_is_allowed_where_the_target_allows_it():
    """P = 66 at the defaults (0.95, 80 %): 65/66 gives L = 0.955 >= 0.95, so a design that
    falls on the most extreme floor only is robust-feasible; two failures on the screen
    (64/66 at best: 0.936) reject it after the screen's 16 floors."""
    f, ev = _objective([0], floors=66, screen=16, target=0.95, confidence=0.8)
    r = f(np.zeros((1, 4, 5)))
    assert r.outcome["floors"][0] == 66 and r.feasible[0]
    assert r.outcome["feasible_lower"][0] == pytest.approx(unc.exact_lower(65, 66, 0.8))
    f, ev = _objective([0, 1], floors=66, screen=16, target=0.95, confidence=0.8)
    r = f(np.zeros((1, 4, 5)))
    assert ev.calls == [(1, (1, 16, 2))] and r.outcome["floors"][0] == 16 and not r.feasible[0]


def test_the_screen_rejects_exactly_where_the_target_is_out_of_reach():
    for p, target, conf in ((32, 0.95, 0.8), (66, 0.95, 0.8), (32, 0.8, 0.7), (8, 0.8, 0.8)):
        fails = np.arange(p + 1)
        reach = unc.exact_lower(p - fails, p, conf) >= target
        np.testing.assert_array_equal(robust.screen_rejects(fails, p, target, conf), ~reach)
    assert list(robust.screen_rejects([0, 1], 32, 0.95, 0.8)) == [False, True]
    assert list(robust.screen_rejects([0, 1, 2], 66, 0.95, 0.8)) == [False, False, True]


@pytest.mark.parametrize("quick", [False, True])
def test_the_chance_constraints_confidence_is_what_it_says(quick):
    """A design whose true P(feasible) is exactly the target passes the chance constraint
    with probability at most 1 − confidence (the exact bound's guarantee).  With Wilson's
    bound at the old 90 %, it passed 32/32 with probability 0.95^32 = 0.19 > 0.1."""
    from scipy.stats import binom

    c = robust.config(quick=quick)
    p, target, conf = c["floors"], c["target"], c["confidence"]
    k = np.arange(p + 1)
    passes = robust.chance_lower(k, p, conf) >= target
    assert passes[-1]  # reachable: p of p feasible floors pass
    assert binom.pmf(k[passes], p, target).sum() <= 1 - conf
    k32 = np.arange(33)
    wilson = [binomtest(int(j), 32).proportion_ci(0.8, method="wilson").low for j in k32]
    old = np.asarray(wilson) >= 0.95  # Wilson's one-sided 90 % bound (two-sided 80 %)
    assert binom.pmf(k32[old], 32, 0.95).sum() > 0.1  # what Wilson at "90 %" gave


def test_an_unreachable_target_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"target 0.95 is unreachable with 8 floors at confid"):
        robust.config(quick=True, target=0.95, confidence=0.9)  # the old --quick: L <= 0.750
    assert robust.config(floors=64, confidence=0.95)["floors"] == 64  # 64/64: 0.954


def test_bands_none_leaves_the_chance_constraint_alone():
    """A design feasible on every floor of the set whose 3σ band of R_d is over 5°: with the
    paper's bands it is not robust-feasible and pays their penalty; with ``bands="none"`` it
    is, at F = −μ_Yd.  FOSM refuses "none" (its constraints are the bands)."""
    d = np.zeros((1, 4, 5))
    d[0, 2, 0] = 30.0  # stands up to friction 0.13
    d[0, 1, 0] = 6.9 * (1 - 0.22) / 0.95  # slope 220 deg per unit friction
    with_bands = robust.SampledObjective(FakeEvaluator(), cfg(floors=16, screen=16))
    with_bands.renew(0)
    ev = with_bands(d)
    assert ev.outcome["feasible_fraction"][0] == 1.0  # every floor: |R_d| <= 5 deg
    assert abs(ev.outcome["r_d"][0]) + 3 * ev.outcome["sigma_r_d"][0] > 5.0  # the band fails
    assert not ev.feasible[0]
    alone = robust.SampledObjective(FakeEvaluator(), cfg(floors=16, screen=16, bands="none"))
    alone.renew(0)
    ev2 = alone(d)
    assert ev2.feasible[0]
    assert ev2.value[0] == pytest.approx(-ev2.outcome["y_d"][0])
    assert ev2.value[0] < ev.value[0]
    with pytest.raises(ValueError, match="bands 'none' leaves FOSM no constraint"):
        cfg(estimator="fosm", bands="none")


def test_band_sigmas_sets_the_bands_k():
    """The same design as above: its R_d band fails at the paper's k = 3 and holds at
    ``band_sigmas=2`` (|μ| + 2σ ≤ 5°, measured on the same floors), and the record says
    which k the stage used.  k ≤ 0 is refused in one line."""
    d = np.zeros((1, 4, 5))
    d[0, 2, 0] = 30.0
    d[0, 1, 0] = 6.9 * (1 - 0.22) / 0.95
    out = {}
    for k in (3.0, 2.0):
        f = robust.SampledObjective(FakeEvaluator(), cfg(floors=16, screen=16, band_sigmas=k))
        f.renew(0)
        out[k] = f(d)
    r, s = out[2.0].outcome["r_d"][0], out[2.0].outcome["sigma_r_d"][0]
    assert abs(r) + 2 * s <= 5.0 < abs(r) + 3 * s
    assert out[2.0].feasible[0] and not out[3.0].feasible[0]
    assert out[2.0].value[0] == pytest.approx(-out[2.0].outcome["y_d"][0])
    assert robust.estimator_record(cfg(band_sigmas=2.0))["band_sigmas"] == 2.0
    assert robust.estimator_record(cfg())["band_sigmas"] == 3.0
    with pytest.raises(ValueError, match="band_sigmas must be > 0, got 0"):
        cfg(band_sigmas=0)
    with pytest.raises(ValueError, match="band_sigmas applies to the sample and sigma"):
        cfg(estimator="fosm", band_sigmas=2.0)


def _det_doc(*designs):
    """A deterministic stage's record whose incumbents are ``designs`` in order (the last is
    the best), as ``search.run`` writes it."""
    hist = [{"iteration": 10 * (i + 1), "design": np.asarray(d).tolist(), "y_d": 0.0}
            for i, d in enumerate(designs)]  # fmt: skip
    return {"history": hist, "best": {"design": hist[-1]["design"], "iteration": hist[-1][
        "iteration"], "feasible": True}}  # fmt: skip


def test_the_robust_start_is_the_incumbent_of_least_robust_f_on_the_first_floors():
    """The fastest incumbent (the deterministic best: a V of 1000 deg per unit friction, falls
    above friction 0.1) is fragile; an earlier, slower one (flat V, stands to 0.136) meets the
    chance constraint: "incumbents" starts from it, "best" from the best.  Each candidate is
    scored alone, on the first floor set."""
    robust_one = np.zeros((4, 5))
    robust_one[1, 0], robust_one[2, 0] = 6.9, 36.0
    fragile = np.zeros((4, 5))
    slow = np.zeros((4, 5))
    slow[1, 0] = 6.9  # flat but falls above friction 0.1: fails half the floors
    det = _det_doc(slow, robust_one, fragile)
    ev = FakeEvaluator()
    f = robust.SampledObjective(ev, cfg())
    start, rec = robust.robust_start(f, det, "incumbents")
    np.testing.assert_array_equal(start, robust_one)
    assert rec["iteration"] == 20 and rec["proposals"] == 3
    assert [c["iteration"] for c in rec["candidates"]] == [30, 20, 10]  # the best first
    assert f.stage == 0 and all(n == 1 for n, _ in ev.calls)  # one design a call
    assert "incumbent of it. 20" in describe_start(rec) and "of 3 incumbents" in describe_start(rec)
    values = [c["objective"] for c in rec["candidates"]]
    assert rec["objective"] == min(values) == pytest.approx(-(200 - 6.9**2))
    start, rec = robust.robust_start(f, det, "best")
    np.testing.assert_array_equal(start, fragile)
    assert rec == {"how": "best", "iteration": 30}
    assert describe_start(rec) == "robust stage: starts from the deterministic best (it. 30)"
    # only the last N_INCUMBENTS are scored: with the robust one further back, the best stays
    many = _det_doc(robust_one, *[slow + 0.01 * i for i in range(robust.N_INCUMBENTS)], fragile)
    start, rec = robust.robust_start(f, many, "incumbents")
    assert rec["proposals"] == robust.N_INCUMBENTS and rec["iteration"] != 10
    with pytest.raises(ValueError, match="robust_start must be one of best, incumbents"):
        robust.robust_start(f, det, "fastest")
    with pytest.raises(ValueError, match="robust_start must be one of"):
        robust.config(robust_start="fastest")


def test_a_robust_start_whose_candidates_all_score_inf_is_the_deterministic_best():
    class Inf:
        def __call__(self, designs):
            n = len(designs)
            return search.Evaluation(np.full(n, np.inf), np.zeros(n, bool), {})

    a, b = np.zeros((4, 5)), np.ones((4, 5))
    start, rec = robust.robust_start(Inf(), _det_doc(a, b), "incumbents")
    np.testing.assert_array_equal(start, b)
    assert rec["iteration"] == 20 and rec["objective"] is None


class RecordingEvaluator(FakeEvaluator):
    """FakeEvaluator that also keeps every (designs, env) it is given."""

    def __init__(self):
        super().__init__()
        self.envs = []

    def __call__(self, designs, env):
        self.envs.append((np.asarray(designs, float), np.asarray(env, float)))
        return super().__call__(designs, env)


def _run_record(design, feasible=True, iteration=7):
    """A robust stage's record as ``choose_member`` reads it (its best)."""
    d = np.asarray(design, float)
    return {"best": {"design": d.tolist(), "feasible": feasible, "iteration": iteration,
                     "outcome": {"y_d": 200.0 - d[1, 0] ** 2}}}  # fmt: skip


def _fake_design(flatten, reach=36.0):
    d = np.zeros((4, 5))
    d[1, 0], d[2, 0] = flatten, reach
    return d


def test_the_portfolio_keeps_the_fastest_design_that_holds_on_its_selection_samples():
    """On FakeEvaluator: the flat V (design[1, 0] = 6.9: Y_d 152.4 mm, feasible almost
    everywhere), the sharp V (0: Y_d 200 mm, feasible only where |u_f − 0.1| ≤ 0.005, about
    38 %), and a V between (6.0: Y_d 164 mm, |u_f − 0.1| ≤ 0.029, about 99.6 %).  The sharp
    one is fastest but not admitted; the one between is kept.  Every design runs on the same
    ``selection_samples`` draws of the error model from ``SELECTION_STREAM``."""
    from mjx_gait.robust.stages import describe_portfolio

    c = cfg(selection_samples=512)
    members = [{"robust_start": "best", "bands": "3sigma"}, dict(robust.FAST_MEMBER),
               {"robust_start": "best", "bands": "none"}]  # fmt: skip
    runs = [_run_record(_fake_design(6.9)), _run_record(_fake_design(0.0)),
            _run_record(_fake_design(6.0))]  # fmt: skip
    ev = RecordingEvaluator()
    rec = robust.choose_member(runs, members, ev, c)
    port = rec["portfolio"]
    assert port["chosen"] == 2 and rec["best"] == runs[2]["best"]
    sel = [m["selection"] for m in port["members"]]
    assert [s["admitted"] for s in sel] == [True, False, True]
    assert sel[1]["feasible_fraction"] == pytest.approx(0.38, abs=0.06)
    assert sel[2]["mean_y_d"] == pytest.approx(164.0) and sel[0]["mean_y_d"] == pytest.approx(
        200 - 6.9**2)  # fmt: skip
    assert [m["chosen"] for m in port["members"]] == [False, False, True]
    assert port["others"] == [runs[0], runs[1]]
    assert "<- kept" in describe_portfolio(port).splitlines()[3]
    # a speed floor of 160 mm: the flat V (152.4 mm there) is no longer admitted, the one
    # between (164 mm) still is; at 170 mm none is, and the largest bound (the flat V) is kept
    rec = robust.choose_member(runs, members, FakeEvaluator(), dict(c, min_y_d=160.0))
    port = rec["portfolio"]
    assert [m["selection"]["admitted"] for m in port["members"]] == [False, False, True]
    assert port["chosen"] == 2 and "mean Y_d >= 160 mm" in port["rule"]
    rec = robust.choose_member(runs, members, FakeEvaluator(), dict(c, min_y_d=170.0))
    assert not any(m["selection"]["admitted"] for m in rec["portfolio"]["members"])
    assert rec["portfolio"]["chosen"] == 0
    # one call, the 512 draws of SELECTION_STREAM at the run's seed, common to the designs
    seed = robust.floor_seed(robust.SELECTION_STREAM, c["seed"])
    assert port["selection_seed"] == seed
    np.testing.assert_array_equal(np.concatenate([e for _, e in ev.envs], axis=1)[0],
                                  robust.error_model(c).random(512, seed))  # fmt: skip
    assert all(n == 3 for n, _ in ev.calls)
    # without the one between, the flat V: the sharp one's speed does not buy it in
    rec = robust.choose_member(runs[:2], members[:2], FakeEvaluator(), c)
    assert rec["portfolio"]["chosen"] == 0
    # a member with no robust-feasible best is never kept; with none at all, the first
    rec = robust.choose_member([_run_record(_fake_design(6.9), feasible=False), runs[1]],
                               members[:2], FakeEvaluator(), c)  # fmt: skip
    assert rec["portfolio"]["chosen"] == 1  # not admitted, but the only robust-feasible one
    assert "selection" not in rec["portfolio"]["members"][0]
    none = [_run_record(_fake_design(6.9), feasible=False)] * 2
    ev = FakeEvaluator()
    rec = robust.choose_member(none, members[:2], ev, c)
    assert rec["portfolio"]["chosen"] == 0 and not ev.calls
    assert "no robust-feasible design" in describe_portfolio(rec["portfolio"])


def test_the_final_selection_keeps_the_candidate_that_holds_on_fresh_samples():
    """On FakeEvaluator, a run whose in-loop best is the sharp V (Y_d 200 mm, feasible on
    about 38 % of floors: a 32-sample search can still crown it by luck) and whose floor sets
    ended on the flat V (6.9: 152.4 mm, feasible almost everywhere) and the V between (6.0:
    164 mm, about 99.6 %).  On 256 fresh samples of RESELECT_STREAM the sharp V is not
    robust-feasible and the one between is the fastest that is: kept, with its figures there;
    F there counts (a softness of the stage is not used); the in-loop best is kept in the
    record.  ``reselect`` = 2 takes only the in-loop best and the last floor set's."""
    from mjx_gait.robust.stages import describe_reselection

    c = cfg(bands="none", reselect=3, reselect_samples=256, chance_softness=0.1)
    sharp, flat, between = (_fake_design(v) for v in (0.0, 6.9, 6.0))
    run = _run_record(sharp, feasible=True, iteration=29)
    run["best"]["objective"] = -200.0
    run["stage_bests"] = [
        {"iteration": 9, "design": flat.tolist(), "objective": -150.0},
        {"iteration": 19, "design": between.tolist(), "objective": -160.0},
        {"iteration": 24, "design": between.tolist(), "objective": -161.0},
    ]

    ev = RecordingEvaluator()
    out = robust.reselect(run, ev, c, start=between)
    rec = out["reselection"]
    assert [r["start"] for r in rec["candidates"]] == [False, True, False]
    assert [r["iteration"] for r in rec["candidates"]] == [29, 24, 9]  # 19: the same as 24
    assert [r["robust_feasible"] for r in rec["candidates"]] == [False, True, True]
    assert rec["chosen"] == 1 and out["best"]["design"] == between.tolist()
    assert [r["design"] for r in rec["candidates"]] == [sharp.tolist(), between.tolist(),
                                                        flat.tolist()]  # fmt: skip
    assert out["best"]["feasible"] and out["best"]["iteration"] == 24
    assert out["best"]["objective"] == pytest.approx(-164.0)  # no shortfall: the count
    assert out["best"]["outcome"]["y_d"] == pytest.approx(164.0)
    assert out["best"]["outcome"]["floors"] == 256
    assert rec["candidates"][0]["feasible_fraction"] == pytest.approx(0.38, abs=0.07)
    assert rec["in_loop_best"] == run["best"] and run["best"]["design"] == sharp.tolist()
    seed = robust.floor_seed(robust.RESELECT_STREAM, c["seed"])
    assert rec["seed"] == seed and rec["samples"] == 256
    pts = robust.error_model(c).sample(256, seed)
    # every candidate on the same 256 samples: each call has the three, on a block of them
    assert all(np.array_equal(x, np.stack([sharp, between, flat])) for x, _ in ev.envs)
    np.testing.assert_array_equal(np.concatenate([e[0] for _, e in ev.envs]), pts)
    lines = describe_reselection(rec).splitlines()
    assert "3 candidates on 256 samples" in lines[0] and "<- kept" in lines[2]
    assert "the start design" in lines[2] and "start" not in lines[1]
    two = robust.reselect(run, FakeEvaluator(), dict(c, reselect=2))
    assert [r["iteration"] for r in two["reselection"]["candidates"]] == [29, 24]
    # none robust-feasible there: the least F (the shortfall's penalty decides)
    worse = dict(run, stage_bests=[{"iteration": 9, "design": _fake_design(1.0).tolist(),
                                    "objective": -199.0}])  # fmt: skip
    out = robust.reselect(worse, FakeEvaluator(), c)
    rows = out["reselection"]["candidates"]
    assert not any(r["robust_feasible"] for r in rows) and not out["best"]["feasible"]
    f = [r["objective"] for r in rows]
    assert out["reselection"]["chosen"] == int(np.argmin(f)) and f[0] != f[1]
    with pytest.raises(ValueError, match="reselect applies to the sample estimator"):
        cfg(reselect=2, estimator="sigma")
    with pytest.raises(ValueError, match="reselect must be a whole number"):
        cfg(reselect=-1)


def test_the_delivery_check_delivers_the_design_that_holds_on_more_samples():
    """On FakeEvaluator: a run that ended with no robust-feasible design.  Its best by F, the
    V between (6.0: feasible on about 99.6 % of floors), and the deterministic best, the sharp
    V (0: about 38 %), run on the same ``delivery_samples`` draws of DELIVERY_STREAM; the run
    delivers the one feasible on more of them, and ``results.final_best`` and a design file
    give it.  The same fraction: the faster; a tie in both: the deterministic best; a
    robust-feasible best, a best that is the deterministic design, or ``delivery_samples`` 0:
    no check."""
    from mjx_gait import results as res
    from mjx_gait.robust.stages import describe_delivery

    c = cfg(bands="none", delivery_samples=256)
    sharp, between = _fake_design(0.0), _fake_design(6.0)
    det = _run_record(sharp, iteration=80)
    rob = _run_record(between, feasible=False, iteration=150)

    ev = RecordingEvaluator()
    rec = robust.deliver(det, rob, ev, c)
    assert rec["delivered"] == "robust_best" and rec["samples"] == 256
    fr = {k: v["feasible_fraction"] for k, v in rec["designs"].items()}
    assert fr["robust_best"] > 0.95 and fr["deterministic"] == pytest.approx(0.38, abs=0.07)
    assert rec["designs"]["robust_best"]["mean_y_d"] == pytest.approx(164.0)
    seed = robust.floor_seed(robust.DELIVERY_STREAM, c["seed"])
    assert rec["seed"] == seed
    assert all(np.array_equal(x, np.stack([sharp, between])) for x, _ in ev.envs)
    np.testing.assert_array_equal(np.concatenate([e[0] for _, e in ev.envs]),
                                  robust.error_model(c).random(256, seed))  # fmt: skip
    doc = {"deterministic": det, "robust": dict(rob, delivery=rec)}
    assert res.final_best(doc) is doc["robust"]["best"]
    design, what = res._pick_design({**doc, "kind": "robust"}, "f")
    assert design == between.tolist() and what.startswith("robust best (not robust-feasible")
    assert "<- delivered" in describe_delivery(rec).splitlines()[2]  # the robust best's line
    # without the record (a run before the check), the deterministic best, as before
    assert res.final_best({"deterministic": det, "robust": rob}) is det["best"]
    # the other way round: the robust best is the fragile one
    back = robust.deliver(_run_record(between), _run_record(sharp, feasible=False),
                          FakeEvaluator(), c)  # fmt: skip
    assert back["delivered"] == "deterministic"
    back_doc = {"kind": "robust", "deterministic": _run_record(between),
                "robust": dict(_run_record(sharp, feasible=False), delivery=back)}  # fmt: skip
    design, what = res._pick_design(back_doc, "f")
    assert design == between.tolist() and what.startswith("deterministic best (")
    assert "delivered: feasible on" in what
    # the same reliability (both flat enough for every sample): the faster, 6.8's 153.8 mm
    flat, flatter = _fake_design(6.8), _fake_design(6.9)
    same = robust.deliver(_run_record(flatter), _run_record(flat, feasible=False),
                          FakeEvaluator(), c)  # fmt: skip
    assert same["designs"]["robust_best"]["feasible_fraction"] == pytest.approx(
        same["designs"]["deterministic"]["feasible_fraction"])  # fmt: skip
    assert same["delivered"] == "robust_best"
    assert robust.deliver(_run_record(flat), _run_record(flatter, feasible=False),
                          FakeEvaluator(), c)["delivered"] == "deterministic"  # fmt: skip
    # a tie in both (a coefficient the fake ignores): the deterministic best
    twin = flat.copy()
    twin[0, 0] = 1.0
    tie = robust.deliver(_run_record(flat), _run_record(twin, feasible=False), FakeEvaluator(), c)
    assert tie["designs"]["robust_best"] == tie["designs"]["deterministic"]
    assert tie["delivered"] == "deterministic"
    ev = FakeEvaluator()
    assert robust.deliver(det, _run_record(between), ev, c) is None  # robust-feasible
    assert robust.deliver(det, _run_record(sharp, feasible=False), ev, c) is None
    assert robust.deliver(det, rob, ev, dict(c, delivery_samples=0)) is None
    assert not ev.calls
    for bad in (-1, 2.5):
        with pytest.raises(ValueError, match="delivery_samples must be a whole number"):
            cfg(delivery_samples=bad)


def test_the_portfolio_rule_and_its_members():
    from mjx_gait.robust.stages import pick_member

    assert pick_member([0.96, 0.99], [150.0, 120.0], 0.95) == 0  # both admitted: faster
    assert pick_member([0.94, 0.99], [150.0, 120.0], 0.95) == 1  # the faster fails the bound
    assert pick_member([0.90, 0.93], [150.0, 120.0], 0.95) == 1  # none: the larger bound
    assert pick_member([0.97, 0.97], [130.0, 130.0], 0.95) == 0  # ties: the first
    assert pick_member([0.97, 0.97], [np.nan, 100.0], 0.95) == 1
    # a speed floor [mm]: the faster one below it is not admitted; none above it: the bound
    assert pick_member([0.96, 0.99], [95.0, 120.0], 0.95, min_y_d=100.0) == 1
    assert pick_member([0.96, 0.99], [150.0, 120.0], 0.95, min_y_d=100.0) == 0
    assert pick_member([0.99, 0.96], [95.0, 120.0], 0.95, min_y_d=100.0) == 1
    assert pick_member([0.99, 0.96], [95.0, 90.0], 0.95, min_y_d=100.0) == 0
    assert pick_member([0.97, 0.99], [100.0, np.nan], 0.95, min_y_d=100.0) == 0
    first = {"robust_start": "best", "bands": "3sigma", "chance_weight": 100.0}
    fast = {**robust.FAST_MEMBER, "chance_weight": 100.0}
    assert robust.FIRM_MEMBER == {**robust.FAST_MEMBER, "chance_weight": 1000.0}
    w100 = cfg(chance_weight=100.0)  # the default weight (this module's cfg uses 500)
    assert robust.portfolio_members(w100) == [first, fast, robust.FIRM_MEMBER]
    assert robust.portfolio_members(dict(w100, portfolio=False)) == [first]
    # a member the same as an earlier one is not run twice
    assert robust.portfolio_members(dict(w100, **robust.FAST_MEMBER)) == [
        fast, robust.FIRM_MEMBER]  # fmt: skip
    assert robust.portfolio_members(cfg(chance_weight=1000.0)) == [
        {**first, "chance_weight": 1000.0}, robust.FIRM_MEMBER]  # fmt: skip
    # FAST_MEMBER takes the config's chance weight, FIRM_MEMBER keeps its own
    assert robust.portfolio_members(cfg(chance_weight=300.0))[1:] == [
        {**robust.FAST_MEMBER, "chance_weight": 300.0}, robust.FIRM_MEMBER]  # fmt: skip
    assert cfg()["portfolio"] is True and cfg(estimator="sigma")["portfolio"] is True
    assert cfg(estimator="fosm")["portfolio"] is False
    with pytest.raises(ValueError, match="use --no-portfolio with --estimator fosm"):
        cfg(estimator="fosm", portfolio=True)
    with pytest.raises(ValueError, match="selection_samples must be >= 1"):
        cfg(selection_samples=0)


def test_the_validation_takes_the_robust_best_by_f_when_nothing_was_robust_feasible():
    """``validated_designs``: a robust-feasible best is validated as ``robust``; a robust
    stage that found none has its best by F validated as ``robust_best`` (unless it is the
    deterministic design itself); no robust stage: the deterministic design alone."""
    from mjx_gait.robust import validated_designs

    det, other = _fake_design(0.0).tolist(), _fake_design(3.0).tolist()
    doc = {"deterministic": {"best": {"design": det}}, "robust": None}
    assert validated_designs(doc) == {"deterministic": det}
    doc["robust"] = {"best": {"design": other, "feasible": True}}
    assert validated_designs(doc) == {"deterministic": det, "robust": other}
    doc["robust"]["best"]["feasible"] = False
    assert validated_designs(doc) == {"deterministic": det, "robust_best": other}
    doc["robust"]["best"]["design"] = det
    assert validated_designs(doc) == {"deterministic": det}
