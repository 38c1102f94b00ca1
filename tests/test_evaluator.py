"""The batched, sharded MJX evaluator: agreement with C MuJoCo, batching, devices, input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import STAND_SWAY, WALKER, blend, outcome_in_batches

import mjx_gait as mg

# MJX (float64) vs C MuJoCo over the full 4.8 s
DY_TOL_MM = 2.0
DX_TOL_MM = 2.0
DR_TOL_DEG = 0.5
# batched vs one-at-a-time, and 1 vs 2 devices: the same arithmetic, so tight
SAME_TOL = 1e-6

# Gaits that stay up (sway only, gentler versions of a walker and of the paper's
# designs) and the paper's three designs themselves, which fall in this model
# (their falls must agree too: same N_s, same outputs at the fall).
AGREE = {
    "stand-sway": STAND_SWAY,
    "walker-0.25": blend(WALKER, 0.25),
    "walker-0.5": blend(WALKER, 0.5),
    "walker-0.75": blend(WALKER, 0.75),
    "sa483-0.25": blend(mg.PRESETS["paper-sa483"], 0.25),
    "paper-initial": mg.PRESETS["paper-initial"],
    "paper-sa483": mg.PRESETS["paper-sa483"],
    "paper-ro738": mg.PRESETS["paper-ro738"],
}


@pytest.fixture(scope="module")
def mjx_full64(ev64):
    designs = np.stack(list(AGREE.values()))
    with jax.enable_x64(True):
        out = ev64(designs, [0.1, 0.1])
        return jax.tree_util.tree_map(np.asarray, out)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(AGREE))
def test_mjx_agrees_with_c_over_full_rollout(name, mjx_full64):
    i = list(AGREE).index(name)
    ref = mg.simulate_reference(AGREE[name], friction=0.1, restitution=0.1)
    assert int(mjx_full64.n_s[i]) == int(ref.n_s)
    assert abs(mjx_full64.y_d[i] - ref.y_d) < DY_TOL_MM
    assert abs(mjx_full64.x_d[i] - ref.x_d) < DX_TOL_MM
    assert abs(mjx_full64.r_d[i] - ref.r_d) < DR_TOL_DEG


def test_some_gaits_stay_up_and_paper_designs_fall(mjx_full64):
    names = list(AGREE)
    ns = dict(zip(names, mjx_full64.n_s.tolist(), strict=True))
    assert ns["stand-sway"] == 240 and ns["walker-0.5"] == 240
    assert ns["paper-sa483"] < 240  # documented: the paper's gaits do not walk on this model


def test_float32_is_default_and_close_to_float64(ev32, mjx_full64):
    designs = np.stack(list(AGREE.values()))[:3]
    # two designs a call: the float32 program a deterministic search compiles (B <= 2;
    # notebook 02 and the SA command's tests run it too)
    out = outcome_in_batches(ev32, designs, [0.1, 0.1], batch=2)
    assert out.y_d.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(out.n_s), mjx_full64.n_s[:3])
    np.testing.assert_allclose(np.asarray(out.y_d), mjx_full64.y_d[:3], atol=2.0)


# ev64_short is called at two batch sizes only, B <= 2 (one row a device) and 2 x 7 = 14
# (seven a device: test_sweeps' grid of 2 designs x 7 points): two values programs in all


@pytest.mark.x64
def test_batched_equals_unbatched(ev64_short):
    designs = np.stack(
        [
            STAND_SWAY,
            blend(WALKER, 0.25),
            blend(WALKER, 0.5),
            WALKER,
            mg.PRESETS["paper-sa483"],
            mg.PRESETS["mjx-sa0"],
            mg.PRESETS["mjx-ro0"],
        ]
    )
    env = np.stack([[[0.1, 0.1], [0.2, 0.3]], [[0.15, 0.05], [0.08, 0.2]]] * 4)[:7]  # (7, 2, 2)
    batch = ev64_short(designs, env)  # 14 rows
    assert batch.y_d.shape == (7, 2)
    for i in range(7):
        for j in range(2):
            one = ev64_short(designs[i : i + 1], env[i, j][None])  # padded to 2 rows
            for field in ("y_d", "x_d", "r_d", "z_h"):
                np.testing.assert_allclose(
                    np.asarray(getattr(one, field))[0],
                    np.asarray(getattr(batch, field))[i, j],
                    atol=SAME_TOL,
                )
            assert int(one.n_s[0]) == int(batch.n_s[i, j])
    assert len(set(np.asarray(batch.n_s).ravel().tolist())) > 1  # fallers and walkers


@pytest.mark.x64
def test_one_device_equals_two(ev64_short, devices):
    one = mg.make_evaluator(dtype=jnp.float64, n_output_steps=60, devices=devices[:1])
    designs = blend(WALKER, 0.5)[None]  # B = 1: padded to 2 rows on two devices
    a = ev64_short(designs, [0.1, 0.1])
    b = one(designs, [0.1, 0.1])
    assert ev64_short.n_devices == 2 and one.n_devices == 1
    for x, y in zip(a, b, strict=True):
        if x is not None:
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=SAME_TOL)


@pytest.mark.x64
def test_env_shapes_and_common_perturbations(ev64_short):
    designs = np.stack([STAND_SWAY, blend(WALKER, 0.5)])
    # 2 designs x 7 floors: a flat batch of 14, the size test_sweeps' grid compiles too
    floors = np.array([[0.1, 0.1], [0.12, 0.2], [0.08, 0.3], [0.11, 0.15], [0.09, 0.05],
                       [0.14, 0.1], [0.06, 0.12]])  # fmt: skip
    grid = ev64_short(designs, floors[None])  # (1, P, 2): same floors for every design
    assert grid.y_d.shape == (2, 7)
    per = ev64_short(designs, np.stack([floors, floors]))  # (B, P, 2)
    np.testing.assert_allclose(np.asarray(grid.y_d), np.asarray(per.y_d), atol=SAME_TOL)
    single = ev64_short(designs, floors[1])  # (2,): one floor for all
    np.testing.assert_allclose(np.asarray(single.y_d), np.asarray(grid.y_d)[:, 1], atol=SAME_TOL)
    # floors matter: a different friction gives a different walk
    assert abs(float(grid.y_d[1, 0]) - float(grid.y_d[1, 1])) > 1e-3


@pytest.mark.x64
def test_evaluator_composes_under_jit(ev64_short):
    """Inside a user's jit (on tracers) it skips the host-side checks, same numbers.

    That program is run once: it is compiled with XLA's backend (LLVM) optimisation off,
    about 2/3 of the compile's CPU time; the traced program is the one a user's jit gets."""
    designs = np.stack([STAND_SWAY, blend(WALKER, 0.5)])
    env = np.array([0.1, 0.1])
    traced = jax.jit(lambda d, e: ev64_short(d, e).y_d).lower(designs, env)
    inside = traced.compile(compiler_options={"xla_backend_optimization_level": 0})(designs, env)
    np.testing.assert_allclose(
        np.asarray(inside), np.asarray(ev64_short(designs, env).y_d), atol=SAME_TOL
    )


def test_trajectory_output():
    # the full 4.8 s at B <= 2: the program of Fig. 5's trajectories (study.com_trajectories,
    # notebook 02), not one of its own
    ev = mg.make_evaluator(trajectory=True)
    out = ev(STAND_SWAY[None], [0.1, 0.1])
    assert out.com.shape == (1, 240, 3)
    com = np.asarray(out.com)[0]
    assert np.all(np.isfinite(com))
    assert 150 < com[0, 2] < 260  # centre of mass [mm] above the floor


@pytest.mark.parametrize(
    "designs, env, match",
    [
        (np.zeros((4, 5)), [0.1, 0.1], "batch"),
        (np.zeros((2, 3, 5)), [0.1, 0.1], "shape"),
        (np.full((1, 4, 5), np.nan), [0.1, 0.1], "not finite"),
        (np.zeros((1, 4, 5)), [0.1, 0.1, 0.1], "env"),
        (np.zeros((2, 4, 5)), np.full((3, 2), 0.1), "one floor per design"),
        (np.zeros((1, 4, 5)), [0.0, 0.1], "friction"),
        (np.zeros((1, 4, 5)), [0.1, 1.2], "restitution"),
        (np.zeros((1, 4, 5)), [np.inf, 0.1], "friction"),
    ],
)
@pytest.mark.x64
def test_bad_input_raises_value_error(ev64_short, designs, env, match):
    with pytest.raises(ValueError, match=match):
        ev64_short(designs, env)


@pytest.mark.x64
def test_compiled_once_per_shape(ev64_short):
    designs = np.stack([STAND_SWAY, STAND_SWAY])
    ev64_short(designs, [0.1, 0.1])
    before = ev64_short.map._cache_size()
    ev64_short(designs + 0.1 * mg.FREE, [0.11, 0.12])  # other values, the same shape
    assert ev64_short.map._cache_size() == before
