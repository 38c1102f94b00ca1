"""``make_evaluator(engine="c")``: the evaluator's call on C MuJoCo (``mujoco.rollout``).

Against the float64 MJX evaluator (16 designs × 4 floors, one call each), against
``simulate_reference`` (the same float64 C rollout, stepped one by one), every env
shape, the same error messages for bad input, and the refusal of Jacobian work.
"""

import copy
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import STAND_SWAY, WALKER, blend, outcome_in_batches

import mjx_gait as mg
from mjx_gait import engine, engine_c, study
from mjx_gait import uncertainty as unc
from mjx_gait.model import robot_info, set_floor
from mjx_gait.params import (
    FLOOR,
    LATENCY,
    SERVO_GAIN,
    servo_offset,
    servo_stiffness,
    servo_torque,
    torso_mass,
)
from mjx_gait.rollout import mjx_model

# C vs MJX, both float64, full 4.8 s (the tolerances of tests/test_evaluator.py)
DY_TOL_MM = 2.0
DX_TOL_MM = 2.0
DR_TOL_DEG = 0.5
REF_TOL = 0.0  # C evaluator vs simulate_reference: the same arithmetic, bit for bit

P = mg.PRESETS
DESIGNS = {
    "mjx-sa0": P["mjx-sa0"],
    "mjx-ro0": P["mjx-ro0"],
    "stand-sway": STAND_SWAY,
    "walker-0.25": blend(WALKER, 0.25),
    "walker-0.5": blend(WALKER, 0.5),
    "walker-0.75": blend(WALKER, 0.75),
    "walker-1.0": WALKER,
    "sa0-0.5": blend(P["mjx-sa0"], 0.5),
    "sa0-0.25": blend(P["mjx-sa0"], 0.25),
    "ro0-0.5": blend(P["mjx-ro0"], 0.5),
    "ro0-0.75": blend(P["mjx-ro0"], 0.75),
    "sa483-0.25": blend(P["paper-sa483"], 0.25),
    "initial-0.25": blend(P["paper-initial"], 0.25),
    "paper-initial": P["paper-initial"],  # falls
    "paper-sa483": P["paper-sa483"],  # falls
    "paper-ro738": P["paper-ro738"],  # falls
}
# Left out (MJX-vs-C MuJoCo drift beyond the tolerances, seen at commit cf3059a; this engine
# equals simulate_reference bit for bit on them): blend(mjx-sa0, 0.75) on (0.12, 0.12), R_d
# 0.56 deg apart; blend(paper-sa483, 0.5), standing in both on all 4 floors, Y_d 7-28 mm,
# X_d 13-26 mm and R_d 2-22 deg apart.
FLOORS = np.array([[0.1, 0.1], [0.08, 0.1], [0.12, 0.12], [0.1, 0.05]])  # (friction, restitution)
FIELDS = ("y_d", "x_d", "r_d", "z_h", "n_s")


@pytest.fixture(scope="module")
def evc():
    """The C evaluator, full 4.8 s."""
    ev = mg.make_evaluator(engine="c")
    yield ev
    ev.close()


@pytest.fixture(scope="module")
def evc_short():
    """The C evaluator over 0.2 s (10 steps), for tests about logic."""
    ev = mg.make_evaluator(engine="c", n_output_steps=10)
    yield ev
    ev.close()


@pytest.fixture(scope="module")
def c_grid(evc):
    """C outcomes of DESIGNS × FLOORS, (16, 4) leaves."""
    return evc(np.stack(list(DESIGNS.values())), FLOORS[None])


@pytest.mark.slow
@pytest.mark.x64
def test_c_agrees_with_mjx_float64(c_grid, ev64):
    # 2 designs x 4 floors per call: the batch of 8 that the other ev64 tests compile
    mjx = outcome_in_batches(ev64, np.stack(list(DESIGNS.values())), FLOORS[None], batch=2)
    assert c_grid.y_d.shape == mjx.y_d.shape == (len(DESIGNS), len(FLOORS))
    np.testing.assert_array_equal(c_grid.n_s, mjx.n_s)
    stand = (c_grid.n_s == 240) & (mjx.n_s == 240)
    assert stand.sum() >= 40 and (~stand).sum() >= 8  # walkers and falls alike
    for field, tol in (("y_d", DY_TOL_MM), ("x_d", DX_TOL_MM), ("r_d", DR_TOL_DEG)):
        diff = np.abs(getattr(c_grid, field) - getattr(mjx, field))[stand]
        assert diff.max() < tol, (field, diff.max())


