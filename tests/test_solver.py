"""The vectorized constraint solver (``mjx_gait._solver``) against MJX's own.

Both run the same algorithm; only the order of floating-point sums differs, and the
vectorized one also stops at round-off (its own float32 test below; in float64 the
stop never decides). On the same solver inputs, in float64, on states the rollouts
actually meet (walking gaits in single and double support, random designs that
stumble and fall, three floors), nearly every solution is the same to 1e-12. The
exceptions are a last line-search step whose cost gain is below the cost's round-off
(about 1e-16 relative): one solver takes it and the other does not, so the two
solutions differ by that step (up to 6e-8 relative to the largest acceleration) and
have the same cost.
"""

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import _solver, gait, model, rollout
from mjx_gait._mjx import _solver as mjx_solver_module
from mjx_gait._mjx import _unrolled_solve, mjx


def _c_states(m, floors, designs, ctrl, n_steps, every):
    """Every ``every``-th state along C MuJoCo rollouts of ``designs`` on each floor:
    (qpos, qvel, act, ctrl, qacc_warmstart, time), each (floors, designs · states, ...).
    The floor is set by each parameter's C setter, the one the C engine uses."""
    keep = ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "time")
    out = {k: [] for k in keep}
    for floor in floors:
        mc = copy.copy(m)
        for par, v in zip(rollout.FLOOR, floor, strict=True):
            par.set_model(mc, float(v))
        rows = {k: [] for k in keep}
        for u in ctrl:
            d = mujoco.MjData(mc)
            for i in range(n_steps):
                d.ctrl[:] = u[i]
                mujoco.mj_step(mc, d)
                if (i + 1) % every == 0:
                    for k in keep:
                        rows[k].append(np.array(getattr(d, k), dtype=np.float64))
        for k in keep:
            out[k].append(np.stack(rows[k]))
    return {k: np.stack(v) for k, v in out.items()}


def _inputs(m, floors, n_steps=300, every=15, seed=0):
    """Solver inputs (mjx.Data after everything but the solve) at states along rollouts of
    the two presets and 4 random designs on each floor (friction, restitution), every
    ``every`` physics steps: (floors · 6 · n_steps / every) states, one compile.  The
    states come from C MuJoCo (the same model and floor; a rollout in MJX would add a
    float64 step to the compiled program and meet the same kind of states)."""
    info = model.robot_info(m)
    mx0, info = rollout.mjx_model(m, info, jnp.float64)
    rng = np.random.default_rng(seed)
    designs = np.concatenate(
        [
            np.stack([mg.PRESETS["mjx-sa0"], mg.PRESETS["mjx-ro0"]]),
            mg.LOWER + rng.random((4, 4, 5)) * (mg.UPPER - mg.LOWER),
        ]
    )
    ctrl = np.asarray(gait.joint_targets(designs, m.opt.timestep, n_steps * m.opt.timestep))
    states = _c_states(m, floors, designs, ctrl, n_steps, every)
    d0 = rollout.cast_floats(mjx.make_data(mx0, impl="jax"), jnp.float64)

    def model_on(floor):
        mx = mx0
        for par, v in zip(rollout.FLOOR, floor, strict=True):
            mx = par.apply(mx, info, v)
        return mx

    def run(floor, st):
        mx = model_on(floor)

        def before_solve(s):
            d = d0.replace(**s)
            saved = mjx_solver_module.solve
            mjx_solver_module.solve = lambda m_, d_: d_
            try:
                return mjx.forward(mx, d)
            finally:
                mjx_solver_module.solve = saved

        pre = jax.vmap(before_solve)(st)
        ours = jax.vmap(lambda x: _solver.solve(mx, x))(pre)
        theirs = jax.vmap(lambda x: _unrolled_solve(mx, x))(pre)
        cost = jax.vmap(
            lambda x, q: mjx_solver_module.Context.create(mx, x.replace(qacc=q), grad=False).cost
        )
        return pre, ours, theirs, cost(pre, ours.qacc), cost(pre, theirs.qacc)

    st = {k: jnp.asarray(v, jnp.float64) for k, v in states.items()}
    out = jax.jit(jax.vmap(run))(jnp.asarray(floors, jnp.float64), st)

    def flat(x):  # (floors, states, ...) -> (floors · states, ...)
        return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])

    pre, ours, theirs = (jax.tree_util.tree_map(flat, t) for t in out[:3])
    return mx0, pre, ours, theirs, np.asarray(out[3]).ravel(), np.asarray(out[4]).ravel()


