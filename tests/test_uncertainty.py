"""FOSM (jax.jacfwd), finite differences and Monte Carlo; the robust objective (docs/robust.md)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import STAND_SWAY, WALKER, blend, outcome_in_batches

import mjx_gait as mg
from mjx_gait import objective as obj
from mjx_gait import uncertainty as unc
from mjx_gait.rollout import FLOOR, Outcome, Parameter

# --------------------------------------------------------------- analytic toy

# A linear stand-in for the rollout: every output is c_k + A_k · u (+ a design term),
# so FOSM is exact and Monte Carlo must converge to it.
A = np.array([[30.0, -4.0], [-12.0, 2.0], [1.5, 0.5], [-0.2, 0.05]])  # (4 outputs, 2 params)
C = np.array([100.0, -5.0, 1.0, 210.0])
TOY_PARAMS = (
    Parameter("p0", "1", 0.1, None),
    Parameter("p1", "1", 0.2, None),
)


def linear_rollout(a):
    """The rollout c + a · u (+ a design term on Y_d), for a (4 outputs, n params)."""

    def rollout(design, u):
        v = jnp.asarray(C) + jnp.asarray(a) @ u + jnp.sum(design) * jnp.array([1.0, 0, 0, 0])
        return Outcome(v[0], v[1], v[2], v[3], jnp.array(240, jnp.int32))

    return rollout


toy_rollout = linear_rollout(A)


@pytest.fixture(scope="module")
def toy():
    with jax.enable_x64(True):
        return mg.Evaluator.from_rollout(toy_rollout, params=TOY_PARAMS, dtype=jnp.float64)


@pytest.mark.x64
def test_fosm_equals_closed_form_on_linear_model(toy):
    designs = np.stack([np.zeros((4, 5)), np.ones((4, 5)) * 0.5])
    sigma = np.array([0.01, 0.03])
    f = unc.fosm(designs, mean=(0.1, 0.2), sigma=sigma, evaluator=toy)
    exact = np.sqrt(((A * sigma) ** 2).sum(axis=1))  # Eq. 36
    for k, name in enumerate(unc.OUTPUTS):
        np.testing.assert_allclose(getattr(f.std, name), exact[k], rtol=1e-12)
        np.testing.assert_allclose(getattr(f.jacobian, name), np.tile(A[k], (2, 1)), rtol=1e-12)
    np.testing.assert_allclose(f.mean.y_d, C[0] + A[0] @ [0.1, 0.2] + [0.0, 10.0], rtol=1e-12)


@pytest.mark.x64
def test_monte_carlo_converges_to_fosm_on_linear_model(toy):
    sigma = np.array([0.01, 0.03])
    exact = np.sqrt(((A * sigma) ** 2).sum(axis=1))
    errs = []
    for n in (64, 4096):
        mc = unc.monte_carlo(np.zeros((1, 4, 5)), n, (0.1, 0.2), sigma, seed=3, evaluator=toy)
        errs.append(np.array([getattr(mc.std, k)[0] for k in unc.OUTPUTS]) / exact - 1)
    # the standard error of a sample std is σ/√(2N): at N = 4096 that is 1.1 %; allow 4 SE
    assert np.all(np.abs(errs[1]) < 4 / np.sqrt(2 * 4096))
    assert np.abs(errs[1]).max() < np.abs(errs[0]).max()
    assert mc.feasible_fraction[0] == 1.0  # y=... x=-5±, r=1±, z=210: every constraint met


@pytest.mark.x64
def test_monte_carlo_uses_common_samples_and_seed(toy):
    d = np.stack([np.zeros((4, 5)), np.ones((4, 5))])
    a = unc.monte_carlo(d, 16, (0.1, 0.2), (0.01, 0.01), seed=5, evaluator=toy)
    b = unc.monte_carlo(d, 16, (0.1, 0.2), (0.01, 0.01), seed=5, evaluator=toy)
    c = unc.monte_carlo(d, 16, (0.1, 0.2), (0.01, 0.01), seed=6, evaluator=toy)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    # same samples for both designs: the difference is the design term only (20 mm)
    np.testing.assert_allclose(a.values.y_d[1] - a.values.y_d[0], 20.0, rtol=1e-12)


@pytest.mark.x64
def test_monte_carlo_is_an_estimate_with_the_exact_bound(toy):
    """One estimator family: ``monte_carlo`` gives the ``Estimate`` that ``sample_estimate``
    gives on its samples, with the standing fraction and the exact (Clopper–Pearson) bound."""
    d = np.stack([np.zeros((4, 5)), np.ones((4, 5))])
    mc = unc.monte_carlo(d, 16, (0.1, 0.2), (0.01, 0.01), seed=5, evaluator=toy, chunk=6)
    assert isinstance(mc, unc.Estimate) and mc.method == "monte-carlo" and mc.n == 16
    np.testing.assert_array_equal(mc.points, unc.sample_parameters(16, (0.1, 0.2), (0.01, 0.01), 5))
    same = unc.sample_estimate(d, mc.points, evaluator=toy)  # one call, not 6 chunks
    for k in unc.OUTPUTS:
        np.testing.assert_allclose(getattr(mc.values, k), getattr(same.values, k), rtol=1e-12)
        np.testing.assert_allclose(getattr(mc.std, k), getattr(same.std, k), rtol=1e-12)
    np.testing.assert_array_equal(mc.standing_fraction, [1.0, 1.0])
    np.testing.assert_array_equal(mc.feasible_fraction, [1.0, 1.0])
    # all 16 feasible: 0.05^(1/16) = 0.829 at 95 % (Wilson's bound said 0.855)
    np.testing.assert_allclose(mc.feasible_lower, 0.05 ** (1 / 16), rtol=1e-12)
    assert not hasattr(unc, "MonteCarlo") and not hasattr(mc, "survived_fraction")


def test_estimates_take_the_horizon_from_the_evaluator():
    """A 30-step evaluator's standing rollouts (N_s = 30) stand: no 240-step default."""

    def short(design, u):
        return Outcome(u[0], 0.0 * u[0], 0.0 * u[0], 210.0 + 0.0 * u[0], jnp.array(30, jnp.int32))

    ev = mg.Evaluator.from_rollout(short, params=TOY_PARAMS, n_output_steps=30)
    est = unc.monte_carlo(np.zeros((1, 4, 5)), 4, (0.1, 0.2), (0.01, 0.01), evaluator=ev)
    assert est.standing_fraction[0] == 1.0 and est.feasible_fraction[0] == 1.0
    with pytest.raises(TypeError):  # the horizon is required, never assumed
        unc.estimate_from(ev(np.zeros((1, 4, 5)), est.points[None]), est.points, None)


