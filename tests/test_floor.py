"""Physics tests: what the model says friction and restitution are, measured back in the engine."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import floor, floorcheck

RESTITUTIONS = (0.05, 0.1, 0.3, 0.5)
RESTITUTION_TOL = 0.02  # absolute, on e measured by the drop test
STICK_SPEED_TOL = 1e-3  # m/s after 1 s of pushing with 0.8 μ m g
SLIDE_ACC_RTOL = 0.05  # relative, on (F − μ m g)/m at 1.2 μ m g


@pytest.mark.parametrize("e", RESTITUTIONS)
def test_drop_c(e):
    assert floorcheck.measure_restitution_c(e) == pytest.approx(e, abs=RESTITUTION_TOL)


def test_drop_mjx():
    got = floorcheck.measure_restitution_mjx(RESTITUTIONS)
    np.testing.assert_allclose(got, RESTITUTIONS, atol=RESTITUTION_TOL)


def test_closed_form_damping_would_be_wrong():
    """docs/model.md: the spring-damper formula misses in MuJoCo; our calibrated map does not."""
    k = floor.FLOOR_STIFFNESS
    e = 0.1
    zeta = -np.log(e) / np.sqrt(np.pi**2 + np.log(e) ** 2)
    b_closed = 2 * zeta * np.sqrt(k)
    e_closed = floorcheck.measure_restitution_c(solref=(-k, -b_closed))
    assert abs(e_closed - e) > 2 * RESTITUTION_TOL


@pytest.mark.parametrize("mu", (0.1, 0.5))
def test_slide_c(mu):
    v_stick, _, _ = floorcheck.slide_c(mu, 0.8)
    assert abs(v_stick) < STICK_SPEED_TOL
    _, acc, want = floorcheck.slide_c(mu, 1.2)
    assert acc == pytest.approx(want, rel=SLIDE_ACC_RTOL)


def test_slide_mjx():
    mus = np.array([0.1, 0.5, 0.1, 0.5])
    ratios = np.array([0.8, 0.8, 1.2, 1.2])
    v, acc, want = floorcheck.slide_mjx(mus, ratios)
    assert np.all(np.abs(v[:2]) < STICK_SPEED_TOL)
    np.testing.assert_allclose(acc[2:], want[2:], rtol=SLIDE_ACC_RTOL)


@pytest.mark.x64
def test_damping_map_monotone_and_differentiable():
    lo, hi = floor.restitution_range()
    e = jnp.linspace(lo, hi, 400)
    b = floor.damping(e)
    assert np.all(np.diff(np.asarray(b)) < 0)
    db = jax.vmap(jax.grad(lambda x: floor.damping(x)))(e)
    assert np.all(np.isfinite(np.asarray(db))) and np.all(np.asarray(db) < 0)
    # C¹: the derivative has no jumps at the table's nodes
    nodes = floor.calibration()["_nodes"][1:-1]
    g = jax.grad(lambda x: floor.damping(x))
    for x in nodes:
        left, right = float(g(jnp.float64(x - 1e-9))), float(g(jnp.float64(x + 1e-9)))
        assert left == pytest.approx(right, rel=1e-5)
    # numpy (C MuJoCo) and jax paths agree
    np.testing.assert_allclose(floor.damping(np.asarray(e)), np.asarray(b), rtol=1e-6)


# That jax.jacfwd sees friction and restitution through the MJX model (both columns of the
# Jacobian non-zero) is tests/test_uncertainty.py::test_fosm_values_equal_the_evaluator_and_
# jacobians_are_nonzero, on the float64 program that FOSM's tests compile anyway; the
# central-difference check over the full 4.8 s is test_jacfwd_equals_central_differences_...


def test_friction_is_the_floor_contact_friction():
    """Feet with a larger geom friction do not change the contact's friction."""
    import mujoco

    m = mg.load_model(friction=0.23)
    m.geom_friction[m.geom("r_sole").id, 0] = 1.5
    d = mujoco.MjData(m)
    for _ in range(50):
        mujoco.mj_step(m, d)
    assert d.ncon > 0
    np.testing.assert_allclose(d.contact.friction[: d.ncon, :2], 0.23)