def _rel(a, b, scale):
    """Per state: max |a - b| / scale."""
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b) / scale, axis=1)


def _assert_same_solutions(ours, theirs, c_ours, c_theirs):
    q_scale = 1.0 + np.abs(np.asarray(theirs.qacc)).max(axis=1, keepdims=True)
    f_scale = 1.0 + np.abs(np.asarray(theirs._impl.efc_force)).max(axis=1, keepdims=True)
    dq = _rel(ours.qacc, theirs.qacc, q_scale)
    assert np.mean(dq < 1e-12) >= 0.9, np.sort(dq)[-5:]
    assert dq.max() < 1e-6
    assert _rel(ours.qfrc_constraint, theirs.qfrc_constraint, q_scale).max() < 1e-6
    assert _rel(ours._impl.efc_force, theirs._impl.efc_force, f_scale).max() < 1e-6
    # the same minimum: the cost at our solution is MJX's, to the cost's round-off
    np.testing.assert_allclose(c_ours, c_theirs, rtol=1e-13, atol=0)


@pytest.fixture(scope="module")
def three_floors():
    """Solver inputs and both float64 solutions on the nominal, a slippery and a
    grippy floor (friction, restitution)."""
    with jax.enable_x64(True):
        return _inputs(mg.load_model(), [(0.1, 0.1), (0.06, 0.13), (0.14, 0.07)])


@pytest.mark.x64
def test_vectorized_solver_equals_mjx_solver_on_three_floors(three_floors):
    mx, pre, ours, theirs, c_ours, c_theirs = three_floors
    assert _solver.applies(mx, jax.tree_util.tree_map(lambda x: x[0], pre))
    touching = np.asarray((pre._impl.contact.dist < 0).sum(axis=1))
    assert touching.min() <= 4 and touching.max() == 8  # single and double support both met
    _assert_same_solutions(ours, theirs, c_ours, c_theirs)
    # and the solutions are not the unconstrained ones: contacts carry load
    assert np.abs(np.asarray(theirs._impl.efc_force)).max() > 1.0


def _zones(u, mu):
    """The elliptic cone's zones of each contact at a solution (``_solver._constraint``):
    (stuck: bottom zone, sliding: middle zone), each (states, contacts)."""
    n, t = u[..., 0], np.linalg.norm(u[..., 1:], axis=-1)
    stuck = ((t <= 0) & (n < 0)) | ((t > 0) & (mu * n + t <= 0))
    sliding = (t > 0) & (n < mu * t) & (mu * n + t > 0)
    return stuck, sliding