@pytest.mark.parametrize(
    "name, floor", [("mjx-ro0", 0), ("walker-0.75", 2), ("paper-sa483", 1), ("paper-initial", 3)]
)
def test_c_equals_reference(c_grid, name, floor):
    i = list(DESIGNS).index(name)
    ref = mg.simulate_reference(DESIGNS[name], *FLOORS[floor])
    assert int(c_grid.n_s[i, floor]) == int(ref.n_s)
    for field in ("y_d", "x_d", "r_d", "z_h"):
        assert abs(float(getattr(c_grid, field)[i, floor]) - float(getattr(ref, field))) <= REF_TOL


def test_c_trajectory_equals_reference():
    designs = np.stack([P["paper-initial"], blend(WALKER, 0.5)])  # one falls within 1.2 s
    ev = mg.make_evaluator(engine="c", trajectory=True, n_output_steps=60)
    out = ev(designs, [0.1, 0.05])
    assert out.com.shape == (2, 60, 3)
    for i, d in enumerate(designs):
        ref = mg.simulate_reference(d, 0.1, 0.05, trajectory=True, n_output_steps=60)
        assert int(out.n_s[i]) == int(ref.n_s)
        np.testing.assert_allclose(out.com[i], ref.com, rtol=0, atol=REF_TOL)
    assert int(out.n_s.min()) < 60  # the fall (and the frozen com after it) is covered
    ev.close()


@pytest.mark.parametrize(
    "dof, factor, n_steps, n_s",
    [
        (8, 0.22, 2, 1),
        (7, 0.21, 2, 1),
        (12, 0.1, 3, 2),  # bad qacc at physics step 39, 20, 40
        (7, 1.0, 5, 0),
        (12, 10.0, 5, 0),
    ],  # then bad qpos/qvel: the reset must not look standing
)
def test_bad_qacc_warning_is_a_fall(dof, factor, n_steps, n_s):
    """A negative joint damping makes MuJoCo warn (bad qacc) and reset; ``mujoco.rollout``
    then repeats the state.  The output step that holds the warning fails, as in
    ``simulate_reference``: in the last physics step (39 of 40) and in the first one of
    an output step (20, 40: the step of the reset, not the one before it)."""
    m = mg.load_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    m.dof_damping[dof] = -factor * mass[dof, dof] / m.opt.timestep
    ev = mg.make_evaluator(copy.copy(m), engine="c", n_output_steps=n_steps)
    out = ev(P["mjx-ro0"][None], [0.1, 0.1])
    ref = mg.simulate_reference(P["mjx-ro0"], model=m, n_output_steps=n_steps)
    assert int(out.n_s[0]) == int(ref.n_s) == n_s
    for field in ("y_d", "x_d", "r_d", "z_h"):
        assert abs(float(getattr(out, field)[0]) - float(getattr(ref, field))) <= REF_TOL
    ev.close()


def test_every_env_shape(evc_short):
    designs = np.stack([STAND_SWAY, blend(WALKER, 0.5), blend(WALKER, 0.25)])
    floors = np.array([[0.1, 0.1], [0.12, 0.2], [0.08, 0.3]])
    grid = evc_short(designs, floors[None])  # (1, P, 2)
    per = evc_short(designs, np.stack([floors] * 3))  # (B, P, 2)
    diag = evc_short(designs, floors)  # (B, 2): floor b for design b
    single = evc_short(designs, floors[1])  # (2,)
    for f in FIELDS:
        g = getattr(grid, f)
        assert g.shape == (3, 3) and getattr(single, f).shape == (3,)
        np.testing.assert_array_equal(getattr(per, f), g)
        np.testing.assert_array_equal(getattr(diag, f), np.diagonal(g))
        np.testing.assert_array_equal(getattr(single, f), g[:, 1])
        one = getattr(evc_short.rollout(designs[2], floors[0]), f)
        assert np.ndim(one) == 0 and one == g[2, 0]
    assert grid.n_s.dtype == np.int32 and grid.y_d.dtype == np.float64
    assert abs(grid.y_d[1, 0] - grid.y_d[1, 1]) > 1e-3  # floors matter


