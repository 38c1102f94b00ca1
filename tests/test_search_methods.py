"""The batch search methods (pt, chains, restarts, cmaes) on analytic objectives: swap
parity, ladder adaptation, best-of-K bookkeeping, the restart rules, CMA-ES, NaN,
determinism and SIGKILL/resume (no MJX evaluator anywhere: the whole file is cheap)."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import anneal, search, settings
from mjx_gait import checkpoint as ckpt

LOWER = jnp.asarray(mg.LOWER, jnp.float32)
UPPER = jnp.asarray(mg.UPPER, jnp.float32)
FREE = jnp.asarray(mg.FREE)
WIDTH = jnp.where(FREE, UPPER - LOWER, 1.0)
TARGET = LOWER + 0.3 * (UPPER - LOWER)  # strictly inside the box
START = jnp.asarray(mg.PRESETS["paper-initial"], jnp.float32)
BATCH = ("pt", "chains", "restarts", "cmaes")


def quadratic(x):
    """Σ ((x − target)/width)² over the 17 free entries (minimum 0 at TARGET)."""
    z = jnp.where(FREE, (x - TARGET) / WIDTH, 0.0)
    return jnp.sum(z**2, axis=(-2, -1))


def _scan(kernel, objective, state, iterations, seed):
    """``iterations`` kernel steps on a pure JAX objective, jitted; (state, infos)."""

    def body(s, key):
        k1, k2 = jax.random.split(key)
        x = kernel.ask(k1, s)
        f, ok = objective(x)
        return kernel.tell(k2, s, x, f, ok)

    keys = jax.random.split(jax.random.key(seed), iterations)
    return jax.jit(lambda s: jax.lax.scan(body, s, keys))(state)


# ---------------------------------------------------------------- parallel tempering


def test_deo_swaps_alternate_even_and_odd_pairs():
    """test_anneal checks pair (0, 1) at iteration 0; here K = 4 over three iterations:
    even pairs (0,1), (2,3) on even iterations, the odd pair (1,2) on odd ones, each by
    its own probability, and the designs travel with their values."""
    pt = anneal.parallel_tempering(4, 1.0, 0.1, ladder_ratio=8.0, adapt_ladder=False)  # T 1,2,4,8
    tell = jax.jit(pt.tell_with_draws)
    designs = jnp.stack([START + 0.1 * i * FREE for i in range(4)])
    state = pt.init(designs, jnp.array([1.0, 3.0, 2.0, 5.0]), False)
    keep, worse = jnp.ones(4), jnp.full(4, 50.0)  # no proposal is accepted
    np.testing.assert_allclose(np.asarray(state.temperatures), [1, 2, 4, 8], rtol=1e-6)
    # iteration 0: p(0,1) = exp((1 − ½)(1 − 3)) = e^-1, p(2,3) = exp((¼ − ⅛)(2 − 5)) = e^-3/8
    s, info = tell(keep, jnp.array([0.0, 0.0, 0.0]), state, designs, worse, False)
    np.testing.assert_allclose(
        np.asarray(info.swap_probability)[np.array([0, 2])],
        [math.exp(-1), math.exp(-0.375)],
        rtol=1e-5,
    )
    assert info.swapped.tolist() == [True, False, True]  # the odd pair is not offered
    np.testing.assert_allclose(np.asarray(s.values), [3.0, 1.0, 5.0, 2.0])
    np.testing.assert_array_equal(np.asarray(s.designs), np.asarray(designs)[[1, 0, 3, 2]])
    # iteration 1 (odd): only (1, 2) is offered: F 1 (T 2) and 5 (T 4): p = e^{(½ − ¼)(1 − 5)}
    s2, info2 = tell(keep, jnp.array([0.0, 0.36, 0.0]), s, s.designs, worse, False)
    assert float(info2.swap_probability[1]) == pytest.approx(math.exp(-1.0), rel=1e-5)
    assert info2.swapped.tolist() == [False, True, False]
    np.testing.assert_allclose(np.asarray(s2.values), [3.0, 5.0, 1.0, 2.0])
    s3, info3 = tell(keep, jnp.array([0.0, 0.37, 0.0]), s, s.designs, worse, False)
    assert info3.swapped.tolist() == [False, False, False]
    # iteration 2 (even) again: (0, 1) and (2, 3)
    _, info4 = tell(keep, jnp.zeros(3), s2, s2.designs, worse, False)
    assert info4.swapped.tolist() == [True, False, True]


def test_ladder_step_goes_the_right_way():
    """One Robbins–Monro step: an offered pair that swaps too easily widens its spacing,
    one that swaps too rarely narrows it; pairs not offered and a fixed ladder stay."""
    pt = anneal.parallel_tempering(4, 1.0, 0.1, ladder_ratio=8.0, target_swap=0.3)
    designs = jnp.stack([START] * 4)
    s0 = np.log(8.0) / 3
    worse, keep = jnp.full(4, 50.0), jnp.ones(4)
    # equal F: p = 1 on every pair → the offered (even) ones widen by 0.2 · (1 − 0.3)
    flat = pt.init(designs, jnp.zeros(4), False)
    s, _ = pt.tell_with_draws(keep, jnp.ones(3), flat, designs, worse, False)
    np.testing.assert_allclose(np.asarray(s.log_spacing), [s0 + 0.14, s0, s0 + 0.14], rtol=1e-5)
    # the hotter replicas far worse (and no proposal accepted): p ≈ 0 → narrow by 0.2 · 0.3
    steep = pt.init(designs, jnp.array([0.0, 1e4, 0.0, 1e4]), False)
    s, info = pt.tell_with_draws(keep, jnp.ones(3), steep, designs, jnp.full(4, 1e5), False)
    assert float(jnp.max(info.swap_probability[::2])) < 1e-6
    np.testing.assert_allclose(np.asarray(s.log_spacing), [s0 - 0.06, s0, s0 - 0.06], rtol=1e-5)
    assert float(s.swap_rate) == pytest.approx(float(jnp.mean(info.swap_probability[::2])))
    # the temperatures of the next iteration follow the spacing
    t = np.asarray(pt.tell_with_draws(keep, jnp.ones(3), s, designs, worse, False)[0].temperatures)
    np.testing.assert_allclose(np.log(t[1:] / t[:-1]), np.asarray(s.log_spacing), rtol=1e-5)
    fixed = anneal.parallel_tempering(4, 1.0, 0.1, ladder_ratio=8.0, adapt_ladder=False)
    s, _ = fixed.tell_with_draws(keep, jnp.ones(3), fixed.init(designs, 0.0, False), designs,
                                 worse, False)  # fmt: skip
    np.testing.assert_allclose(np.asarray(s.log_spacing), [s0] * 3, rtol=1e-6)


@pytest.mark.parametrize("ratio", [1.01, 100.0])
def test_ladder_adapts_to_the_target_swap_rate_on_a_quadratic(ratio):
    """At a constant T the energy of the quadratic is a Gaussian one (its Boltzmann
    distribution lies well inside the box): from a ladder far too narrow (ratio 1.01,
    swaps ~always) or far too wide (100, swaps ~never) the spacings move the right way
    and the measured swap acceptance settles in [0.2, 0.4] around the target 0.3."""
    k, n = 4, 600
    pt = anneal.parallel_tempering(k, 0.002, 0.01, ladder_ratio=ratio, target_swap=0.3)
    state = pt.init(TARGET, quadratic(TARGET), True)
    state, info = _scan(pt, lambda x: (quadratic(x), jnp.ones(k, bool)), state, n, seed=0)
    offered = (np.arange(k - 1)[None, :] % 2) == (np.arange(n)[:, None] % 2)
    p = np.asarray(info.swap_probability)
    late = p[n // 2 :][offered[n // 2 :]]
    assert 0.2 <= late.mean() <= 0.4
    assert 0.1 <= float(state.swap_rate) <= 0.5  # the running mean the bar shows
    total = float(np.exp(np.sum(np.asarray(state.log_spacing))))
    assert (total > 2 * ratio) if ratio < 2 else (total < ratio / 4)
    t = np.asarray(state.temperatures)
    assert np.all(np.diff(t) > 0) and t[0] == pytest.approx(0.002)


def test_pt_reseeds_from_the_elite_when_the_run_stagnates():
    """restart_after = 4: the best comes at iteration 1, nothing beats it after, so
    after iterations 5 and 9 every replica is reset to the elite (the K lowest F seen,
    the start included once, best first)."""
    k, r = 3, 4
    pt = anneal.parallel_tempering(k, 1e-9, 0.1, restart_after=r, adapt_ladder=False)
    state = pt.init(START, 2.5, True)  # K copies of one start: the elite holds it once
    assert np.asarray(state.elite_values).tolist() == [2.5, np.inf, np.inf]
    seen = [(2.5, np.asarray(START))]
    keep = jnp.ones(k)
    tell = jax.jit(pt.tell_with_draws)
    for it in range(1, 2 * r + 2):
        props = jnp.stack([START + 0.01 * (10 * it + j) * FREE for j in range(k)])
        vals = jnp.array([2.0 + 0.1 * ((7 * it + 3 * j) % 11) for j in range(k)])
        if it > 1:
            vals = vals + 1.0  # the best (≥ 2.0) comes at iteration 1, nothing better after
        # accept every proposal (u = 0 at T ≈ 0 accepts only better ones: force with +inf)
        state = state._replace(values=jnp.full(k, jnp.inf))
        state, info = tell(keep * 0, jnp.ones(k - 1), state, props, vals, True)
        seen += [(float(v), np.asarray(d)) for v, d in zip(vals, props, strict=True)]
        reseed = it > 1 and (it - 1) % r == 0
        assert bool(info.reseeded) == reseed, it
        elite = sorted(seen, key=lambda t: t[0])[:k]  # stable: the older one wins a tie
        np.testing.assert_allclose(np.asarray(state.elite_values), [e[0] for e in elite])
        if reseed:
            np.testing.assert_allclose(np.asarray(state.values), [e[0] for e in elite])
            np.testing.assert_array_equal(
                np.asarray(state.designs), np.stack([e[1] for e in elite])
            )
            assert int(state.stale) == 0
        else:
            assert int(state.stale) == (it - 1) % r
    assert int(state.restarts) == 2
    assert float(state.best_value) == min(v for v, _ in seen) < 2.5


# ---------------------------------------------------------------- chains and restarts


def _crafted(state, it):
    """Chain 0 never improves, chain 1 improves every iteration, chain 2 only at
    iteration 3: proposals one step from the current designs, F relative to the
    current F (so the rule, not the objective, decides)."""
    props = state.designs + 0.01 * FREE
    cur = state.values
    delta = jnp.array([1.0, -1.0, -1.0 if it == 3 else 1.0])
    return props, cur + delta


def test_a_stagnating_chain_restarts_exactly_when_the_rule_says():
    r = 5
    ch = anneal.annealing_chains(3, 1e-9, 0.1, restart_after=r)  # T ≈ 0: only better moves
    designs = jnp.stack([START, START + 0.05 * FREE, START + 0.1 * FREE])
    tell = jax.jit(ch.tell_with_draws)
    state = ch.init(designs, jnp.array([10.0, 20.0, 30.0]), True)
    expected = {0: {5, 10, 15}, 1: set(), 2: {8, 13}}
    u = jnp.full(3, 0.5)
    for it in range(1, 16):
        props, vals = _crafted(state, it)
        state, info = tell(u, jnp.zeros((3, 4, 5)), state, props, vals, True)
        got = {c for c in range(3) if bool(info.restarted[c])}
        assert got == {c for c in range(3) if it in expected[c]}, it
        # warm start: the best current state among the other chains, here always chain 1
        # (F 20 − it; chain 0 at 10 until it takes chain 1's 15, chain 2 at 29 until 8)
        for c in got:
            np.testing.assert_array_equal(np.asarray(state.designs[c]), np.asarray(props[1]))
            assert float(state.values[c]) == float(vals[1]) == float(state.chain_best[c])
            assert int(state.stale[c]) == 0
    assert state.restarts.tolist() == [3, 0, 2]
    assert state.clock.tolist() == [15, 15, 15]  # restart_clock None: the clocks run on
    assert float(state.best_value) == float(jnp.min(state.chain_best))


def test_fresh_restart_and_clock_reset():
    ch = anneal.annealing_chains(2, 1e-9, 0.1, restart_after=2, restart_to="fresh",
                                 restart_clock=1)  # fmt: skip
    tell = jax.jit(ch.tell_with_draws)
    state = ch.init(START, 5.0, True)
    u_fresh = jnp.full((2, 4, 5), 0.25)
    for _ in range(2):
        state, info = tell(jnp.full(2, 0.5), u_fresh, state, state.designs + 0.01,
                           jnp.full(2, 6.0), True)  # fmt: skip
    assert info.restarted.tolist() == [True, True]
    want = np.where(mg.FREE, mg.LOWER + 0.25 * (mg.UPPER - mg.LOWER), np.asarray(START))
    np.testing.assert_allclose(np.asarray(state.designs[0]), want, rtol=1e-6)
    assert np.all(np.isinf(np.asarray(state.values)))  # the next finite proposal is taken
    assert state.clock.tolist() == [1, 1]  # min(2, restart_clock)
    state, info = tell(jnp.full(2, 0.99), u_fresh, state, state.designs + 0.01,
                       jnp.array([100.0, jnp.nan]), True)  # fmt: skip
    assert info.accepted.tolist() == [True, False]
    assert float(state.values[0]) == 100.0 and float(state.best_value) == 5.0


def test_chains_are_k_independent_sa_chains():
    """Without restarts chain k is the paper's SA on its own key: the same move, the
    same acceptance and the same schedule as ``simulated_annealing`` given the draws."""
    temp, step = (lambda c: 2.0 * 0.99**c), (lambda c: 0.1 * 0.995**c)
    ch = anneal.annealing_chains(3, temp, step)
    sa = anneal.simulated_annealing(temp, step)
    ask, tell = jax.jit(ch.ask), jax.jit(ch.tell_with_draws)
    sa_tell, move = jax.jit(sa.tell_with_draws), jax.jit(anneal.propose)
    s_ch = ch.init(START, quadratic(START), True)
    s_sa = sa.init(START, quadratic(START), True)
    key, accepted = jax.random.key(5), []
    for _ in range(12):
        key, ka, ku = jax.random.split(key, 3)
        x = ask(ka, s_ch)
        u = jax.random.uniform(ku, (3,))
        s_ch, info = tell(u, jnp.zeros((3, 4, 5)), s_ch, x, quadratic(x), True)
        x1 = move(jax.random.split(ka, 3)[1], s_sa.design, step(s_sa.count))
        np.testing.assert_allclose(np.asarray(x1), np.asarray(x[1]), rtol=1e-6)  # vmap: 1 ulp
        s_sa, i_sa = sa_tell(u[1], s_sa, x[1], quadratic(x[1]), True)
        assert bool(i_sa.accepted) == bool(info.accepted[1])
        np.testing.assert_array_equal(np.asarray(s_sa.design), np.asarray(s_ch.designs[1]))
        accepted.append(bool(i_sa.accepted))
        assert float(i_sa.temperature) == pytest.approx(float(info.temperatures[1]))
    assert any(accepted) and not all(accepted)


# ---------------------------------------------------------------- best of K


def _toy(designs):
    """An analytic stand-in for the robot, as ``search.run`` objectives are: 'walks'
    Y_d = 100 − 100·q (q the quadratic), feasible when q < 1 and b_2 ≥ its middle."""
    d = np.asarray(designs, np.float64)
    q = np.asarray(quadratic(jnp.asarray(d, jnp.float32)), np.float64)
    y = 100.0 - 100.0 * q
    ok = (q < 1.0) & (d[:, 1, 1] >= 18.0)
    out = {"y_d": y, "x_d": 0 * y, "r_d": 0 * y, "z_h": 0 * y + 215.9, "n_s": np.full(len(y), 240)}
    return search.Evaluation(np.where(ok, -y, -y + 30.0), ok, out)


CFG = {"replicas": 4, "t_start": 5.0, "t_end": 0.01, "step_start": 0.3, "step_end": 0.02,
       "restart_after": 6}  # fmt: skip


@pytest.mark.parametrize("method", BATCH)
def test_best_of_k_is_the_min_over_every_proposal(method):
    calls = []

    def objective(designs):
        ev = _toy(designs)
        calls.append(ev)
        return ev

    out = search.run(objective, START, method=method, iterations=30, seed=1, config=CFG)
    assert [len(ev.value) for ev in calls] == [1] + [4] * 30  # K proposals, one call each
    assert out["rollouts"] == 1 + 30 * 4 and out["replicas"] == 4 and out["method"] == method
    values = [np.asarray(ev.value, np.float32) for ev in calls]
    feas = [ev.feasible for ev in calls]
    best_feasible = min(float(v[f].min()) for v, f in zip(values, feas, strict=True) if f.any())
    assert out["best"]["feasible"]
    assert out["best"]["objective"] == pytest.approx(best_feasible, abs=1e-4)
    # the history: exactly the iterations at which the feasible minimum went down
    running, rows = np.inf, []
    for it, (v, f) in enumerate(zip(values, feas, strict=True)):
        m = float(np.min(np.where(f, v, np.inf)))
        if m < running:
            running = m
            rows.append((it, m))
    assert [(r["iteration"], r["objective"]) for r in out["history"]] == [
        (it, pytest.approx(m, abs=1e-4)) for it, m in rows
    ]
    assert out["history"][-1]["rollouts"] == 1 + 4 * rows[-1][0]
    # the best design is the proposal that scored it, and it is feasible
    assert _toy(np.asarray(out["best"]["design"])[None]).feasible[0]
    # every row carries the design that scored it (the last one: the best)
    for r in out["history"]:
        ev = _toy(np.asarray(r["design"])[None])
        assert ev.feasible[0] and float(ev.value[0]) == pytest.approx(r["objective"], abs=1e-4)
    assert out["history"][-1]["design"] == out["best"]["design"]


@pytest.mark.parametrize("method", ["chains", "pt", "cmaes"])
def test_kernel_bests_over_all_proposals(method):
    """In the kernel: best_value = min over every proposal; feasible_value = min over the
    feasible ones only (a better infeasible proposal never becomes the feasible best)."""
    k = 5
    cfg = dict(search.DEFAULTS, replicas=k, t_start=1.0, t_end=0.01, step_start=0.3,
               step_end=0.05)  # fmt: skip
    kern = search.make_annealer(method, 40, cfg)

    def objective(x):
        f = quadratic(x)
        return f, x[:, 1, 1] > 25.0  # the minimum (b_2 = 10.8) is not feasible

    state = kern.init(START, quadratic(START), False)
    state, info = _scan(kern, objective, state, 40, seed=3)
    v, ok = np.asarray(info.values), np.asarray(info.feasible)
    assert float(state.best_value) == v.min() < float(quadratic(START))
    assert float(state.feasible_value) == v[ok].min() > v.min()
    i = np.unravel_index(np.argmin(np.where(ok, v, np.inf)), v.shape)
    np.testing.assert_array_equal(np.asarray(state.feasible_design), np.asarray(info.proposals)[i])
    # new_best_feasible / best_proposal mark exactly the running feasible minima
    running = np.minimum.accumulate(np.where(ok, v, np.inf).min(axis=1))
    new = np.concatenate([[running[0] < np.inf], running[1:] < running[:-1]])
    assert np.asarray(info.new_best_feasible).tolist() == new.tolist()
    j = np.asarray(info.best_proposal)[new]
    np.testing.assert_array_equal(v[new, :][np.arange(new.sum()), j], running[new])


# ---------------------------------------------------------------- CMA-ES


def test_cmaes_finds_the_minimum_of_a_shifted_quadratic():
    es = anneal.cma_es(8, sigma=0.3)
    state = es.init(START, quadratic(START), True)
    state, info = _scan(es, lambda x: (quadratic(x), jnp.ones(8, bool)), state, 200, seed=0)
    assert float(state.best_value) < 1e-6  # from ≈ 1.3
    np.testing.assert_allclose(np.asarray(state.best_design), np.asarray(TARGET), atol=1e-2)
    assert float(state.sigma) < 0.01  # the step size shrank with the distance
    x = np.asarray(info.proposals)
    assert np.all(x >= mg.LOWER) and np.all(x <= mg.UPPER)  # reflected into the box
    np.testing.assert_array_equal(x[..., ~mg.FREE], np.broadcast_to(
        np.asarray(START)[~mg.FREE], x[..., ~mg.FREE].shape))  # fmt: skip


def test_cmaes_beats_random_search_on_a_rotated_ellipsoid():
    """Condition number 10^3, axes rotated: at an equal number of evaluations CMA-ES
    ends orders of magnitude below the best of uniform random samples."""
    n = 17
    rot = jnp.asarray(np.linalg.qr(np.random.default_rng(0).standard_normal((n, n)))[0],
                      jnp.float32)  # fmt: skip
    scale = jnp.asarray(10.0 ** (3.0 * np.arange(n) / (n - 1)), jnp.float32)

    def ellipsoid(x):
        z = ((x - TARGET) / WIDTH).reshape(x.shape[:-2] + (-1,))[..., np.flatnonzero(mg.FREE)]
        return jnp.sum(scale * (z @ rot.T) ** 2, axis=-1)

    lam, gens = 10, 300
    es = anneal.cma_es(lam, sigma=0.3)
    state = es.init(START, ellipsoid(START), True)
    state, _ = _scan(es, lambda x: (ellipsoid(x), jnp.ones(lam, bool)), state, gens, seed=1)
    u = jax.random.uniform(jax.random.key(2), (lam * gens, 4, 5))
    random_best = float(jnp.min(ellipsoid(LOWER + u * (UPPER - LOWER))))
    assert float(state.best_value) < 1e-3 * random_best


def test_cmaes_restart_rule():
    """The run's own best counts from its first generation; constant F after it: the
    restart comes after generation 1 + R, back to σ0, C = I, at the best design."""
    r = 3
    es = anneal.cma_es(4, sigma=0.2, restart_after=r)
    state = es.init(START, 10.0, True)
    ask, tell = jax.jit(es.ask), jax.jit(es.tell_with_draws)
    key = jax.random.key(0)
    for gen in range(1, 2 * r + 3):
        key, k = jax.random.split(key)
        x = ask(k, state)
        vals = jnp.array([3.0, 2.0, 4.0, 5.0]) if gen == 1 else jnp.full(4, 9.0)
        state, info = tell(jnp.full(17, 0.5), state, x, vals, True)
        if gen == 1:
            best = x[1]
        assert bool(info.restarted) == (gen in (1 + r, 2 + 2 * r)), gen
        if gen == 1 + r:
            assert float(state.sigma) == pytest.approx(0.2) and int(state.generation) == 0
            np.testing.assert_array_equal(np.asarray(state.cov), np.eye(17))
            assert math.isinf(float(state.run_best))
            want = ((best - LOWER) / WIDTH).ravel()[np.flatnonzero(mg.FREE)]
            np.testing.assert_allclose(np.asarray(state.mean), np.asarray(want), atol=1e-6)
    assert int(state.restarts) == 2 and float(state.best_value) == 2.0


# ---------------------------------------------------------------- NaN


def test_nan_is_never_accepted_nor_best_in_the_kernels():
    k = 4
    nan_vals = jnp.array([jnp.nan, 1.0, jnp.nan, 2.0])
    props = jnp.stack([START + 0.01 * i * FREE for i in range(k)])
    hot = dict(temperature=1e9, step_size=0.1)  # anything finite is accepted
    for kern, extra in [
        (anneal.annealing_chains(k, **hot, restart_after=1), (jnp.zeros((k, 4, 5)),)),
        (anneal.parallel_tempering(k, **hot, restart_after=1), (jnp.ones(k - 1),)),
    ]:
        state, tell = kern.init(START, 5.0, True), jax.jit(kern.tell_with_draws)
        s, info = tell(jnp.zeros(k), *extra, state, props, nan_vals, True)
        assert info.accepted.tolist() == [False, True, False, True]
        assert info.feasible.tolist() == [False, True, False, True]
        assert not np.any(np.isnan(np.asarray(s.values)))
        assert float(s.best_value) == 1.0 and float(s.feasible_value) == 1.0
        s, info = tell(jnp.zeros(k), *extra, state, props, jnp.full(k, jnp.nan), True)
        assert not np.any(np.asarray(info.accepted)) and not bool(info.new_best_feasible)
        assert float(s.best_value) == 5.0
        for leaf in jax.tree_util.tree_leaves(s):
            assert not np.any(np.isnan(np.asarray(leaf, np.float64)))
    # CMA-ES: a NaN candidate gets weight 0 (as +inf); all NaN: nothing but the counters moves
    es = anneal.cma_es(k, sigma=0.2)
    state, tell = es.init(START, 5.0, True), jax.jit(es.tell_with_draws)
    x = es.ask(jax.random.key(0), state)
    u = jnp.full(17, 0.5)
    with_nan, _ = tell(u, state, x, jnp.array([jnp.nan, jnp.nan, jnp.nan, 1.0]), True)
    with_inf, _ = tell(u, state, x, jnp.array([jnp.inf, jnp.inf, jnp.inf, 1.0]), True)
    for a, b in zip(jax.tree_util.tree_leaves(with_nan), jax.tree_util.tree_leaves(with_inf),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    all_nan, info = tell(u, state, x, jnp.full(k, jnp.nan), True)
    for name in ("mean", "sigma", "cov", "path_sigma", "path_c"):
        np.testing.assert_array_equal(np.asarray(getattr(all_nan, name)),
                                      np.asarray(getattr(state, name)))  # fmt: skip
    assert float(all_nan.best_value) == 5.0 and not bool(info.new_best_feasible)


def _nan_toy(designs):
    """NaN beyond a_2 = 3 (the rest as ``_toy``)."""
    ev = _toy(designs)
    bad = np.asarray(designs)[:, 1, 0] > 3.0
    return ev._replace(value=np.where(bad, np.nan, ev.value))


@pytest.mark.parametrize("method", BATCH)
def test_nan_never_reaches_the_state_or_the_results(method):
    seen = []
    out = search.run(_nan_toy, START, method=method, iterations=30, seed=0, config=CFG,
                     checkpoint=seen.append, checkpoint_every=1)  # fmt: skip
    assert len(seen) >= 30
    for snap in seen:
        for v in snap["state"].values():
            assert not np.any(np.isnan(np.asarray(v, np.float64)))
    assert out["best"]["design"][1][0] <= 3.0
    assert all(r["objective"] is not None for r in out["history"])
    assert "NaN" not in json.dumps(out)


# ---------------------------------------------------------------- determinism, resume


@pytest.fixture(scope="module")
def straight_runs():
    """Each batch method once, uninterrupted, seed 5, with its progress reports and its
    final snapshot (shared by the determinism and the SIGKILL tests)."""
    out = {}
    for m in BATCH:
        reports, snaps = [], []
        result = search.run(_toy, START, method=m, iterations=30, seed=5, config=CFG,
                            progress=reports.append, checkpoint=snaps.append,
                            checkpoint_every=30)  # fmt: skip
        out[m] = (result, reports, snaps[-1])
    return out


def test_same_seed_same_result_and_progress_fields(straight_runs):
    for method in BATCH:
        a, reports, final = straight_runs[method]
        b = search.run(_toy, START, method=method, iterations=30, seed=5, config=CFG)
        assert json.dumps(a) == json.dumps(b), method
        last = reports[-1]
        assert len(reports) == 30 and last.iteration == 30
        if method == "pt":
            assert 0.0 <= last.swap_acceptance <= 1.0
            assert last.swap_acceptance == pytest.approx(float(final["state"]["swap_rate"]))
            assert len(a["ladder"]) == 4 and a["ladder"] == sorted(a["ladder"])
            assert last.coldest_value == float(final["state"]["values"][0])
        else:
            assert last.swap_acceptance is None and "ladder" not in a
        if method in ("chains", "restarts"):
            assert last.coldest_value == float(np.min(final["state"]["values"]))
        assert (last.coldest_value is None) == (method == "cmaes")
        assert last.best_value <= (last.coldest_value or np.inf)
    # another seed, another run
    c = search.run(_toy, START, method="restarts", iterations=30, seed=6, config=CFG)
    assert json.dumps(c) != json.dumps(straight_runs["restarts"][0])
    # the restart rules fired in these runs (restart_after 6 of 30 iterations)
    for method in ("pt", "restarts", "cmaes"):
        assert np.sum(straight_runs[method][2]["state"]["restarts"]) > 0, method
    assert np.sum(straight_runs["chains"][2]["state"]["restarts"]) > 0  # given restart_after


#: the killed process: the four methods in threads, each checkpointing every 5
#: iterations; the objective blocks for good at iteration 11, so that the last
#: checkpoint is the one of iteration 10 and the kill comes mid-run
_CHILD = r"""
import sys, threading, time
sys.path.insert(0, sys.argv[1])
from mjx_gait import runtime, search
runtime.configure()  # the tests' compilation cache (conftest): the parent compiled these
from test_search_methods import BATCH, CFG, START, _toy