def test_round_off_stop_saves_iterations_not_accuracy_in_float32(three_floors):
    """In float32, MJX's ``tolerance`` (1e-10) is below round-off, so its rule ends on
    an iteration that gains nothing; the round-off stop skips it.

    All on the float32-cast solver inputs of the fixture's 360 states, with the
    reference the float64 solve of those same cast inputs (so the cast itself is no
    part of any error; it moves the float64 solution by 8e-7 of the scale, measured),
    errors per state as max |Δqacc| / (1 + max |qacc|):
    - the states are the hard case: sliding (middle-zone) contacts in most of them
      (95 % of the states; 91 % of those where the stop decides, measured);
    - the stop saves iterations: never more than MJX's rule, 1.55 against 2.19 on
      average (measured), and it decides in 60 % of the states;
    - what it changes is noise: the stop moves ``qacc`` by less than the order of
      floating-point sums does (its effect: max 1.0e-5, mean 3.3e-7; our solver
      without the stop against MJX's own float32 solver, the same algorithm summed
      in another order: max 6.7e-4, mean 1.1e-5, measured);
    - so the stopped solutions are as accurate as MJX's own float32 solver's, up to
      that noise (error max 9.3e-4 for both, one state; mean 2.35e-5 against 2.66e-5,
      measured).
    A stop that fires before the solve has converged fails these checks: with a factor
    of 1e5 ulps instead of 8 it ran 0.18 iterations on average and moved ``qacc`` by
    1.3 (max) and 0.79 (mean).  All figures measured at c1cab10 on the 2-core CPU, on
    states from MJX rollouts (the fixture's states now come from C MuJoCo rollouts of the same
    designs and floors; every check here is relative, and they hold there too).  (No x64
    mark: the solves are float32; the float64 reference is built under x64 here, as
    the fixture builds its own.)"""
    mx, pre, *_ = three_floors
    mx32, pre32 = (rollout.cast_floats(t, jnp.float32) for t in (mx, pre))

    def both(x):
        stop = _solver._solve_state(mx32, x, _solver.ROUNDOFF_ULPS)
        plain = _solver._solve_state(mx32, x, 0)
        return (
            stop["qacc"],
            stop["niter"],
            plain["qacc"],
            plain["niter"],
            _unrolled_solve(mx32, x).qacc,
        )

    q_stop, n_stop, q_plain, n_plain, q_mjx = (
        np.asarray(v) for v in jax.jit(jax.vmap(both))(pre32)
    )
    assert q_stop.dtype == np.float32 and q_mjx.dtype == np.float32
    with jax.enable_x64(True):  # the float64 solution of the same (cast) inputs
        mx_c, pre_c = (rollout.cast_floats(t, jnp.float64) for t in (mx32, pre32))

        def reference(x):
            st = _solver._solve_state(mx_c, x, 0)  # in float64 the stop never decides
            return st["qacc"], st["u"], _solver._Problem(mx_c, x).mu

        q64, u64, mu = (np.asarray(v) for v in jax.jit(jax.vmap(reference))(pre_c))
    assert q64.dtype == np.float64
    stuck, sliding = _zones(u64, mu)
    stopped = n_stop < n_plain
    assert sliding.any(axis=1).mean() >= 0.5, sliding.any(axis=1).mean()
    assert sliding[stopped].any(axis=1).mean() >= 0.5 and stuck.any()
    assert np.all(n_stop <= n_plain) and stopped.mean() >= 0.25, stopped.mean()
    assert n_stop.mean() <= 0.8 * n_plain.mean(), (n_stop.mean(), n_plain.mean())
    scale = 1.0 + np.abs(q64).max(axis=1, keepdims=True)
    effect, noise = _rel(q_stop, q_plain, scale), _rel(q_plain, q_mjx, scale)
    assert effect.max() <= noise.max() and effect.mean() <= noise.mean(), (
        effect.max(), noise.max(), effect.mean(), noise.mean())  # fmt: skip
    err_stop, err_mjx = _rel(q_stop, q64, scale), _rel(q_mjx, q64, scale)
    assert err_stop.max() <= err_mjx.max() + noise.max(), (err_stop.max(), err_mjx.max())
    assert err_stop.mean() <= err_mjx.mean() + noise.mean(), (err_stop.mean(), err_mjx.mean())


@pytest.mark.x64
def test_vectorized_solver_with_the_torso_pair_and_without_warm_start():
    m = mg.load_model(fall_only_pairs="keep")  # 12 contacts: the torso's 4 as well
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
    mx, pre, ours, theirs, c_ours, c_theirs = _inputs(m, [(0.1, 0.1)], n_steps=60, every=6)
    assert pre._impl.contact.dim.size == 12
    _assert_same_solutions(ours, theirs, c_ours, c_theirs)


@pytest.mark.x64
@pytest.mark.parametrize("change", ["pyramidal", "cg", "one iteration", "joint limit"])
def test_models_outside_its_case_get_mjx_solver(change, monkeypatch):
    m = mg.load_model()
    if change == "pyramidal":
        m.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    elif change == "cg":
        m.opt.solver = mujoco.mjtSolver.mjSOL_CG
    elif change == "one iteration":
        m.opt.iterations = 1
    else:  # a limit row before the contact rows
        m.jnt_limited[1] = 1
        m.jnt_range[1] = (-0.5, 0.5)
    mx, _ = rollout.mjx_model(m, model.robot_info(m))
    d = mjx.make_data(mx, impl="jax")
    assert not _solver.applies(mx, d)
    monkeypatch.setattr("mjx_gait._solver.MJX_SOLVE", lambda m_, d_: "MJX's solve")
    assert _solver.solve(mx, d) == "MJX's solve"
    m0 = mg.load_model()
    mx0, _ = rollout.mjx_model(m0, model.robot_info(m0))
    assert _solver.applies(mx0, mjx.make_data(mx0, impl="jax"))