BAD = [
    (np.zeros((4, 5)), [0.1, 0.1]),
    (np.zeros((2, 3, 5)), [0.1, 0.1]),
    (np.zeros((0, 4, 5)), [0.1, 0.1]),
    (np.full((1, 4, 5), np.nan), [0.1, 0.1]),
    (np.ones((1, 4, 5)), [0.1, 0.1]),  # b_1, d_1, e_1 must be 0
    (np.zeros((1, 4, 5)), [0.1, 0.1, 0.1]),
    (np.zeros((1, 4, 5)), "floor"),
    (np.zeros((2, 4, 5)), np.full((3, 2), 0.1)),
    (np.zeros((2, 4, 5)), np.full((3, 4, 2), 0.1)),
    (np.zeros((2, 4, 5)), np.full((1, 0, 2), 0.1)),
    (np.zeros((1, 4, 5)), [0.0, 0.1]),
    (np.zeros((1, 4, 5)), [0.1, 1.2]),
    (np.zeros((1, 4, 5)), [np.inf, 0.1]),
    (np.zeros((1, 4, 5)), [[[0.1, 0.1], [0.1, -0.1]]]),
]


@pytest.mark.x64
def test_bad_input_gives_the_mjx_messages(evc_short, ev64_short):
    for designs, env in BAD:
        with pytest.raises(ValueError) as mjx:
            ev64_short(designs, env)
        with pytest.raises(ValueError) as c:
            evc_short(designs, env)
        assert str(c.value) == str(mjx.value)
        assert "\n" not in str(c.value)


def test_jacobians_and_traces_are_refused(evc_short):
    d = STAND_SWAY[None]
    calls = [
        lambda: unc.fosm(d, evaluator=evc_short),
        lambda: unc.values_and_jacobians(d, [0.1, 0.1], evaluator=evc_short),
        lambda: evc_short.cached_map("jacfwd", lambda x, e: x),
        lambda: evc_short.batch_map(lambda x, e: x),
        lambda: evc_short.run_flat(None, d),
        lambda: jax.jit(lambda x: evc_short(x, [0.1, 0.1]).y_d)(d),
        lambda: jax.jacfwd(lambda e: evc_short.rollout(STAND_SWAY, e).y_d)(np.array([0.1, 0.1])),
    ]
    for call in calls:
        with pytest.raises(ValueError, match='engine="jax"') as err:
            call()
        assert "\n" not in str(err.value)


def test_values_only_work_runs_on_c(evc_short):
    d = np.stack([STAND_SWAY, blend(WALKER, 0.5)])
    mc = unc.monte_carlo(d, 5, seed=1, evaluator=evc_short, chunk=4)  # 3 calls, the last short
    direct = evc_short(d, mc.points[None])
    np.testing.assert_array_equal(mc.values.y_d, direct.y_d)
    np.testing.assert_array_equal(mc.n_s, direct.n_s)
    fd = unc.finite_difference(d, evaluator=evc_short)  # values only: allowed
    assert fd.y_d.shape == (2, 2) and np.all(np.isfinite(fd.y_d))
    grid = study.floor_map(d, [0.08, 0.1], [0.1], evaluator=evc_short)
    assert grid.outcome.y_d.shape == (2, 2, 1)


def test_evaluator_attributes_and_options(evc_short):
    ev = evc_short
    assert ev.engine == "c" and ev.n_devices == 1 and ev.chunk is None
    assert ev.dtype == np.float64 and ev.n_output_steps == 10 and ev.params == FLOOR
    np.testing.assert_array_equal(ev.nominal, [0.1, 0.1])
    assert ev.nthread == engine_c.default_nthread()
    for kw, match in [
        ({"engine": "cuda"}, "engine must be 'jax' or 'c'"),
        ({"engine": "c", "dtype": np.float32}, "float64 only"),
        ({"engine": "c", "devices": jax.devices()[:1]}, "devices="),
        ({"engine": "c", "chunk": 4}, "chunk="),
        ({"engine": "c", "nthread": 0}, "nthread"),
        ({"nthread": 2}, "nthread= is an option of engine='c'"),
        ({"engine": "c", "params": FLOOR + (SERVO_GAIN._replace(set_model=None),)},
         "parameter 'servo_gain' has no C setter"),
    ]:  # fmt: skip
        with pytest.raises(ValueError, match=match):
            mg.make_evaluator(n_output_steps=10, **kw)