def test_samples_and_qmc_floors_share_one_redraw(monkeypatch):
    """Both draws redraw what the parameters refuse the same way, and give up with the
    same one-line message after ``MAX_REDRAWS`` redraws."""

    def never(v):
        raise ValueError("x is never valid")

    u = unc.qmc_floors(64, [0.05, 0.5], [0.05, 0.3], seed=0, params=FLOOR)  # 16 % redrawn
    assert u.shape == (64, 2) and np.all(u[:, 0] > 0) and np.all((u[:, 1] > 0) & (u[:, 1] < 1))
    p = Parameter("x", "1", 0.5, apply=None, check=never)
    monkeypatch.setattr(unc, "MAX_REDRAWS", 3)
    for draw, what in ((unc.sample_parameters, "samples"), (unc.qmc_floors, "floors")):
        with pytest.raises(ValueError) as exc:
            draw(4, [0.5], [0.1], params=(p,))
        assert str(exc.value).startswith(f"4 of 4 {what} still outside the valid range of (x) "
                                         "after 3 redraws")  # fmt: skip


def test_samples_outside_valid_range_are_redrawn():
    u = unc.sample_parameters(2000, [0.05, 0.5], [0.05, 0.3], seed=0, params=FLOOR)
    assert u.shape == (2000, 2)
    assert np.all(u[:, 0] > 0) and np.all((u[:, 1] > 0) & (u[:, 1] < 1))


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"sigma": (-0.01, 0.01)}, "sigma must be >= 0"),
        ({"mean": (0.0, 0.1)}, "friction must be finite and > 0"),
        ({"mean": (0.1, 1.2)}, "restitution must be finite and in"),
        ({"mean": (0.1, 0.1, 0.1)}, "mean must have 2 entries"),
    ],
)
@pytest.mark.x64
def test_bad_fosm_inputs_raise_value_error(ev64_short, kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        unc.fosm(STAND_SWAY[None], evaluator=ev64_short, **kwargs)


# --------------------------------------------------------------- the robot


@pytest.fixture(scope="module")
def fosm_short(ev64_short):
    """FOSM of two standing gaits and one that falls, one design a call: the split layout
    at B = 1, the program test_sweeps' tangents use too (one compile for both files)."""
    designs = np.stack([STAND_SWAY, blend(WALKER, 0.5), mg.PRESETS["paper-sa483"]])
    with jax.enable_x64(True):
        u, s = unc.mean_and_sigma(ev64_short, None, None)  # fosm's defaults
        out, jac = unc.values_and_jacobians_each(designs, u, evaluator=ev64_short)
        return designs, unc.fosm_from(out, jac, u, s, ev64_short.n_output_steps)


@pytest.mark.x64
def test_fosm_values_equal_the_evaluator_and_jacobians_are_nonzero(ev64_short, fosm_short):
    designs, f = fosm_short
    out = outcome_in_batches(ev64_short, designs, [0.1, 0.1], batch=2)  # B <= 2: shared
    for k in unc.OUTPUTS:
        np.testing.assert_allclose(getattr(f.mean, k), np.asarray(getattr(out, k)), atol=1e-9)
    jy = f.jacobian.y_d[:2]  # friction and restitution both reach Y_d through the MJX model
    assert jy.shape == (2, 2) and np.all(np.isfinite(jy)) and np.all(np.abs(jy) > 1e-3)
    assert np.all(np.isfinite(f.std.y_d[:2])) and np.all(f.std.y_d[:2] > 0)


def test_fosm_of_a_fallen_design_is_infinite_not_nan(fosm_short):
    _, f = fosm_short
    assert int(f.n_s[2]) < 60, "paper-sa483 falls within 1.2 s in this model"
    for k in unc.OUTPUTS:
        assert np.isinf(getattr(f.std, k)[2])
        assert not np.isnan(getattr(f.jacobian, k)[2]).any()


@pytest.mark.x64
def test_a_further_parameter_leaves_the_other_sensitivities_unchanged_in_both_layouts():
    """The Jacobian columns of a 2-parameter evaluator equal the first two of a 3-parameter
    one whose third parameter moves other outputs, in the joint layout (one row a design)
    and the split one (one row a (design, parameter)): no column mix-up, no leak.  On an
    analytic rollout (the layouts are the evaluator's, not the model's); the MJX split
    layout is ``fosm_short``'s, the MJX joint layout test_jacfwd_equals_central_differences'."""
    a3 = np.concatenate([A, [[0.0], [7.0], [0.0], [-3.0]]], axis=1)  # p2 moves X_d and z_h
    rollout3 = linear_rollout(a3)
    p2 = Parameter("p2", "1", 1.0, None)
    ev2 = mg.Evaluator.from_rollout(toy_rollout, params=TOY_PARAMS, dtype=jnp.float64)
    ev3 = mg.Evaluator.from_rollout(rollout3, params=TOY_PARAMS + (p2,), dtype=jnp.float64)
    d = np.stack([STAND_SWAY, blend(WALKER, 0.5), WALKER])
    f2 = unc.fosm(d, evaluator=ev2, layout="joint")
    for layout in ("joint", "split"):
        f3 = unc.fosm(d, evaluator=ev3, layout=layout)
        for i, k in enumerate(unc.OUTPUTS):
            j2, j3 = getattr(f2.jacobian, k), getattr(f3.jacobian, k)
            assert j3.shape == (3, 3)
            np.testing.assert_allclose(j3[:, :2], j2, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(j3, np.broadcast_to(a3[i], (3, 3)), atol=1e-9)


# --------------------------------------------------------------- robust objective


class _O:
    def __init__(self, y, x, r, z):
        self.y_d, self.x_d, self.r_d, self.z_h = (np.asarray(v, float) for v in (y, x, r, z))


def test_robust_objective_equals_hand_computed_value():
    mean, std = _O(80.0, -20.0, 4.0, 205.0), _O(3.0, 4.0, 0.5, 2.0)
    # g1 = 20 + 12 − 30 = 2; g2 = 4 + 1.5 − 5 = 0.5; g3 = 200 − (205 − 6) = 1; h1 = 0
    # f = 80 − 9 = 71 (variance penalised); F = −71 + (2 + 0.5 + 1) = −67.5
    f = obj.robust_objective(mean, std, 240)
    assert float(f) == pytest.approx(-67.5)
    assert not bool(obj.robust_feasible(mean, std, 240))
    # γ = 2 and a fall at step 200: F = −71 + 2 (3.5 + 40) = 16
    assert float(obj.robust_objective(mean, std, 200, gamma=2.0)) == pytest.approx(16.0)
    ok = _O(80.0, -10.0, 1.0, 210.0)
    assert bool(obj.robust_feasible(ok, std, 240))
    assert float(obj.robust_objective(ok, std, 240)) == pytest.approx(-71.0)


def test_paper_eq28_preset_flips_only_the_variance_sign():
    p, d = obj.ROBUST_PRESETS["paper-eq28"], obj.ROBUST_PRESETS["default"]
    assert p._replace(variance_sign=d.variance_sign) == d and p.variance_sign == -d.variance_sign
    mean, std = _O(80.0, -10.0, 1.0, 210.0), _O(3.0, 1.0, 0.2, 1.0)
    assert float(obj.robust_objective(mean, std, 240, p)) == pytest.approx(-89.0)  # −(80 + 9)
    assert float(obj.robust_objective(mean, std, 240, d)) == pytest.approx(-71.0)  # −(80 − 9)


def test_robust_objective_of_infinite_sigma_is_infinite():
    mean, std = _O(80.0, -10.0, 1.0, 210.0), _O(np.inf, np.inf, np.inf, np.inf)
    assert np.isposinf(float(obj.robust_objective(mean, std, 100)))
    assert not bool(obj.robust_feasible(mean, std, 100))


# --------------------------------------------------------------- jacfwd vs FD, full 4.8 s

FD_REL, FD_ABS = 1e-3, 1e-3  # the criterion: relative 1e-3, or absolute 1e-3 [mm|deg]


#: compile options for programs a test runs once: the same HLO, less LLVM optimisation
_FAST_COMPILE = {"xla_backend_optimization_level": 0}


@pytest.mark.x64
def test_implicit_solver_tangents_equal_the_unrolled_ones_and_values_are_unchanged():
    """The implicit-function-theorem tangents of the contact solver (the default)
    against forward mode through every solver iteration, float64, 0.3 s of a
    walker with both feet switching contact; the solver swap stays inside tracing.

    Both programs are compiled with XLA's backend (LLVM) optimisation off: the claim is
    about the traced derivative, which that setting does not change, and it compiles
    both in about 2/3 of the CPU time (each is run once, 0.3 s of simulation)."""
    import jax

    from mjx_gait import _mjx
    from mjx_gait.model import robot_info
    from mjx_gait.rollout import make_rollout

    m = mg.load_model()
    design = jnp.asarray(blend(WALKER, 0.5), jnp.float64)
    u0 = jnp.array([0.1, 0.1], jnp.float64)
    res = {}
    for kind in ("implicit", "unrolled"):
        ro = make_rollout(m, robot_info(m), jnp.float64, n_output_steps=15, solver_tangents=kind)

        def g(u, ro=ro):
            o = ro(design, u)
            v = jnp.stack([o.y_d, o.x_d, o.r_d, o.z_h])
            return v, v

        program = jax.jit(jax.jacfwd(g, has_aux=True)).lower(u0)  # traced here
        jac, val = program.compile(compiler_options=_FAST_COMPILE)(u0)
        res[kind] = (np.asarray(val), np.asarray(jac))
        assert _mjx._solver.solve is _mjx._unrolled_solve  # restored after tracing
    (v_i, j_i), (v_u, j_u) = res["implicit"], res["unrolled"]
    np.testing.assert_allclose(v_i, v_u, rtol=1e-12)  # the same primal solver
    assert np.abs(j_u).max() > 1.0  # real slopes (mm per unit friction), not zeros
    # both are the derivative of the converged solution: they differ by its residual
    # (1e-8 / 6e-6 relative for friction / restitution, measured over 0.6 s);
    # a wrong Hessian or sign is off by O(1)
    np.testing.assert_allclose(j_i, j_u, rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="solver_tangents"):
        make_rollout(m, robot_info(m), solver_tangents="reverse")


@pytest.mark.slow
@pytest.mark.x64
def test_jacfwd_equals_central_differences_over_full_rollout(ev64):
    """float64, default model, 240 steps, two gaits that stay up; steps (1e-6, 1e-5)."""
    designs = np.stack([STAND_SWAY, blend(WALKER, 0.5)])
    f = unc.fosm(designs, evaluator=ev64)
    assert np.all(f.n_s == 240)
    fd = unc.finite_difference(designs, evaluator=ev64)
    for k in unc.OUTPUTS:
        jac, ref = getattr(f.jacobian, k), getattr(fd, k)
        err = np.abs(jac - ref)
        ok = (err <= FD_REL * np.abs(ref)) | (err <= FD_ABS)
        assert ok.all(), f"{k}: jacfwd {jac.tolist()} vs FD {ref.tolist()}"
    assert np.abs(f.jacobian.y_d).min() > 0.05  # the check compares real, non-zero slopes
