"""Simulated annealing and parallel tempering over bounded gait designs (docs/annealing.md).

Kernels in the optax/blackjax/evosax style: a factory closes over the
hyperparameters and returns pure functions; the state is a small NamedTuple;
the PRNG key comes first; per-step diagnostics are returned in an ``info``
tuple, not carried.  Evaluation sits between ``ask`` and ``tell`` so any
batched objective plugs in (the MJX evaluator, an analytic test function)::

    sa = simulated_annealing(temperature=optax.exponential_decay(20., 500, 0.01),
                             step_size=optax.exponential_decay(.1, 500, 0.2))
    state = sa.init(x0, f0, feasible0)
    for i in range(500):
        key, k1, k2 = jax.random.split(key, 3)
        x = sa.ask(k1, state)                      # (4, 5) proposal
        f, ok = objective(x)                       # your evaluation
        state, info = sa.tell(k2, state, x, f, ok)

``step(key, state, objective)`` chains the three for an objective that is
itself a pure JAX function.

Moves (Eqs. 23–26): every free coefficient takes a Gaussian step of
``step_size × (upper − lower)``, reflected back into the box at the bounds (then
clipped against rounding); the fixed entries b_1, d_1, e_1 never move.  A NaN
objective is treated as +inf, so it is never accepted and never becomes a best.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_gait.gait import FREE, LOWER, UPPER

Schedule = Callable[[jax.Array], jax.Array]


def _as_schedule(v) -> Schedule:
    return v if callable(v) else (lambda count: jnp.asarray(v, jnp.float32))


def reflect(x, lower, upper):
    """Reflect ``x`` into [lower, upper] (coordinate-wise; a zero-width box pins x)."""
    width = upper - lower
    safe = jnp.where(width > 0, width, 1.0)
    y = jnp.mod(x - lower, 2 * safe)
    y = jnp.where(y > safe, 2 * safe - y, y)
    return jnp.clip(jnp.where(width > 0, lower + y, lower), lower, upper)


def propose(key, design, step_size, lower=LOWER, upper=UPPER, free=FREE, move_prob=1.0):
    """A Gaussian move of the free entries, reflected into the bounds.

    Each free entry moves with probability ``move_prob`` (at least one always
    moves), by ``step_size × (upper − lower) × N(0, 1)``.
    """
    lower, upper = jnp.asarray(lower, design.dtype), jnp.asarray(upper, design.dtype)
    free = jnp.asarray(free)
    k_noise, k_mask, k_pick = jax.random.split(key, 3)
    noise = jax.random.normal(k_noise, design.shape, design.dtype)
    chosen = free & (jax.random.uniform(k_mask, design.shape) < move_prob)
    # guarantee one moving entry: a uniformly chosen free one
    scores = jnp.where(free, jax.random.uniform(k_pick, design.shape), -1.0)
    one = scores == jnp.max(scores)
    chosen = jnp.where(jnp.any(chosen), chosen, one)
    moved = design + step_size * (upper - lower) * noise
    return jnp.where(chosen, reflect(moved, lower, upper), design)


def metropolis(u, delta, temperature):
    """Accept a move that changes F by ``delta`` at ``temperature`` given u ~ U(0, 1).

    Accepts when delta ≤ 0 or u < exp(−delta / T); a NaN or +inf delta is rejected.
    """
    delta = jnp.where(jnp.isnan(delta), jnp.inf, delta)
    return (delta <= 0) | (u < jnp.exp(-delta / temperature))


def _clean(value):
    return jnp.where(jnp.isnan(value), jnp.inf, value)


class SAState(NamedTuple):
    """State of simulated annealing."""

    design: jax.Array  # (4, 5) current design [deg]
    value: jax.Array  # () objective F of the current design
    best_design: jax.Array  # (4, 5) lowest F seen
    best_value: jax.Array  # ()
    feasible_design: jax.Array  # (4, 5) lowest F among feasible designs seen
    feasible_value: jax.Array  # () +inf until a feasible design appears
    count: jax.Array  # () int32, iterations done


class SAInfo(NamedTuple):
    """What one iteration did (not carried)."""

    proposal: jax.Array  # (4, 5)
    value: jax.Array  # () F of the proposal
    feasible: jax.Array  # () bool
    accepted: jax.Array  # () bool
    new_best_feasible: jax.Array  # () bool: the proposal is the new best feasible design
    temperature: jax.Array  # ()
    step_size: jax.Array  # ()


class Annealer(NamedTuple):
    init: Callable
    ask: Callable
    tell: Callable
    tell_with_draws: Callable
    step: Callable


def _chain(ask, tell):
    def step(key, state, objective):
        """ask → ``objective(proposal) -> (F, feasible)`` → tell (a pure JAX objective)."""
        k1, k2 = jax.random.split(key)
        x = ask(k1, state)
        f, ok = objective(x)
        return tell(k2, state, x, f, ok)

    return step


def _update_bests(state_best, state_best_v, feas_d, feas_v, x, f, ok):
    better = f < state_best_v
    best_d = jnp.where(better[..., None, None], x, state_best)
    best_v = jnp.where(better, f, state_best_v)
    new_feas = ok & (f < feas_v)
    feas_d = jnp.where(new_feas[..., None, None], x, feas_d)
    feas_v = jnp.where(new_feas, f, feas_v)
    return best_d, best_v, feas_d, feas_v, new_feas


def simulated_annealing(
    temperature: Schedule | float,
    step_size: Schedule | float,
    lower=LOWER,
    upper=UPPER,
    free=FREE,
    move_prob: float = 1.0,
) -> Annealer:
    """The paper's SA: one proposal per iteration, Metropolis acceptance.

    Args:
      temperature: schedule (a function of the iteration count, e.g. an optax
        schedule) or constant, in objective units.
      step_size: schedule or constant, as a fraction of each bound's width.
      lower, upper, free: (4, 5) bounds and free-entry mask (Eqs. 23–26).
      move_prob: probability that each free entry moves in a proposal.
    """
    temp_fn, step_fn = _as_schedule(temperature), _as_schedule(step_size)
    lower, upper, free = np.asarray(lower), np.asarray(upper), np.asarray(free)

    def init(design, value, feasible) -> SAState:
        design = jnp.asarray(design, jnp.float32)
        value = _clean(jnp.asarray(value, jnp.float32))
        feasible = jnp.asarray(feasible, bool)
        return SAState(
            design=design,
            value=value,
            best_design=design,
            best_value=value,
            feasible_design=design,
            feasible_value=jnp.where(feasible, value, jnp.inf),
            count=jnp.zeros((), jnp.int32),
        )

    def ask(key, state: SAState):
        return propose(key, state.design, step_fn(state.count), lower, upper, free, move_prob)

    def tell_with_draws(u, state: SAState, proposal, value, feasible):
        """``tell`` with the uniform draw given (deterministic stand-in for tests)."""
        f = _clean(jnp.asarray(value, state.value.dtype))
        ok = jnp.asarray(feasible, bool) & jnp.isfinite(f)
        t = temp_fn(state.count)
        accept = metropolis(u, f - state.value, t)
        design = jnp.where(accept, proposal, state.design)
        cur = jnp.where(accept, f, state.value)
        best_d, best_v, feas_d, feas_v, new_feas = _update_bests(
            state.best_design, state.best_value, state.feasible_design, state.feasible_value,
            proposal, f, ok,
        )  # fmt: skip
        new = SAState(design, cur, best_d, best_v, feas_d, feas_v, state.count + 1)
        info = SAInfo(proposal, f, ok, accept, new_feas, t, step_fn(state.count))
        return new, info

    def tell(key, state, proposal, value, feasible):
        return tell_with_draws(jax.random.uniform(key), state, proposal, value, feasible)

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell))


class PTState(NamedTuple):
    """State of parallel tempering: K replicas on a temperature ladder."""

    designs: jax.Array  # (K, 4, 5) current design of each replica
    values: jax.Array  # (K,)
    best_design: jax.Array  # (4, 5) over all replicas and iterations
    best_value: jax.Array  # ()
    feasible_design: jax.Array  # (4, 5)
    feasible_value: jax.Array  # ()
    count: jax.Array  # () int32


class PTInfo(NamedTuple):
    proposals: jax.Array  # (K, 4, 5)
    values: jax.Array  # (K,)
    feasible: jax.Array  # (K,) bool
    accepted: jax.Array  # (K,) bool
    swapped: jax.Array  # (K − 1,) bool: pair (k, k+1) exchanged designs
    new_best_feasible: jax.Array  # () bool
    best_proposal: jax.Array  # () int32: the proposal that became the new best feasible
    temperatures: jax.Array  # (K,)


def swap_probability(beta_i, beta_j, f_i, f_j):
    """Replica-exchange acceptance for minimisation with weights exp(−F/T):
    min(1, exp((β_i − β_j)(F_i − F_j))), β = 1/T."""
    x = (beta_i - beta_j) * (f_i - f_j)
    x = jnp.where(jnp.isnan(x), -jnp.inf, x)
    return jnp.minimum(1.0, jnp.exp(jnp.minimum(x, 0.0)))


def parallel_tempering(
    n_replicas: int,
    temperature: Schedule | float,
    step_size: Schedule | float,
    ladder_ratio: float = 10.0,
    lower=LOWER,
    upper=UPPER,
    free=FREE,
    move_prob: float = 1.0,
) -> Annealer:
    """K replicas at T_k = T(t) · ratio^(k/(K−1)); the K proposals of an iteration
    are one batched evaluation; neighbours swap by the replica-exchange rule
    (even pairs on even iterations, odd pairs on odd ones).

    Hotter replicas also take proportionally larger steps (step_size · √(T_k/T_0)).
    """
    k = int(n_replicas)
    if k < 2:
        raise ValueError(f"parallel tempering needs at least 2 replicas, got {n_replicas}")
    temp_fn, step_fn = _as_schedule(temperature), _as_schedule(step_size)
    ladder = jnp.asarray(ladder_ratio ** (np.arange(k) / (k - 1)), jnp.float32)
    lower, upper, free = np.asarray(lower), np.asarray(upper), np.asarray(free)

    def temps(count):
        return temp_fn(count) * ladder

    def init(designs, values, feasible) -> PTState:
        designs = jnp.asarray(designs, jnp.float32)
        if designs.ndim == 2:
            designs = jnp.broadcast_to(designs, (k,) + designs.shape)
        values = _clean(jnp.broadcast_to(jnp.asarray(values, jnp.float32), (k,)))
        feasible = jnp.broadcast_to(jnp.asarray(feasible, bool), (k,))
        i = jnp.argmin(values)
        fv = jnp.where(feasible, values, jnp.inf)
        j = jnp.argmin(fv)
        return PTState(
            designs, values, designs[i], values[i], designs[j], fv[j], jnp.zeros((), jnp.int32)
        )

    def ask(key, state: PTState):
        steps = step_fn(state.count) * jnp.sqrt(ladder)
        keys = jax.random.split(key, k)
        return jax.vmap(lambda kk, d, s: propose(kk, d, s, lower, upper, free, move_prob))(
            keys, state.designs, steps
        )

    def tell_with_draws(u_accept, u_swap, state: PTState, proposals, values, feasible):
        f = _clean(jnp.asarray(values, state.values.dtype))
        ok = jnp.asarray(feasible, bool) & jnp.isfinite(f)
        t = temps(state.count)
        accept = metropolis(u_accept, f - state.values, t)
        designs = jnp.where(accept[:, None, None], proposals, state.designs)
        cur = jnp.where(accept, f, state.values)
        # replica exchange between neighbours (k, k+1) of this iteration's parity
        beta = 1.0 / t
        p = swap_probability(beta[:-1], beta[1:], cur[:-1], cur[1:])
        parity = state.count % 2
        pair = (jnp.arange(k - 1) % 2) == parity
        swap = pair & (u_swap < p)
        perm = jnp.arange(k)
        perm = jnp.where(jnp.concatenate([swap, jnp.array([False])]), perm + 1, perm)
        perm = jnp.where(jnp.concatenate([jnp.array([False]), swap]), perm - 1, perm)
        designs, cur = designs[perm], cur[perm]
        # bests over this iteration's proposals
        i = jnp.argmin(f)
        fv = jnp.where(ok, f, jnp.inf)
        j = jnp.argmin(fv)
        better = f[i] < state.best_value
        new_feas = fv[j] < state.feasible_value
        new = PTState(
            designs,
            cur,
            jnp.where(better, proposals[i], state.best_design),
            jnp.where(better, f[i], state.best_value),
            jnp.where(new_feas, proposals[j], state.feasible_design),
            jnp.where(new_feas, fv[j], state.feasible_value),
            state.count + 1,
        )
        info = PTInfo(proposals, f, ok, accept, swap, new_feas, j.astype(jnp.int32), t)
        return new, info

    def tell(key, state, proposals, values, feasible):
        k1, k2 = jax.random.split(key)
        return tell_with_draws(
            jax.random.uniform(k1, (k,)), jax.random.uniform(k2, (k - 1,)), state, proposals,
            values, feasible,
        )  # fmt: skip

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell))