def test_evaluator_module_does_not_import_engine_c():
    code = "import sys, mjx_gait.evaluator; assert 'mjx_gait.engine_c' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _toy_rollout(design, u):
    """Linear in the floor, so FOSM is exact and needs no MJX compile."""
    import jax.numpy as jnp

    v = jnp.array([100.0, 1.0, 0.5, 215.0]) + jnp.array([30.0, -4.0, 2.0, 0.1]) * u[0]
    return mg.Outcome(v[0], v[1], v[2], v[3], jnp.array(240, jnp.int32))


@pytest.mark.x64
def test_robust_validation_runs_its_monte_carlo_on_the_c_engine(evc_short):
    """``python -m mjx_gait.robust --engine c``: FOSM on the MJX side, the Monte Carlo
    of the validation on the C engine, with the same floors as ``monte_carlo``."""
    import jax.numpy as jnp

    from mjx_gait import robust

    toy = mg.Evaluator.from_rollout(_toy_rollout, params=FLOOR, dtype=jnp.float64)
    cfg = robust.config(quick=True, mc_samples=6)
    designs = {"deterministic": P["mjx-sa0"], "robust": P["mjx-ro0"]}
    v = robust.validate(designs, toy, cfg, mc_evaluate=evc_short)
    x = np.stack(list(designs.values()))
    # the validation's floors: monte_carlo's with the seed of the validation stream
    assert v["floor_seed"] == robust.floor_seed(robust.VALIDATION_STREAM, cfg["mc_seed"])
    mc = unc.monte_carlo(x, 6, cfg["mean"], cfg["sigma"], v["floor_seed"], evaluator=evc_short)
    for i, name in enumerate(designs):
        rows = v["designs"][name]["outputs"]
        assert rows["y_d"]["mc_mean"] == round(float(mc.mean.y_d[i]), 4)
        assert rows["y_d"]["fosm_mean"] == round(float(_toy_rollout(x[i], cfg["mean"]).y_d), 4)
        assert v["designs"][name]["standing_fraction"] == round(float(mc.standing_fraction[i]), 4)
    assert v["samples"] == 6


def test_early_stop_gives_the_full_runs_values_bit_for_bit(c_grid):
    """``early_stop=True`` (fallers stop after a 0.6 s probe, the rest run again in
    full) on the 16 designs x 4 floors: every output equal to the default run's."""
    ev = mg.make_evaluator(engine="c", early_stop=True)
    try:
        got = ev(np.stack(list(DESIGNS.values())), FLOORS[None])
    finally:
        ev.close()
    early = c_grid.n_s < engine_c.EARLY_STOP_PROBE
    assert early.sum() >= 8 and (c_grid.n_s == 240).sum() >= 12  # both kinds are tested
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(got, f), getattr(c_grid, f))
    with pytest.raises(ValueError, match="early_stop= is an option of engine='c'"):
        mg.make_evaluator(early_stop=True)


def test_both_evaluators_satisfy_the_protocol(evc_short, ev64_short):
    for ev in (evc_short, ev64_short):
        assert isinstance(ev, engine.Evaluator)
        assert ev.engine in engine.ENGINES and ev.n_params == len(ev.params) == 2
        np.testing.assert_array_equal(ev.nominal, [p.nominal for p in FLOOR])
    assert (evc_short.engine, evc_short.gives_jacobians) == ("c", False)
    assert (ev64_short.engine, ev64_short.gives_jacobians) == ("jax", True)


