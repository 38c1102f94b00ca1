"""Annealing kernels on analytic objectives: convergence, acceptance logic, bounds, PT swaps."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjx_gait as mg
from mjx_gait import anneal
from mjx_gait import objective as obj
from mjx_gait.rollout import Outcome

LOWER = jnp.asarray(mg.LOWER, jnp.float32)
UPPER = jnp.asarray(mg.UPPER, jnp.float32)
FREE = jnp.asarray(mg.FREE)
WIDTH = jnp.where(FREE, UPPER - LOWER, 1.0)
# target strictly inside the box: 30 % of the way from the lower bound
TARGET = LOWER + 0.3 * (UPPER - LOWER)


def shifted_quadratic(x):
    """Σ ((x − target)/width)² over the 17 free entries (minimum 0 at TARGET)."""
    z = jnp.where(FREE, (x - TARGET) / WIDTH, 0.0)
    return jnp.sum(z**2, axis=(-2, -1))


def _run_sa(objective, iterations, seed, t0=1.0, t1=1e-4, s0=0.2, s1=0.005):
    sa = anneal.simulated_annealing(
        optax.exponential_decay(t0, iterations, t1 / t0),
        optax.exponential_decay(s0, iterations, s1 / s0),
    )
    x0 = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)
    state = sa.init(x0, objective(x0), True)

    def body(state, key):
        return sa.step(key, state, lambda x: (objective(x), True))

    keys = jax.random.split(jax.random.key(seed), iterations)
    return jax.jit(lambda s: jax.lax.scan(body, s, keys))(state)


def test_sa_finds_minimum_of_shifted_quadratic():
    state, info = _run_sa(shifted_quadratic, 4000, seed=0)
    assert float(state.best_value) < 1e-3  # started at ≈ 8
    np.testing.assert_allclose(
        np.asarray(state.best_design)[mg.FREE], np.asarray(TARGET)[mg.FREE],
        atol=0.05 * float(jnp.max(WIDTH)),
    )  # fmt: skip
    assert info.temperature.shape == (4000,)
    # cooling: far fewer moves are accepted at the end than at the start
    assert float(jnp.mean(info.accepted[-500:])) < 0.5 * float(jnp.mean(info.accepted[:500]))


def test_sa_beats_random_search_on_rastrigin_17d():
    """Multimodal check: at an equal budget SA ends far below the best random sample."""

    def rastrigin(x):
        z = jnp.where(FREE, 5.12 * (x - TARGET) / WIDTH, 0.0)
        return jnp.sum(z**2 - 10 * jnp.cos(2 * jnp.pi * z) + 10, axis=(-2, -1))

    n = 6000
    sa_best = [float(_run_sa(rastrigin, n, seed=s, t0=30.0, t1=0.05, s0=0.1, s1=0.002)[0]
                     .best_value) for s in range(3)]  # fmt: skip
    u = jax.random.uniform(jax.random.key(0), (n, 4, 5))
    random_best = float(jnp.min(rastrigin(LOWER + u * (UPPER - LOWER))))
    assert max(sa_best) < 0.75 * random_best


def test_metropolis_with_deterministic_draws():
    sa = anneal.simulated_annealing(2.0, 0.1)
    x = jnp.zeros((4, 5)).at[0, 2].set(7.0)
    state = sa.init(x, 10.0, False)
    y = x.at[0, 2].set(8.0)
    # worse by 2 at T = 2: acceptance probability e^-1 ≈ 0.3679
    s1, i1 = sa.tell_with_draws(0.36, state, y, 12.0, False)
    s2, i2 = sa.tell_with_draws(0.37, state, y, 12.0, False)
    assert bool(i1.accepted) and not bool(i2.accepted)
    assert float(s1.value) == 12.0 and float(s2.value) == 10.0
    assert float(s1.best_value) == 10.0  # the best is not the current design
    # better is always accepted, even with u close to 1
    s3, i3 = sa.tell_with_draws(0.999, state, y, 9.0, True)
    assert bool(i3.accepted) and bool(i3.new_best_feasible)
    assert float(s3.feasible_value) == 9.0
    np.testing.assert_array_equal(np.asarray(s3.feasible_design), np.asarray(y))


def test_nan_is_never_accepted_nor_best():
    sa = anneal.simulated_annealing(1e9, 0.1)  # so hot that anything finite is accepted
    x = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)
    state = sa.init(x, 5.0, True)
    for u in (0.0, 0.5):
        s, info = sa.tell_with_draws(u, state, x + 1.0, jnp.nan, True)
        assert not bool(info.accepted) and not bool(info.new_best_feasible)
        assert float(s.value) == 5.0 and float(s.best_value) == 5.0
        assert not bool(info.feasible)
    s, info = sa.tell_with_draws(0.5, state, x + 1.0, jnp.inf, True)
    assert not bool(info.accepted)


def test_nan_outcome_objective_is_inf():
    out = Outcome(*(jnp.array([v]) for v in (jnp.nan, 0.0, 0.0, 215.9)), n_s=jnp.array([240]))
    assert float(obj.objective(out)[0]) == math.inf
    assert not bool(obj.feasible(out)[0])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    step=st.floats(0.001, 5.0),
    move_prob=st.sampled_from([1.0, 0.2]),
)
def test_moves_respect_bounds_and_fixed_entries(seed, step, move_prob):
    key = jax.random.key(seed)
    x = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)
    for _ in range(3):
        key, sub = jax.random.split(key)
        x = anneal.propose(sub, x, step, move_prob=move_prob)
        xn = np.asarray(x)
        assert np.all(xn >= mg.LOWER) and np.all(xn <= mg.UPPER)
        assert xn[0, 1] == 0.0 and xn[0, 3] == 0.0 and xn[0, 4] == 0.0


def test_swap_probability_hand_computed():
    # T = 1 and 2 (β = 1, 0.5); F = 3 (cold) and 1 (hot): hot one is better → always swap
    assert float(anneal.swap_probability(1.0, 0.5, 3.0, 1.0)) == pytest.approx(1.0)
    # F = 1 (cold) and 3 (hot): min(1, exp((1 − 0.5)(1 − 3))) = e^-1
    assert float(anneal.swap_probability(1.0, 0.5, 1.0, 3.0)) == pytest.approx(math.exp(-1.0))
    assert float(anneal.swap_probability(1.0, 0.5, jnp.nan, 3.0)) == 0.0


def test_pt_swaps_follow_the_rule():
    pt = anneal.parallel_tempering(3, 1.0, 0.1, ladder_ratio=4.0)  # T = 1, 2, 4
    x = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)
    designs = jnp.stack([x, x + 0.1 * mg.FREE, x + 0.2 * mg.FREE])
    state = pt.init(designs, jnp.array([1.0, 3.0, 0.0]), False)
    reject = jnp.ones(3)  # u = 1: no proposal accepted unless better
    worse = jnp.array([50.0, 50.0, 50.0])
    # iteration 0 → pair (0, 1): p = min(1, exp((1 − 0.5)(1 − 3))) = e^-1
    s_yes, i_yes = pt.tell_with_draws(reject, jnp.array([0.36, 0.0]), state, designs, worse, False)
    s_no, i_no = pt.tell_with_draws(reject, jnp.array([0.37, 0.0]), state, designs, worse, False)
    assert i_yes.swapped.tolist() == [True, False]  # pair (1, 2) not this iteration's parity
    assert i_no.swapped.tolist() == [False, False]
    np.testing.assert_allclose(np.asarray(s_yes.values), [3.0, 1.0, 0.0])
    np.testing.assert_allclose(np.asarray(s_yes.designs[0]), np.asarray(designs[1]), atol=1e-6)


def test_pt_finds_minimum_and_is_deterministic():
    k, iters = 4, 1500
    pt = anneal.parallel_tempering(
        k, optax.exponential_decay(1.0, iters, 1e-4), optax.exponential_decay(0.2, iters, 0.02)
    )
    x0 = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)

    def go(seed):
        state = pt.init(x0, shifted_quadratic(x0), True)

        def body(s, key):
            return pt.step(key, s, lambda xs: (shifted_quadratic(xs), jnp.ones(k, bool)))

        keys = jax.random.split(jax.random.key(seed), iters)
        return jax.jit(lambda s: jax.lax.scan(body, s, keys))(state)[0]

    a, b = go(1), go(1)
    assert float(a.best_value) < 1e-2
    np.testing.assert_array_equal(np.asarray(a.best_design), np.asarray(b.best_design))
    assert float(go(2).best_value) != float(a.best_value)


def test_same_seed_same_sa_run():
    a = _run_sa(shifted_quadratic, 300, seed=7)[0]
    b = _run_sa(shifted_quadratic, 300, seed=7)[0]
    np.testing.assert_array_equal(np.asarray(a.design), np.asarray(b.design))
    assert float(a.best_value) == float(b.best_value)


def test_penalties_hand_computed():
    out = Outcome(
        y_d=jnp.array([100.0, 50.0]), x_d=jnp.array([-40.0, 10.0]), r_d=jnp.array([6.5, -2.0]),
        z_h=jnp.array([190.0, 215.9]), n_s=jnp.array([230, 240]),
    )  # fmt: skip
    # first: g1 = 10, g2 = 1.5, g3 = 10, h1 = 10 → P = 31.5, F = −100 + 31.5
    np.testing.assert_allclose(np.asarray(obj.penalty(out)), [31.5, 0.0], atol=1e-5)
    np.testing.assert_allclose(np.asarray(obj.objective(out)), [-68.5, -50.0], atol=1e-5)
    assert obj.feasible(out).tolist() == [False, True]


def _toy_objective(designs):
    """Stand-in for the robot: 'walks' Y_d = 100 − 100·quadratic, feasible when close."""
    from mjx_gait.search import Evaluation

    q = np.asarray(shifted_quadratic(jnp.asarray(designs)))
    y = 100.0 - 100.0 * q
    ok = q < 0.5
    out = {"y_d": y, "x_d": 0 * y, "r_d": 0 * y, "z_h": 0 * y + 215.9, "n_s": np.full(len(y), 240)}
    return Evaluation(np.where(ok, -y, -y + 50.0), ok, out)


@pytest.mark.parametrize("method", ["sa", "pt"])
def test_driver_history_and_best(method):
    from mjx_gait import search

    cfg = {"t_start": 5.0, "t_end": 0.01, "step_start": 0.2, "step_end": 0.01, "replicas": 4}
    r = search.run(_toy_objective, mg.PRESETS["paper-initial"], method=method, iterations=150,
               seed=3, config=cfg, progress=False)  # fmt: skip
    h = r["history"]
    assert r["best"]["feasible"] and len(h) >= 2
    its = [row["iteration"] for row in h]
    assert its == sorted(its) and r["first_feasible_iteration"] == its[0]
    ys = [row["y_d"] for row in h]
    assert all(b > a for a, b in zip(ys, ys[1:], strict=False))  # each row a new best
    assert r["best"]["outcome"]["y_d"] == pytest.approx(ys[-1])
    assert r["rollouts"] == 1 + 150 * (4 if method == "pt" else 1)
    again = search.run(_toy_objective, mg.PRESETS["paper-initial"], method=method, iterations=150,
                   seed=3, config=cfg, progress=False)  # fmt: skip
    assert again == r  # same seed, same everything
