"""The error model's model-side factors as engine parameters (``ErrorModel.parameters``,
``params.servo_stiffness`` / ``servo_torque`` / ``torso_mass_factor``): each moves the model
field it names, for its own servo only, by the same amount in MJX and in C MuJoCo.  Model
fields only (no rollout, no compile): the outcome-level agreement of such setters is
tests/test_engine_c.py's ``test_servo_gain_and_torso_mass_agree_in_mjx_and_c``."""

import copy

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import errormodel as em
from mjx_gait import params as P
from mjx_gait.gait import SERVOS
from mjx_gait.model import PELVIS_BODY, robot_info
from mjx_gait.rollout import put_model

FIELDS = ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "body_mass",
          "body_inertia", "pair_friction", "pair_solref", "geom_friction")  # fmt: skip


@pytest.fixture(scope="module")
def base():
    m = mg.load_model()
    with jax.enable_x64(True):  # a float64 MJX model (the tests themselves run under x64)
        return m, put_model(m, jnp.float64), robot_info(m)


def _both(base, param, value):
    """(MJX model with ``param.apply``, C model with ``param.set_model``) as numpy fields."""
    m, mx, info = base
    mx_new = param.apply(mx, info, jnp.asarray(value, jnp.float64))
    mc = copy.copy(m)
    param.set_model(mc, float(value))
    return ({f: np.asarray(getattr(mx_new, f)) for f in FIELDS},
            {f: np.asarray(getattr(mc, f)) for f in FIELDS})  # fmt: skip


@pytest.mark.x64
@pytest.mark.parametrize("servo", [0, 2, 7])
def test_a_stiffness_factor_scales_that_servos_kp_in_mjx_and_c_alike(base, servo):
    m = base[0]
    got_mjx, got_c = _both(base, P.servo_stiffness(SERVOS[servo]), 1.1)
    for f in FIELDS:
        np.testing.assert_allclose(got_mjx[f], got_c[f], rtol=1e-15, atol=0, err_msg=f)
    kp = got_c["actuator_gainprm"][:, 0]
    want = m.actuator_gainprm[:, 0].copy()
    want[servo] *= 1.1
    np.testing.assert_allclose(kp, want, rtol=1e-15)
    assert kp[servo] == pytest.approx(18.7 * 1.1)  # the bundled kp, xml/biped.xml
    np.testing.assert_allclose(got_c["actuator_biasprm"][:, 1], -want, rtol=1e-15)
    np.testing.assert_array_equal(got_c["actuator_forcerange"], m.actuator_forcerange)


@pytest.mark.x64
def test_a_torque_factor_scales_that_servos_torque_limit_only(base):
    m = base[0]
    got_mjx, got_c = _both(base, P.servo_torque("l_knee"), 0.9)
    for f in FIELDS:
        np.testing.assert_allclose(got_mjx[f], got_c[f], rtol=1e-15, atol=0, err_msg=f)
    i = SERVOS.index("l_knee")
    want = m.actuator_forcerange.copy()
    want[i] *= 0.9
    np.testing.assert_allclose(got_c["actuator_forcerange"], want, rtol=1e-15)
    assert got_c["actuator_forcerange"][i, 1] == pytest.approx(0.98 * 0.9)  # N m
    np.testing.assert_array_equal(got_c["actuator_gainprm"], m.actuator_gainprm)


@pytest.mark.x64
def test_the_torso_mass_factor_scales_its_mass_and_inertia_together(base):
    m = base[0]
    got_mjx, got_c = _both(base, P.torso_mass_factor(m), 1.05)
    for f in FIELDS:
        np.testing.assert_allclose(got_mjx[f], got_c[f], rtol=1e-15, atol=0, err_msg=f)
    body = m.body(PELVIS_BODY).id
    assert got_c["body_mass"][body] == pytest.approx(1.05 * m.body_mass[body], rel=1e-15)
    np.testing.assert_allclose(got_c["body_inertia"][body], 1.05 * m.body_inertia[body])
    others = np.arange(m.nbody) != body
    np.testing.assert_array_equal(got_c["body_mass"][others], m.body_mass[others])


def test_the_error_model_gives_one_parameter_per_column_in_order():
    paper = em.load("paper").parameters()
    assert paper == (P.FRICTION, P.RESTITUTION)
    hobby = em.load("hobby")
    model_side = hobby.only("friction", "restitution", "stiffness", "torque", "torso_mass")
    no_control = em.ErrorModel(tuple(f for f in hobby.factors if f.side == "model"), "m")
    names = [p.name for p in no_control.parameters()]
    assert names == list(no_control.columns)
    assert names[2:4] == ["stiffness[r_hip_roll]", "stiffness[r_hip_pitch]"]
    assert names[-1] == "torso_mass" and len(names) == 2 + 10 + 10 + 1
    with pytest.raises(ValueError, match=r"\['offset', 'latency'\] act on the servo targets"):
        model_side.parameters()  # only() keeps the control-side columns (at nominal)
    with pytest.raises(ValueError, match="unknown servo 'r_elbow'"):
        P.servo_stiffness("r_elbow")


def test_the_c_engine_runs_a_sample_of_the_model_side_factors():
    """Rows of ``sample`` are the env rows of an evaluator built from ``parameters``: in
    C over 0.4 s, the nominal row gives the nominal floor's outputs exactly, and a
    weakened right knee (stiffness and torque x 0.5) lowers the hip."""
    hobby = em.load("hobby")
    mod = em.ErrorModel(tuple(f for f in hobby.factors if f.side == "model"), "model side")
    ev = mg.make_evaluator(engine="c", params=mod.parameters(), n_output_steps=20)
    ref = mg.make_evaluator(engine="c", n_output_steps=20)
    try:
        design = mg.PRESETS["mjx-sa0"][None]
        weak = mod.nominal.copy()
        for name in ("stiffness[r_knee]", "torque[r_knee]"):
            weak[mod.columns.index(name)] = 0.5
        out = ev(design, np.stack([mod.nominal, weak])[None])
        base = ref(design, [0.1, 0.1])
        assert out.y_d.shape == (1, 2)
        assert out.y_d[0, 0] == base.y_d[0] and out.r_d[0, 0] == base.r_d[0]
        # the weak knee sags: the hip ends lower (by about 0.1 mm after 0.4 s)
        assert out.z_h[0, 1] < out.z_h[0, 0] - 0.05
    finally:
        ev.close()
        ref.close()