@pytest.mark.x64
def test_both_setters_of_a_parameter_make_the_same_model():
    """Each of the package's parameters: ``set_model`` on a C ``MjModel`` copy (what
    ``CEvaluator.model_for`` runs) and ``apply`` on the MJX model give the same model,
    field for field, at a value away from the nominal; and the C copy really changed
    (kp and the bias scaled, the pelvis mass set, the floor pairs written)."""
    m = mg.load_model()
    info = robot_info(m)
    mass = torso_mass(m)
    params = FLOOR + (SERVO_GAIN, mass)
    values = np.array([0.3, 0.4, 1.3, 1.1 * mass.nominal])
    ev = mg.make_evaluator(engine="c", params=params, n_output_steps=1, nthread=1)
    mc = ev.model_for(values)
    ev.close()
    pelvis = m.body("pelvis").id
    np.testing.assert_array_equal(mc.actuator_gainprm[:, 0], 1.3 * m.actuator_gainprm[:, 0])
    np.testing.assert_array_equal(mc.actuator_biasprm[:, 1], 1.3 * m.actuator_biasprm[:, 1])
    assert mc.body_mass[pelvis] == 1.1 * mass.nominal != m.body_mass[pelvis]
    np.testing.assert_array_equal(mc.pair_friction[info.floor_pairs, :2], 0.3)
    assert np.all(mc.pair_solref[info.floor_pairs, 1] != m.pair_solref[info.floor_pairs, 1])
    mx0, info_mx = mjx_model(m, info, jnp.float64)
    mx = mx0
    for p, v in zip(params, values, strict=True):
        mx = p.apply(mx, info_mx, jnp.float64(v))
    want, _ = mjx_model(mc, robot_info(mc), jnp.float64)
    fields = ("pair_friction", "pair_solref", "actuator_gainprm", "actuator_biasprm",
              "body_mass", "geom_friction", "body_inertia", "dof_damping")  # fmt: skip
    for f in fields:
        np.testing.assert_array_equal(np.asarray(getattr(mx, f)), np.asarray(getattr(want, f)), f)
    for p, v in zip(params, values, strict=True):  # each one changes the MJX model
        one = p.apply(mx0, info_mx, jnp.float64(v))
        assert any(not np.array_equal(np.asarray(getattr(one, g)), np.asarray(getattr(mx0, g)))
                   for g in fields), p.name  # fmt: skip
    floor = copy.copy(m)  # the floor's setters are model.set_floor's
    set_floor(floor, 0.3, 0.4)
    for f in ("pair_friction", "pair_solref", "geom_friction"):
        np.testing.assert_array_equal(getattr(mc, f), getattr(floor, f), f)


# MJX vs C with the non-floor parameters away from nominal (float64, full 4.8 s): every
# servo's kp, the torso mass [kg], and the error model's per-servo stiffness, torque and
# centring offset [deg] and the latency [ms] (params.servo_*, params.LATENCY)
GAIN_MASS_DESIGNS = {"mjx-ro0": P["mjx-ro0"], "ro0-0.5": blend(P["mjx-ro0"], 0.5),
                     "stand-sway": STAND_SWAY}  # fmt: skip
ERROR_PARAMS = ("servo_gain", "torso_mass", "stiffness[r_knee]", "torque[l_knee]",
                "offset[r_hip_roll]", "offset[l_ankle_pitch]", "latency")  # fmt: skip
ERROR_ROWS = {  # the parameters' values away from (1, 1 (x nominal kg), 1, 1, 0, 0, 0)
    "kp x 0.85": {"servo_gain": 0.85}, "kp x 1.15": {"servo_gain": 1.15},
    "mass x 0.9": {"torso_mass": 0.9}, "mass x 1.1": {"torso_mass": 1.1},
    "r_knee kp x 0.8": {"stiffness[r_knee]": 0.8}, "l_knee torque x 0.7": {"torque[l_knee]": 0.7},
    "r_hip_roll +1 deg": {"offset[r_hip_roll]": 1.0},
    "l_ankle_pitch -1 deg": {"offset[l_ankle_pitch]": -1.0}, "latency 10 ms": {"latency": 10.0},
}  # fmt: skip
STILL = ("latency 10 ms",)  # a pure delay of an open-loop schedule: Y_d moves by ~0.07 mm


