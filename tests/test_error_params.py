"""The error model's factors as engine parameters (``ErrorModel.parameters``): the model-side
ones (``params.servo_stiffness`` / ``servo_torque`` / ``torso_mass_factor``) move the model
field they name, for their own servo only, by the same amount in MJX and in C MuJoCo; the
control-side ones (``params.servo_offset``, ``params.LATENCY``) move the servo targets both
engines feed the physics by the same amount.  No full rollout: the outcome-level agreement
of such setters is
tests/test_engine_c.py's ``test_servo_and_torso_parameters_agree_in_mjx_and_c``."""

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
    names = [p.name for p in hobby.parameters()]
    assert names == list(hobby.columns) and len(names) == 2 + 10 + 10 + 10 + 1 + 1
    assert names[2:4] == ["offset[r_hip_roll]", "offset[r_hip_pitch]"]
    assert "torso_mass" in names and names[-1] == "latency"
    sides = {p.name: p.control is not None for p in hobby.parameters()}
    assert [c for c, s in zip(hobby.columns, hobby.sides, strict=True) if s == "control"] == [
        n for n, is_control in sides.items() if is_control
    ]
    with pytest.raises(ValueError, match="unknown servo 'r_elbow'"):
        P.servo_stiffness("r_elbow")
    with pytest.raises(ValueError, match="latency must be in 0..1000 ms, got -1"):
        P.LATENCY.check(np.array([2.0, -1.0]))


def _c_targets(ev, design, envs):
    """The servo targets [rad] (len(envs), nstep, nu) the C engine feeds ``mujoco.rollout``."""
    nstep = ev.n_output_steps * ev.info.n_substeps + 1
    out = np.empty((len(envs), nstep, ev.model.nu))
    ev._controls(design[None], np.zeros(len(envs), int), np.asarray(envs, float), out)
    return out


CONTROL_PARAMS = (P.FRICTION, P.servo_offset("r_knee"), P.servo_offset("l_hip_roll"), P.LATENCY)
CONTROL_ENVS = [[0.1, 0.0, 0.0, 0.0], [0.1, 1.0, 0.0, 0.0], [0.1, 0.0, -2.5, 0.0],
                [0.1, 0.0, 0.0, 10.0], [0.1, 1.0, -2.5, 7.3]]  # fmt: skip


@pytest.mark.x64
def test_offsets_and_latency_move_the_targets_as_stated_in_both_engines():
    """A 1° offset on one servo shifts that servo's every target by 1° (0.01745 rad) and
    no other; 10 ms of latency plays the schedule 10 physics steps late, the start pose
    held until then; the MJX rollout's targets (``rollout.targets``, what it steps) and
    the C engine's (``CEvaluator._controls``) are the same numbers."""
    design = np.asarray(mg.PRESETS["mjx-ro0"])
    evc = mg.make_evaluator(engine="c", params=CONTROL_PARAMS, n_output_steps=60, nthread=1)
    try:
        c = _c_targets(evc, design, CONTROL_ENVS)  # (5, 1201, 10)
    finally:
        evc.close()
    base = c[0]
    np.testing.assert_array_equal(base, mg.gait.joint_targets(design, 0.001, 1.201))
    knee, hip = SERVOS.index("r_knee"), SERVOS.index("l_hip_roll")
    shift = c[1] - base
    np.testing.assert_allclose(shift[:, knee], np.deg2rad(1.0), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.delete(shift, knee, axis=1), 0.0)
    np.testing.assert_allclose((c[2] - base)[:, hip], np.deg2rad(-2.5), rtol=0, atol=1e-15)
    late = c[3]
    np.testing.assert_array_equal(late[:10], np.broadcast_to(base[0], (10, 10)))
    np.testing.assert_allclose(late[10:], base[:-10], rtol=0, atol=1e-14)
    assert np.abs(late - base).max() > 1e-3  # the schedule moves within 10 ms
    m = mg.load_model()
    info = robot_info(m)
    from mjx_gait.rollout import make_rollout

    targets = make_rollout(m, info, jnp.float64, n_output_steps=60, params=CONTROL_PARAMS).targets
    mjx = jax.jit(jax.vmap(targets, (None, 0)))(jnp.asarray(design), jnp.asarray(CONTROL_ENVS))
    np.testing.assert_allclose(np.asarray(mjx), c[:, :-1], rtol=0, atol=1e-14)


def test_the_c_engine_runs_a_sample_of_the_whole_error_model():
    """Rows of ``sample`` are the env rows of an evaluator built from ``parameters``: in
    C over 0.4 s, the nominal row gives the nominal floor's outputs exactly, a weakened
    right knee (stiffness and torque x 0.5) lowers the hip, and a knee bent 3° by its
    centring offset lowers it too."""
    hobby = em.load("hobby")
    ev = mg.make_evaluator(engine="c", params=hobby.parameters(), n_output_steps=20)
    ref = mg.make_evaluator(engine="c", n_output_steps=20)
    try:
        design = mg.PRESETS["mjx-sa0"][None]
        weak = hobby.nominal.copy()
        for name in ("stiffness[r_knee]", "torque[r_knee]"):
            weak[hobby.columns.index(name)] = 0.5
        bent = hobby.nominal.copy()
        bent[hobby.columns.index("offset[r_knee]")] = 3.0  # deg
        out = ev(design, np.stack([hobby.nominal, weak, bent])[None])
        base = ref(design, [0.1, 0.1])
        assert out.y_d.shape == (1, 3)
        assert out.y_d[0, 0] == base.y_d[0] and out.r_d[0, 0] == base.r_d[0]
        # the weak knee sags: the hip ends lower (by about 0.1 mm after 0.4 s)
        assert out.z_h[0, 1] < out.z_h[0, 0] - 0.05
        assert out.z_h[0, 2] < out.z_h[0, 0] - 0.05
        X = hobby.sample(8, seed=0)
        assert np.all(ev(design, X[None]).n_s == 20)  # hobby errors: it stands 0.4 s
    finally:
        ev.close()
        ref.close()