def go(method):
    calls = [0]
    def objective(designs):
        calls[0] += 1
        if calls[0] == 12:
            time.sleep(3600)
        return _toy(designs)
    path = f"{sys.argv[2]}/{method}.npz"
    search.run(objective, START, method=method, iterations=30, seed=5, config=CFG,
               checkpoint=lambda s: search.save_snapshot(path, s, {"config": CFG}),
               checkpoint_every=5)

threads = [threading.Thread(target=go, args=(m,), daemon=True) for m in BATCH]
for t in threads:
    t.start()
for t in threads:
    t.join()
"""


def test_sigkill_then_resume_equals_the_uninterrupted_run(tmp_path, straight_runs):
    here = os.path.dirname(os.path.abspath(__file__))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, here, str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        t0, ready = time.time(), set()
        while len(ready) < len(BATCH):
            assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
            assert time.time() - t0 < 120, "no checkpoints of iteration 10 appeared"
            for m in set(BATCH) - ready:
                path = tmp_path / f"{m}.npz"
                if path.exists() and ckpt.load(str(path))[0]["snapshot"]["iteration"] == 10:
                    ready.add(m)
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    for m in BATCH:
        meta, arrays = ckpt.load(str(tmp_path / f"{m}.npz"))  # what the kill left
        assert meta["snapshot"]["iteration"] == 10
        resumed = search.run(_toy, START, method=m, iterations=30, seed=5, config=CFG,
                             resume=search.snapshot_from(meta, arrays))  # fmt: skip
        assert json.dumps(resumed) == json.dumps(straight_runs[m][0]), m


def test_config_checks_and_method_defaults():
    assert search.METHODS == ("sa", "pt", "chains", "restarts", "cmaes")
    d = dict(search.DEFAULTS)
    # iterations=None: the method's default (the paper's 500 for sa, the batch budget else)
    assert search.resolve_iterations(dict(d, method="sa"))["iterations"] == 500
    assert search.resolve_iterations(dict(d, method="pt"))["iterations"] == search.BATCH_ITERATIONS
    assert search.resolve_iterations(dict(d, method="pt", iterations=7))["iterations"] == 7
    assert search.restart_after("chains", 100, d) == 0
    assert [search.restart_after(m, 100, d) for m in ("restarts", "pt", "cmaes")] == [25] * 3
    assert search.restart_after("restarts", 2, d) == 1
    assert search.restart_after("chains", 100, dict(d, restart_after=7)) == 7
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="restart_after"):
            search.restart_after("restarts", 100, dict(d, restart_after=bad))
    with pytest.raises(ValueError, match="restart_to"):
        search.make_annealer("restarts", 10, dict(d, restart_to="random"))
    with pytest.raises(ValueError, match="target_swap"):
        search.make_annealer("pt", 10, dict(d, target_swap=1.5))
    with pytest.raises(ValueError, match="at least 2 replicas"):
        search.make_annealer("pt", 10, dict(d, replicas=1))
    with pytest.raises(ValueError, match="unknown method"):
        search.make_annealer("ga", 10, d)
    for m in ("restarts", "cmaes"):  # K = 1 is allowed for these (chains: restarts' kernel)
        out = search.run(_toy, START, method=m, iterations=3,
                         config=dict(CFG, replicas=1, restart_after=1))  # fmt: skip
        assert out["rollouts"] == 4 and out["replicas"] == 1


def test_the_command_writes_method_replicas_and_ladder(tmp_path, monkeypatch):
    """``python -m mjx_gait.sa --method pt`` in this process with the analytic objective
    in place of the robot (no MJX): results.json records the method, K and the ladder."""
    from mjx_gait import objective
    from mjx_gait.cli import sa

    monkeypatch.setattr(sa, "start_evaluator", lambda model, meta, engine: (None, {}))
    monkeypatch.setattr(objective, "deterministic_objective", lambda *a, **k: _toy)
    out = tmp_path / "pt"
    rc = sa.main(["--method", "pt", "--replicas", "4", "--iterations", "3", "--no-progress",
                  "--no-figures", "--extra-rounds", "0", "--out", str(out)])  # fmt: skip
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    assert (doc["method"], doc["replicas"], doc["rollouts"]) == ("pt", 4, 1 + 3 * 4)
    assert doc["config"]["method"] == "pt" and len(doc["ladder"]) == 4
    assert doc["ladder"] == sorted(doc["ladder"])
    # the coldest is T of the last iteration: 50 held for 1, then decaying to 0.2 over 2
    assert doc["ladder"][0] == pytest.approx(50.0 * (0.2 / 50.0) ** 0.5, rel=1e-5)


# ---------------------------------------------------------------- floor renewal (every method)


class _Staged:
    """An analytic objective with a floor schedule, as robust's ``SampledObjective``:
    stage 0 is ``_toy``; from iteration ``every + 1`` on (stage 1) every Y_d is 50 mm
    lower, and a design is feasible only if ``keep`` and it was feasible at stage 0
    (keep=True: the incumbent survives and no new proposal can be feasible; keep=False:
    nothing is feasible on the new floors)."""

    def __init__(self, every: int, keep: bool):
        self.every, self.keep, self.stage, self.seen = every, keep, None, []

    def stage_of(self, it: int) -> int:
        return 0 if it <= 0 else (int(it) - 1) // self.every

    def renew(self, stage: int) -> None:
        self.stage = stage

    def __call__(self, designs):
        d = np.asarray(designs, np.float64)
        ev = _toy(d)
        if self.stage == 0:
            self.seen += [x for x, ok in zip(d, ev.feasible, strict=True) if ok]
            return ev
        y = ev.outcome["y_d"] - 50.0
        seen = np.asarray(self.seen).reshape(-1, 4, 5)
        ok = np.array([self.keep and bool(np.any(np.max(np.abs(seen - x), axis=(1, 2)) < 1e-4))
                       for x in d])  # fmt: skip
        out = dict(ev.outcome, y_d=y)
        return search.Evaluation(np.where(ok, -y, -y + 30.0), ok, out)


#: a design feasible for ``_toy`` (q < 1, b_2 >= 18): every run has an incumbent at once
FEASIBLE_START = np.asarray(TARGET).copy()
FEASIBLE_START[1, 1] = 20.0


@pytest.mark.parametrize("method", search.METHODS)
def test_a_renewal_reports_the_incumbent_on_the_new_floors_or_drops_it(method):
    """The reported best's outcome and F come from the same (the last) floors: a surviving
    incumbent carries its new outcome; one that fails the new set is dropped (an event row),
    and the run then reports no feasible design.  Every method, cmaes included (before:
    cmaes refused; the others reported the stale incumbent as feasible, old outcome)."""
    for keep in (True, False):
        f = _Staged(every=10, keep=keep)
        out = search.run(f, FEASIBLE_START, method=method, iterations=14, seed=3, config=CFG)
        assert out["history"][0]["iteration"] == 0  # the start: feasible on the first floors
        b = out["best"]
        again = f(np.asarray(b["design"])[None])  # on the last floors
        assert b["outcome"]["y_d"] == pytest.approx(float(again.outcome["y_d"][0]), abs=1e-3)
        assert b["objective"] == pytest.approx(float(again.value[0]), abs=1e-3)
        events = [r for r in out["history"] if r.get("event")]
        assert b["feasible"] is keep and bool(again.feasible[0]) is keep, (method, keep)
        # the best by F of the set that ended (the final selection's candidate), with its F
        # there: one renewal, before iteration 11
        (sb,) = out["stage_bests"]
        assert sb["iteration"] == 10
        f0 = float(_toy(np.asarray(sb["design"])[None]).value[0])
        assert sb["objective"] == pytest.approx(f0, abs=1e-3)
        if keep:
            assert not events
        else:
            assert [r["iteration"] for r in events] == [11], method
            assert "incumbent dropped" in search.format_history(out["history"])
            assert all(r["iteration"] <= 10 for r in out["history"] if not r.get("event"))
        assert out["rollouts"] == 1 + 14 * out["replicas"] + (
            3 if method == "sa" else 2 * out["replicas"] if method in BATCH[:3] else 4
        )


# ---------------------------------------------------------------- run_until_feasible

#: moves so small that a run stays within 0.1 % of each bound's width of its start
TINY = dict(CFG, step_start=1e-4, step_end=1e-4, restart_to="best")


def _far(designs):
    """Feasible only 10 % of a bound's width or more away from START in some free entry
    (Y_d = 100 × that distance): a run of TINY moves from START can never be feasible."""
    d = np.asarray(designs, np.float64)
    dist = np.max(np.where(mg.FREE, np.abs(d - np.asarray(START)) / np.asarray(WIDTH), 0.0),
                  axis=(1, 2))  # fmt: skip
    ok = dist > 0.1
    y = 100.0 * dist
    out = {"y_d": y, "x_d": 0 * y, "r_d": 0 * y, "z_h": 0 * y + 215.9, "n_s": np.full(len(y), 240)}
    return search.Evaluation(np.where(ok, -y, -y + 30.0), ok, out)


@pytest.mark.parametrize("method", ["sa", "restarts"])
def test_a_run_without_a_walker_goes_on_with_fresh_rounds(method):
    kw = dict(method=method, iterations=8, seed=4, config=TINY, extra_start="fresh")
    main = search.run(_far, START, method=method, iterations=8, seed=4, config=TINY)
    assert not main["best"]["feasible"]  # the first round cannot find one
    said = []
    out = search.run_until_feasible(_far, START, extra_rounds=3, announce=said.append, **kw)
    x = out["extension"]
    k = 1 if method == "sa" else 4
    per_round = 1 + 8 * k
    assert out["best"]["feasible"] and x["found"] and x["rounds"] == 1
    assert x["iterations"] == 8 and x["rollouts"] == per_round
    assert out["rollouts"] == 2 * per_round and x["budget_rounds"] == 3
    assert x["seeds"] == [search.round_seed(4, 1)] and x["start"] == "fresh"
    rows = [r for r in out["history"] if not r.get("event")]
    assert rows and all(r["round"] == 1 and 8 <= r["iteration"] <= 16 for r in rows)
    assert out["best"]["round"] == 1 and 8 <= out["best"]["iteration"] <= 16
    assert _far(np.asarray(out["best"]["design"])[None]).feasible[0]
    assert len(said) == 2 and "no feasible design after 8 iterations" in said[0]
    # the same call, the same result; no budget: the empty first round, recorded
    again = search.run_until_feasible(_far, START, extra_rounds=3, **kw)
    assert json.dumps(again) == json.dumps(out)
    none = search.run_until_feasible(_far, START, extra_rounds=0, **kw)
    assert not none["best"]["feasible"] and none["extension"]["rounds"] == 0
    assert none["best"] == main["best"]


def test_an_extension_that_finds_nothing_stops_at_its_budget_and_a_found_run_has_none():
    def never(designs):
        ev = _far(designs)
        return search.Evaluation(ev.value + 30.0, np.zeros(len(ev.value), bool), ev.outcome)

    out = search.run_until_feasible(never, START, method="restarts", iterations=5, seed=1,
                                    config=TINY, extra_rounds=2, extra_start="fresh")  # fmt: skip
    x = out["extension"]
    assert not out["best"]["feasible"] and not x["found"]
    assert x["rounds"] == 2 and x["iterations"] == 10 and out["rollouts"] == 3 * (1 + 5 * 4)
    assert len(x["seeds"]) == 2 and x["seeds"][0] != x["seeds"][1]
    found = search.run_until_feasible(_toy, FEASIBLE_START, method="restarts", iterations=5,
                                      seed=1, config=CFG)  # fmt: skip
    plain = search.run(_toy, FEASIBLE_START, method="restarts", iterations=5, seed=1, config=CFG)
    assert found["best"]["feasible"] and found["extension"]["rounds"] == 0
    assert {k: v for k, v in found.items() if k != "extension"} == plain
    with pytest.raises(ValueError, match="extra_start"):
        search.run_until_feasible(_toy, START, config=CFG, extra_start="random")


def test_resume_inside_an_extra_round_equals_the_uninterrupted_run(tmp_path):
    kw = dict(method="restarts", iterations=8, seed=4, config=TINY, extra_rounds=2,
              extra_start="fresh", checkpoint_every=3)  # fmt: skip
    snaps = []
    straight = search.run_until_feasible(_far, START, checkpoint=snaps.append, **kw)
    inside = [s for s in snaps if s.get("extension") and s["iteration"] == 6]
    assert len(inside) == 1 and inside[0]["extension"]["round"] == 1
    path = str(tmp_path / "c.npz")  # through the file, as the command does
    ckpt.save_snapshot(path, inside[0], {"config": TINY})
    resumed = search.run_until_feasible(_far, START, resume=ckpt.snapshot_from(*ckpt.load(path)),
                                        **kw)  # fmt: skip
    assert json.dumps(resumed) == json.dumps(straight)
    assert straight["extension"]["rounds"] == 1


# ---------------------------------------------------------------- layers and tables


def test_the_loop_layers_import_no_jax_and_the_objective_runs_in_numpy():
    code = ("import sys; import mjx_gait.objective, mjx_gait.search, mjx_gait.tables, "
            "mjx_gait.checkpoint, mjx_gait.progress, mjx_gait.settings; "
            "print(sorted(m for m in ('jax', 'mjx_gait.anneal', 'mjx_gait.rollout') "
            "if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
    from mjx_gait import objective as obj
    from mjx_gait.outcome import Outcome

    o = Outcome(*(np.array(v) for v in ([100.0, 50.0, np.nan], [0.0, 40.0, 0.0],
                                        [1.0, 1.0, 1.0], [215.0, 215.0, 215.0])),
                n_s=np.array([240, 240, 100]))  # fmt: skip
    f, ok = obj.objective(o), obj.feasible(o)
    assert isinstance(f, np.ndarray) and f.tolist() == [-100.0, -40.0, np.inf]
    assert ok.tolist() == [True, False, False]
    jf = obj.objective(Outcome(*(jnp.asarray(v) for v in o[:5])))
    assert isinstance(jf, jax.Array) and np.asarray(jf).tolist() == f.tolist()
    assert search.Evaluation is obj.Evaluation and search.DEFAULTS == {
        **search.ALGORITHM_DEFAULTS,
        **settings.RUN_DEFAULTS,
    }
    assert tuple(anneal.METHODS) == search.METHODS


def test_one_table_formatter_gives_tab3_and_the_robust_tables():
    from mjx_gait import robust, tables

    rows = [{"iteration": 3, "y_d": 412.34, "x_d": -1.25, "r_d": 0.5, "z_h": 210.0, "n_s": 240,
             "sigma_y_d": 1.5, "sigma_x_d": 0.25, "sigma_r_d": 0.125}]  # fmt: skip
    text = tables.format_table("Robust feasible results (Tab. 5 and Tab. 6)",
                               tables.ROBUST_COLUMNS, rows,
                               empty="(no robust feasible design found)")  # fmt: skip
    assert text == robust.format_robust_history(rows)
    assert tables.format_table("Robust feasible results (Tab. 5 and Tab. 6)",
                               tables.ROBUST_COLUMNS, [], empty="(no robust feasible design found)"
                               ) == robust.format_robust_history([])  # fmt: skip
    tab3 = search.format_history(rows).splitlines()
    assert tab3[1].split() == ["Run", "Y_d", "X_d", "R_d", "Z_h", "N_s", "Feasibility"]
    assert tab3[2] == "    3    412.3     -1.2     0.5   210.0  240  Feasible"
    # an event row (no outputs) and a row with a missing output do not break it
    odd = [{"iteration": 11, "event": "incumbent dropped"}, {"iteration": 12, "y_d": None}]
    assert search.format_history(odd).splitlines()[2:] == [
        "   11  incumbent dropped",
        "   12        -        -       -       -    -  Feasible",
    ]


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_a_seed_that_is_not_a_whole_number_from_zero_is_refused_before_any_evaluation(seed):
    """A negative seed used to run the whole deterministic stage and then stop in numpy's
    ``SeedSequence`` (extra rounds, floor sets); ``search.run`` and the robust config refuse
    it first, in one line."""
    from mjx_gait import robust, search

    def objective(designs):
        raise AssertionError("evaluated before the seed was checked")

    with pytest.raises(ValueError, match="seed must be a whole number >= 0"):
        search.run(objective, mg.PRESETS["paper-initial"], iterations=2, seed=seed)
    with pytest.raises(ValueError, match="seed must be a whole number >= 0"):
        robust.config(seed=seed)
    assert robust.config(seed=0)["seed"] == 0