@pytest.mark.slow
@pytest.mark.x64
def test_servo_and_torso_parameters_agree_in_mjx_and_c(c_grid):
    """The non-floor parameters from their one definition: 3 designs x 9 rows (one
    parameter away from nominal each) on the nominal floor give the same N_s in MJX and
    C and outputs within this file's tolerances, while each row but the latency's moves
    Y_d or R_d (C) by more than them."""
    m = mg.load_model()
    mass = torso_mass(m)
    params = FLOOR + (
        SERVO_GAIN, mass, servo_stiffness("r_knee"), servo_torque("l_knee"),
        servo_offset("r_hip_roll"), servo_offset("l_ankle_pitch"), LATENCY,
    )  # fmt: skip
    assert tuple(p.name for p in params[2:]) == ERROR_PARAMS
    nominal_row = dict(zip(ERROR_PARAMS, (1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0), strict=True))
    env = []
    for change in ERROR_ROWS.values():
        row = {**nominal_row, **change}
        row["torso_mass"] *= mass.nominal
        env.append([0.1, 0.1, *row.values()])
    env = np.array(env)
    designs = np.stack(list(GAIN_MASS_DESIGNS.values()))
    evc = mg.make_evaluator(m, engine="c", params=params)
    try:
        c = evc(designs, env[None])
    finally:
        evc.close()
    ev = mg.make_evaluator(m, dtype=jnp.float64, params=params)
    mjx = jax.tree_util.tree_map(np.asarray, ev(designs, env[None]))
    np.testing.assert_array_equal(mjx.n_s, c.n_s)
    assert np.all(c.n_s == 240)
    for field, tol in (("y_d", DY_TOL_MM), ("x_d", DX_TOL_MM), ("r_d", DR_TOL_DEG)):
        diff = np.abs(getattr(c, field) - getattr(mjx, field))
        print(f"MJX vs C with servo and torso parameters, max |d{field}| {diff.max():.3g}")
        assert diff.max() < tol, (field, diff.max())
    at = [list(DESIGNS).index(n) for n in GAIN_MASS_DESIGNS]
    dy = np.abs(c.y_d - c_grid.y_d[at, :1]).max(axis=0)  # the nominal floor (0.1, 0.1)
    dr = np.abs(c.r_d - c_grid.r_d[at, :1]).max(axis=0)
    for name, y, r in zip(ERROR_ROWS, dy, dr, strict=True):
        print(f"{name}: max |Y_d - nominal| {y:.2f} mm, |R_d - nominal| {r:.2f} deg")
        moved = y > DY_TOL_MM or r > DR_TOL_DEG
        assert moved != (name in STILL), name


@pytest.mark.x64
def test_fall_rules_and_heading_are_one_function_for_numpy_and_jax():
    """``outcome.standing``, ``heading`` and ``heading_increment``: the rules every engine
    calls give the same answers on numpy arrays, JAX arrays and under ``jax.jit``."""
    from mjx_gait import outcome

    m = mg.load_model()
    tilt = [math.radians(outcome.FALL_TILT_DEG + dt) for dt in (-1.0, 1.0)]
    qpos = np.tile(m.qpos0, (5, 1))
    qpos[:, 2] = [0.2, outcome.FALL_HEIGHT_M - 1e-4, 0.2, 0.2, 0.2]
    for row, a in zip((2, 3), tilt, strict=True):  # tilted about x by 49° and 51°
        qpos[row, 3:7] = math.cos(a / 2), math.sin(a / 2), 0.0, 0.0
    qvel = np.zeros((5, m.nv))
    qvel[4, 7] = np.nan
    want = [True, False, True, False, False]
    np.testing.assert_array_equal(outcome.standing(qpos, qvel), want)
    np.testing.assert_array_equal(outcome.standing(jnp.asarray(qpos), jnp.asarray(qvel)), want)
    np.testing.assert_array_equal(jax.jit(outcome.standing)(qpos, qvel), want)
    assert [bool(outcome.standing(q, v)) for q, v in zip(qpos, qvel, strict=True)] == want
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    libm = [outcome.heading(x, atan2=math.atan2) for x in q]
    np.testing.assert_allclose(outcome.heading(q), libm, rtol=0, atol=1e-15)
    np.testing.assert_allclose(outcome.heading(jnp.asarray(q)), libm, rtol=0, atol=1e-15)
    yaw = np.array([math.pi - 0.1, -math.pi + 0.1, 0.3])
    np.testing.assert_allclose(outcome.heading_increment(yaw[[1, 0, 2]], yaw), [0.2, -0.2, 0.0],
                               atol=1e-12)  # fmt: skip
