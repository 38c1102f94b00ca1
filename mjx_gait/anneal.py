"""Simulated annealing, parallel tempering, K annealing chains and CMA-ES over bounded
gait designs (docs/annealing.md).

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


class Bests(NamedTuple):
    """The part of every kernel's state that the host loop reads: the run's bests."""

    best_design: jax.Array  # (4, 5) lowest F seen [deg]
    best_value: jax.Array  # ()
    feasible_design: jax.Array  # (4, 5) lowest F among feasible designs seen
    feasible_value: jax.Array  # () +inf until a feasible design appears


def _with_bests(cls):
    """``state.best_value`` etc. read ``state.bests`` (the fields of ``Bests``)."""
    for name in Bests._fields:
        setattr(cls, name, property(lambda self, n=name: getattr(self.bests, n)))
    return cls


@_with_bests
class SAState(NamedTuple):
    """State of simulated annealing."""

    design: jax.Array  # (4, 5) current design [deg]
    value: jax.Array  # () objective F of the current design
    bests: Bests  # the run's bests (common to every kernel)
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
    best_proposal: jax.Array  # () int32: always 0 (one proposal), as in the batch kernels


class Annealer(NamedTuple):
    """A kernel.  Every kernel has the same shape: ``init(design(s), F, feasible)``;
    ``ask(key, state)``; ``tell(key, state, proposals, F, feasible)`` (sa takes one
    (4, 5) proposal or a batch of one); a ``bests`` field in its state (``Bests``);
    ``current(state)`` -> (W, 4, 5) the designs it holds (sa: its design; chains, pt: the
    K current designs; cmaes: the mean); ``rescore(state, values (W,), bests)`` -> the
    state with those designs' F and the bests replaced (after the objective changed, e.g.
    a floor renewal); ``diagnostics(state)`` -> dict of floats for a progress display
    (``coldest_value``, ``swap_acceptance``; pt: ``ladder``)."""

    init: Callable
    ask: Callable
    tell: Callable
    tell_with_draws: Callable
    step: Callable
    current: Callable
    rescore: Callable
    diagnostics: Callable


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
            bests=Bests(design, value, design, jnp.where(feasible, value, jnp.inf)),
            count=jnp.zeros((), jnp.int32),
        )

    def ask(key, state: SAState):
        return propose(key, state.design, step_fn(state.count), lower, upper, free, move_prob)

    def tell_with_draws(u, state: SAState, proposal, value, feasible):
        """``tell`` with the uniform draw given (deterministic stand-in for tests);
        ``proposal`` (4, 5) or a batch of one (1, 4, 5) with F and feasible of shape (1,)."""
        proposal = jnp.asarray(proposal)
        if proposal.ndim == 3:
            proposal = proposal[0]
        f = _clean(jnp.reshape(jnp.asarray(value, state.value.dtype), ()))
        ok = jnp.reshape(jnp.asarray(feasible, bool), ()) & jnp.isfinite(f)
        t = temp_fn(state.count)
        accept = metropolis(u, f - state.value, t)
        design = jnp.where(accept, proposal, state.design)
        cur = jnp.where(accept, f, state.value)
        best_d, best_v, feas_d, feas_v, new_feas = _update_bests(
            state.best_design, state.best_value, state.feasible_design, state.feasible_value,
            proposal, f, ok,
        )  # fmt: skip
        new = SAState(design, cur, Bests(best_d, best_v, feas_d, feas_v), state.count + 1)
        info = SAInfo(
            proposal, f, ok, accept, new_feas, t, step_fn(state.count), jnp.zeros((), jnp.int32)
        )
        return new, info

    def tell(key, state, proposal, value, feasible):
        return tell_with_draws(jax.random.uniform(key), state, proposal, value, feasible)

    def rescore(state: SAState, values, bests: Bests) -> SAState:
        v = _clean(jnp.reshape(jnp.asarray(values, state.value.dtype), ()))
        return state._replace(value=v, bests=_as_bests(bests))

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell),
                    lambda state: state.design[None], rescore, lambda state: {})  # fmt: skip


# ------------------------------------------------------------ batch kernels: shared parts


def _broadcast_start(k, designs, values, feasible):
    """K copies of a start (a (4, 5) design) or K given starts, values cleaned."""
    designs = jnp.asarray(designs, jnp.float32)
    if designs.ndim == 2:
        designs = jnp.broadcast_to(designs, (k,) + designs.shape)
    values = _clean(jnp.broadcast_to(jnp.asarray(values, jnp.float32), (k,)))
    feasible = jnp.broadcast_to(jnp.asarray(feasible, bool), (k,))
    return designs, values, feasible


def _start_bests(designs, values, feasible) -> Bests:
    """The ``Bests`` of K starts."""
    i = jnp.argmin(values)
    fv = jnp.where(feasible, values, jnp.inf)
    j = jnp.argmin(fv)
    return Bests(designs[i], values[i], designs[j], fv[j])


def _as_bests(b) -> Bests:
    """``Bests`` of float32 JAX arrays (what ``rescore`` is given, e.g. numpy)."""
    return Bests(*(jnp.asarray(v, jnp.float32) for v in b))


def _batch_bests(state, proposals, f, ok):
    """The run's bests after a batch of K proposals with values ``f`` (NaN already +inf)
    and feasibility ``ok``: the new ``Bests``, whether a proposal is the new best feasible
    design, and which one (its index; meaningful when it is)."""
    i = jnp.argmin(f)
    fv = jnp.where(ok, f, jnp.inf)
    j = jnp.argmin(fv)
    better = f[i] < state.best_value
    new_feas = fv[j] < state.feasible_value
    bests = Bests(
        best_design=jnp.where(better, proposals[i], state.best_design),
        best_value=jnp.where(better, f[i], state.best_value),
        feasible_design=jnp.where(new_feas, proposals[j], state.feasible_design),
        feasible_value=jnp.where(new_feas, fv[j], state.feasible_value),
    )
    return bests, new_feas, j.astype(jnp.int32)


def _clean_batch(values, feasible, dtype):
    f = _clean(jnp.asarray(values, dtype))
    return f, jnp.asarray(feasible, bool) & jnp.isfinite(f)


def _check_restart(restart_after, restart_to=None):
    r = int(restart_after)
    if r < 0:
        raise ValueError(f"restart_after must be >= 0 (0: never), got {restart_after}")
    if restart_to is not None and restart_to not in RESTART_TO:
        raise ValueError(f"restart_to must be one of {', '.join(RESTART_TO)}, got {restart_to!r}")
    return r


#: where a restarted chain (or CMA-ES run) starts again: ``"best"`` a warm start from
#: the best current state among the other chains (CMA-ES: the best design seen),
#: ``"fresh"`` a uniform draw over the box (fixed entries kept)
RESTART_TO = ("best", "fresh")


def _fresh(u, design, lower, upper, free):
    """A uniform draw over the box from ``u`` ~ U(0, 1) (same shape), fixed entries kept."""
    return jnp.where(free, jnp.clip(lower + u * (upper - lower), lower, upper), design)


# ------------------------------------------------------------ K independent chains


@_with_bests
class ChainsState(NamedTuple):
    """State of K independent SA chains (``annealing_chains``)."""

    designs: jax.Array  # (K, 4, 5) current design of each chain
    values: jax.Array  # (K,) F of the current designs (+inf right after a fresh restart)
    chain_best: jax.Array  # (K,) lowest F of each chain since its start or last restart
    stale: jax.Array  # (K,) int32: iterations since chain_best last improved (or the restart)
    clock: jax.Array  # (K,) int32: each chain's position on the T / step schedules
    restarts: jax.Array  # (K,) int32: restarts of each chain so far
    bests: Bests  # over all chains and iterations
    count: jax.Array  # () int32, iterations done


class ChainsInfo(NamedTuple):
    proposals: jax.Array  # (K, 4, 5)
    values: jax.Array  # (K,)
    feasible: jax.Array  # (K,) bool
    accepted: jax.Array  # (K,) bool
    restarted: jax.Array  # (K,) bool: the chain was restarted after this iteration
    new_best_feasible: jax.Array  # () bool
    best_proposal: jax.Array  # () int32: the proposal that became the new best feasible
    temperatures: jax.Array  # (K,)
    step_sizes: jax.Array  # (K,)


def annealing_chains(
    n_chains: int,
    temperature: Schedule | float,
    step_size: Schedule | float,
    restart_after: int = 0,
    restart_to: str = "best",
    restart_clock: int | None = None,
    lower=LOWER,
    upper=UPPER,
    free=FREE,
    move_prob: float = 1.0,
) -> Annealer:
    """K independent copies of the paper's SA (``propose``, ``metropolis``, the same
    schedules), vmapped: the K proposals of an iteration are one batched evaluation
    and the result is the best over all chains.

    Restart on stagnation (``restart_after`` = R > 0; 0: never): a chain whose own
    best F (the lowest F it has held since its start or its last restart) has not
    strictly decreased for R iterations is restarted at the end of that iteration
    — with no improvement at all, after iterations R, 2R, ... — and its count
    starts again from 0.  ``restart_to``:

    - ``"best"`` (default, "go with the winners"): its design and F become those of
      the best current state among the *other* chains (lowest index on a tie; with
      K = 1, the best design seen).  The warm start keeps what the batch has found:
      on this model almost every design away from a walking one falls at about
      0.3 s and F is flat there, so a uniform draw is almost surely a faller; and
      on analytic functions (shifted quadratic, 17-d Rastrigin, a quadratic with a
      flat plateau; K = 8, 32 seeds, docs/annealing.md) the warm start ended with a
      lower median best F than the fresh draw on all three.
    - ``"fresh"``: a uniform draw over the box (fixed entries kept) with F = +inf,
      so that the chain's next finite proposal is accepted whatever its value.

    ``restart_clock``: None (default) keeps a restarted chain on its own clock (the
    schedules go on cooling); an int c sets its clock to min(clock, c), e.g. the
    first iteration of the decay, so that the restarted chain explores again (on the
    analytic functions this helped on the plateau only, and did harm on the other two).

    Args:
      n_chains: K ≥ 1.
      temperature, step_size, lower, upper, free, move_prob: as ``simulated_annealing``;
        chain k uses T(clock_k) and step(clock_k).
    """
    k = int(n_chains)
    if k < 1:
        raise ValueError(f"annealing chains need at least 1 chain, got {n_chains}")
    r = _check_restart(restart_after, restart_to)
    temp_fn, step_fn = _as_schedule(temperature), _as_schedule(step_size)
    lower, upper, free = np.asarray(lower), np.asarray(upper), np.asarray(free)
    lo, hi = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)

    def init(designs, values, feasible) -> ChainsState:
        designs, values, feasible = _broadcast_start(k, designs, values, feasible)
        zeros = jnp.zeros((k,), jnp.int32)
        return ChainsState(
            designs, values, values, zeros, zeros, zeros,
            _start_bests(designs, values, feasible), jnp.zeros((), jnp.int32),
        )  # fmt: skip

    def ask(key, state: ChainsState):
        steps = jax.vmap(step_fn)(state.clock)
        keys = jax.random.split(key, k)
        return jax.vmap(lambda kk, d, s: propose(kk, d, s, lower, upper, free, move_prob))(
            keys, state.designs, steps
        )

    def tell_with_draws(u_accept, u_fresh, state: ChainsState, proposals, values, feasible):
        """``tell`` with the draws given: ``u_accept`` (K,) for Metropolis, ``u_fresh``
        (K, 4, 5) for the uniform draws of fresh restarts (unused otherwise)."""
        f, ok = _clean_batch(values, feasible, state.values.dtype)
        t = jax.vmap(temp_fn)(state.clock)
        steps = jax.vmap(step_fn)(state.clock)
        accept = metropolis(u_accept, f - state.values, t)
        designs = jnp.where(accept[:, None, None], proposals, state.designs)
        cur = jnp.where(accept, f, state.values)
        improved = cur < state.chain_best
        chain_best = jnp.minimum(cur, state.chain_best)
        stale = jnp.where(improved, 0, state.stale + 1)
        clock = state.clock + 1
        bests, new_feas, j = _batch_bests(state, proposals, f, ok)
        if r > 0:
            restart = stale >= r
            if restart_to == "fresh":
                new_d = _fresh(u_fresh, designs, lo, hi, free)
                new_v = jnp.full((k,), jnp.inf, cur.dtype)
            elif k == 1:
                new_d = bests.best_design[None]
                new_v = bests.best_value[None]
            else:
                others = jnp.where(jnp.eye(k, dtype=bool), jnp.inf, cur[None, :])
                src = jnp.argmin(others, axis=1)  # (K,) the best other chain of each
                new_d, new_v = designs[src], cur[src]
            designs = jnp.where(restart[:, None, None], new_d, designs)
            cur = jnp.where(restart, new_v, cur)
            chain_best = jnp.where(restart, new_v, chain_best)
            stale = jnp.where(restart, 0, stale)
            if restart_clock is not None:
                clock = jnp.where(restart, jnp.minimum(clock, int(restart_clock)), clock)
            restarts = state.restarts + restart.astype(jnp.int32)
        else:
            restart = jnp.zeros((k,), bool)
            restarts = state.restarts
        new = ChainsState(
            designs, cur, chain_best, stale, clock, restarts, bests, count=state.count + 1
        )
        info = ChainsInfo(proposals, f, ok, accept, restart, new_feas, j, t, steps)
        return new, info

    def tell(key, state, proposals, values, feasible):
        k1, k2 = jax.random.split(key)
        return tell_with_draws(
            jax.random.uniform(k1, (k,)), jax.random.uniform(k2, (k,) + lower.shape), state,
            proposals, values, feasible,
        )  # fmt: skip

    def rescore(state: ChainsState, values, bests: Bests) -> ChainsState:
        """Each chain's current F, and its own best with it (so a chain's stagnation is
        judged on the new objective)."""
        v = _clean(jnp.asarray(values, state.values.dtype))
        return state._replace(values=v, chain_best=v, bests=_as_bests(bests))

    def diagnostics(state: ChainsState) -> dict:
        return {"coldest_value": float(np.min(np.asarray(state.values)))}

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell),
                    lambda state: state.designs, rescore, diagnostics)  # fmt: skip


# ------------------------------------------------------------ parallel tempering


@_with_bests
class PTState(NamedTuple):
    """State of parallel tempering: K replicas on an (adapted) temperature ladder."""

    designs: jax.Array  # (K, 4, 5) current design of each replica (0: the coldest)
    values: jax.Array  # (K,)
    bests: Bests  # over all replicas and iterations
    count: jax.Array  # () int32
    log_spacing: jax.Array  # (K − 1,) ln(T_{k+1} / T_k): the ladder for the next iteration
    swap_rate: jax.Array  # () running mean of the swap acceptance probability
    stale: jax.Array  # () int32: iterations since best_value last decreased (or a re-seed)
    elite_designs: jax.Array  # (K, 4, 5) the K lowest-F designs seen (the start once), best first
    elite_values: jax.Array  # (K,) (+inf: an empty slot)
    temperatures: jax.Array  # (K,) the temperatures of the last iteration
    restarts: jax.Array  # () int32: re-seeds so far


class PTInfo(NamedTuple):
    proposals: jax.Array  # (K, 4, 5)
    values: jax.Array  # (K,)
    feasible: jax.Array  # (K,) bool
    accepted: jax.Array  # (K,) bool
    swapped: jax.Array  # (K − 1,) bool: pair (k, k+1) exchanged designs
    new_best_feasible: jax.Array  # () bool
    best_proposal: jax.Array  # () int32: the proposal that became the new best feasible
    temperatures: jax.Array  # (K,)
    swap_probability: jax.Array  # (K − 1,): of every pair (the active ones are used)
    reseeded: jax.Array  # () bool: the replicas were re-seeded from the elite after this one


def swap_probability(beta_i, beta_j, f_i, f_j):
    """Replica-exchange acceptance for minimisation with weights exp(−F/T):
    min(1, exp((β_i − β_j)(F_i − F_j))), β = 1/T."""
    x = (beta_i - beta_j) * (f_i - f_j)
    x = jnp.where(jnp.isnan(x), -jnp.inf, x)
    return jnp.minimum(1.0, jnp.exp(jnp.minimum(x, 0.0)))


#: window (iterations) of the running mean of the swap acceptance (``PTState.swap_rate``):
#: the plain mean over the first ones, then an exponential mean over about this many
SWAP_WINDOW = 50
#: the smallest log spacing of an adapted ladder (T_{k+1} / T_k ≥ e^0.001)
MIN_LOG_SPACING = 1e-3


def parallel_tempering(
    n_replicas: int,
    temperature: Schedule | float,
    step_size: Schedule | float,
    ladder_ratio: float = 10.0,
    lower=LOWER,
    upper=UPPER,
    free=FREE,
    move_prob: float = 1.0,
    adapt_ladder: bool = True,
    target_swap: float = 0.3,
    adapt_rate: float = 0.2,
    adapt_decay: float = 0.3,
    max_ratio: float = 100.0,
    restart_after: int = 0,
) -> Annealer:
    """K replicas at T_k = T(t) · exp(Σ_{i<k} s_i), starting from the geometric ladder
    s_i = ln(ratio)/(K−1); the K proposals of an iteration are one batched
    evaluation; neighbours swap by the replica-exchange rule, deterministically
    even–odd (DEO): even pairs (0,1), (2,3), ... on even iterations, odd pairs on
    odd ones (a non-reversible sweep).

    Hotter replicas also take proportionally larger steps (step_size · √(T_k/T_0)).

    Ladder adaptation (``adapt_ladder``): after each iteration every pair (k, k+1)
    that was offered a swap moves its log spacing by a Robbins–Monro step
    s_k += adapt_rate · (1 + t)^−adapt_decay · (p_k − target_swap), p_k its swap
    acceptance probability this iteration (its expectation is the pair's acceptance
    rate; it is less noisy than the 0/1 outcome); s_k is kept in [0.001,
    ln(max_ratio)/(K−1)].  Too many swaps widen the ladder, too few narrow it; on a
    Gaussian energy every pair settles at the target (tests/test_search_methods.py).
    The cap matters on a bounded box: a replica hot enough to sample the box almost
    uniformly swaps with p ≈ 1 at any spacing, so an uncapped ladder only grows (on
    the analytic checks of docs/annealing.md a cap of 10^4 ended higher than the
    fixed ladder; at 100, the default, about level).  A slowly decaying gain
    (exponent 0.3) lets the ladder follow the cooling schedule T(t).
    ``PTState.swap_rate`` is the running mean of the offered pairs' p (the mean over
    the first ``SWAP_WINDOW`` iterations, then an exponential mean over about that
    many).

    Re-seeding (``restart_after`` = R > 0; 0: never): when the run's best F has not
    strictly decreased for R iterations, replica k is set to the k-th best design
    seen in the run (the elite: the K lowest-F designs among the start and every
    proposal of every replica and iteration, best first, an older one first on a
    tie; its F with it), so the coldest replica restarts from the best design; the
    count starts again from 0.  The ladder and the schedules are kept.  (A slot
    still empty, F = +inf, only before K finite proposals have been seen, re-seeds
    its replica with the start and F = +inf: its next finite proposal is accepted.)
    """
    k = int(n_replicas)
    if k < 2:
        raise ValueError(f"parallel tempering needs at least 2 replicas, got {n_replicas}")
    if not 0.0 < float(target_swap) < 1.0:
        raise ValueError(f"target_swap must be in (0, 1), got {target_swap}")
    if not float(ladder_ratio) >= 1.0:
        raise ValueError(f"ladder_ratio must be >= 1, got {ladder_ratio}")
    r = _check_restart(restart_after)
    temp_fn, step_fn = _as_schedule(temperature), _as_schedule(step_size)
    s0 = np.log(float(ladder_ratio)) / (k - 1)
    s_max = float(np.log(max(float(max_ratio), float(ladder_ratio))) / (k - 1))
    lower, upper, free = np.asarray(lower), np.asarray(upper), np.asarray(free)

    def ladder(log_spacing):
        return jnp.exp(jnp.concatenate([jnp.zeros((1,), log_spacing.dtype),
                                        jnp.cumsum(log_spacing)]))  # fmt: skip

    def init(designs, values, feasible) -> PTState:
        designs, values, feasible = _broadcast_start(k, designs, values, feasible)
        spacing = jnp.full((k - 1,), s0, jnp.float32)
        # the elite starts with the distinct start designs (K copies of one start: one)
        same = jnp.all(designs[:, None] == designs[None, :], axis=(-2, -1))
        repeat = jnp.any(jnp.tril(same, -1), axis=1)
        ev = jnp.where(repeat, jnp.inf, values)
        order = jnp.argsort(ev, stable=True)
        zero = jnp.zeros((), jnp.int32)
        return PTState(
            designs, values, _start_bests(designs, values, feasible), zero, spacing,
            jnp.zeros((), jnp.float32), zero, designs[order], ev[order],
            temp_fn(zero) * ladder(spacing), zero,
        )  # fmt: skip

    def ask(key, state: PTState):
        steps = step_fn(state.count) * jnp.sqrt(ladder(state.log_spacing))
        keys = jax.random.split(key, k)
        return jax.vmap(lambda kk, d, s: propose(kk, d, s, lower, upper, free, move_prob))(
            keys, state.designs, steps
        )

    def tell_with_draws(u_accept, u_swap, state: PTState, proposals, values, feasible):
        f, ok = _clean_batch(values, feasible, state.values.dtype)
        t = temp_fn(state.count) * ladder(state.log_spacing)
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
        bests, new_feas, j = _batch_bests(state, proposals, f, ok)
        # the elite: the K lowest F seen (stable: an old design wins a tie)
        all_d = jnp.concatenate([state.elite_designs, proposals])
        all_v = jnp.concatenate([state.elite_values, f])
        keep = jnp.argsort(all_v, stable=True)[:k]
        elite_d, elite_v = all_d[keep], all_v[keep]
        # running mean of the offered pairs' swap probability
        n_pairs = jnp.sum(pair)
        mean_p = jnp.sum(jnp.where(pair, p, 0.0)) / jnp.maximum(n_pairs, 1)
        w = jnp.maximum(1.0 / (state.count + 1.0), 1.0 / SWAP_WINDOW)
        rate = jnp.where(n_pairs > 0, state.swap_rate + w * (mean_p - state.swap_rate),
                         state.swap_rate)  # fmt: skip
        spacing = state.log_spacing
        if adapt_ladder:
            gain = adapt_rate * (1.0 + state.count.astype(jnp.float32)) ** -adapt_decay
            spacing = jnp.where(pair, spacing + gain * (p - target_swap), spacing)
            spacing = jnp.clip(spacing, MIN_LOG_SPACING, s_max)
        improved = bests.best_value < state.best_value
        stale = jnp.where(improved, 0, state.stale + 1)
        if r > 0:
            reseed = stale >= r
            designs = jnp.where(reseed, elite_d, designs)
            cur = jnp.where(reseed, elite_v, cur)
            stale = jnp.where(reseed, 0, stale)
        else:
            reseed = jnp.zeros((), bool)
        new = PTState(
            designs, cur, bests, count=state.count + 1, log_spacing=spacing,
            swap_rate=rate, stale=stale, elite_designs=elite_d, elite_values=elite_v,
            temperatures=t, restarts=state.restarts + reseed.astype(jnp.int32),
        )  # fmt: skip
        info = PTInfo(proposals, f, ok, accept, swap, new_feas, j, t, p, reseed)
        return new, info

    def tell(key, state, proposals, values, feasible):
        k1, k2 = jax.random.split(key)
        return tell_with_draws(
            jax.random.uniform(k1, (k,)), jax.random.uniform(k2, (k - 1,)), state, proposals,
            values, feasible,
        )  # fmt: skip

    def rescore(state: PTState, values, bests: Bests) -> PTState:
        """The replicas' current F (the elite keeps its F from the objective it was
        seen on: a re-seed is a starting point, and the replicas' F is re-evaluated)."""
        v = _clean(jnp.asarray(values, state.values.dtype))
        return state._replace(values=v, bests=_as_bests(bests))

    def diagnostics(state: PTState) -> dict:
        return {
            "coldest_value": float(state.values[0]),
            "swap_acceptance": float(state.swap_rate),
            "ladder": [float(t) for t in np.asarray(state.temperatures).tolist()],
        }

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell),
                    lambda state: state.designs, rescore, diagnostics)  # fmt: skip


# ------------------------------------------------------------ CMA-ES


@_with_bests
class CMAState(NamedTuple):
    """State of CMA-ES in the normalised coordinates u = (x − lower)/(upper − lower)
    of the n free entries (u in [0, 1]^n)."""

    mean: jax.Array  # (n,)
    sigma: jax.Array  # () step size (fraction of the box)
    cov: jax.Array  # (n, n) C
    basis: jax.Array  # (n, n) B: eigenvectors of C (columns)
    scale: jax.Array  # (n,) D: square roots of C's eigenvalues
    path_sigma: jax.Array  # (n,) p_σ, conjugate evolution path
    path_c: jax.Array  # (n,) p_c, evolution path of C
    generation: jax.Array  # () int32: generations since the start or the last restart
    base: jax.Array  # (4, 5) the start design: its fixed entries are every candidate's
    run_best: jax.Array  # () lowest F of this run's candidates (+inf before its first)
    stale: jax.Array  # () int32: generations since run_best last decreased (or the restart)
    restarts: jax.Array  # () int32
    bests: Bests
    count: jax.Array  # () int32, generations done


class CMAInfo(NamedTuple):
    proposals: jax.Array  # (K, 4, 5) the candidates (reflected into the box)
    values: jax.Array  # (K,)
    feasible: jax.Array  # (K,) bool
    new_best_feasible: jax.Array  # () bool
    best_proposal: jax.Array  # () int32
    sigma: jax.Array  # () σ used for this generation
    restarted: jax.Array  # () bool: restarted after this generation


def cma_es(
    population: int,
    sigma: float = 0.3,
    lower=LOWER,
    upper=UPPER,
    free=FREE,
    restart_after: int = 0,
    restart_to: str = "best",
) -> Annealer:
    """CMA-ES (μ/μ_w, λ) with rank-one and rank-μ covariance updates, cumulative
    step-size adaptation (CSA), in the normalised coordinates of the free entries;
    an outside baseline for the annealers.  The fixed entries stay at the start's.

    λ = ``population`` (K ≥ 1) candidates per generation, one batched evaluation:
    x_k = m + σ B D z_k, z_k ~ N(0, I), reflected into [0, 1]^n (``reflect``).  The
    update uses the reflected candidates (so the mean stays in the box): the best
    μ = max(1, ⌊λ/2⌋) with weights w_i ∝ ln(μ + ½) − ln i; a step y = (x − m)/σ whose
    Mahalanobis length exceeds √n + 2n/(n+2) is shortened to it (the reflection can
    make long steps).  A NaN (+inf) candidate gets weight 0; with no finite one among
    the best μ the generation changes nothing but the counters.  The constants are the
    usual defaults (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016).

    Restart (``restart_after`` = R > 0; 0: never): when the lowest F of the current
    CMA-ES run has not decreased for R generations, the run starts again with σ =
    ``sigma``, C = I and zero paths, its mean at the best design seen
    (``restart_to="best"``) or at a uniform draw (``"fresh"``).

    Args:
      population: λ = K.
      sigma: σ0, as a fraction of each free entry's width (the box is [0, 1]^n).
      lower, upper, free: (4, 5) bounds and free-entry mask.
    """
    lam = int(population)
    if lam < 1:
        raise ValueError(f"CMA-ES needs a population of at least 1, got {population}")
    if not float(sigma) > 0:
        raise ValueError(f"CMA-ES sigma must be > 0, got {sigma}")
    r = _check_restart(restart_after, restart_to)
    lower, upper, free = np.asarray(lower), np.asarray(upper), np.asarray(free)
    idx = np.flatnonzero(free.ravel())
    n = idx.size
    lo = jnp.asarray(lower.ravel()[idx], jnp.float32)
    width = jnp.asarray((upper - lower).ravel()[idx], jnp.float32)
    lo_full, hi_full = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)
    sigma0 = float(sigma)
    # strategy constants (Hansen 2016, Table 1), with positive weights only
    mu = max(1, lam // 2)
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w = w / w.sum()
    mueff = 1.0 / np.sum(w**2)
    c_sigma = (mueff + 2) / (n + mueff + 5)
    d_sigma = 1 + 2 * max(0.0, np.sqrt((mueff - 1) / (n + 1)) - 1) + c_sigma
    c_c = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
    c_1 = 2 / ((n + 1.3) ** 2 + mueff)
    c_mu = min(1 - c_1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2))
    y_max = np.sqrt(n) + 2 * n / (n + 2)
    weights = jnp.asarray(w, jnp.float32)

    def to_unit(designs):
        return (designs.reshape(designs.shape[:-2] + (-1,))[..., idx] - lo) / width

    def to_design(u, base):
        flat = base.ravel()
        x = flat.at[idx].set(lo + u * width).reshape(base.shape)
        return jnp.clip(x, lo_full, hi_full)

    def fresh_run(mean):
        eye = jnp.eye(n, dtype=jnp.float32)
        zero = jnp.zeros((n,), jnp.float32)
        return dict(
            mean=mean, sigma=jnp.asarray(sigma0, jnp.float32), cov=eye, basis=eye,
            scale=jnp.ones((n,), jnp.float32), path_sigma=zero, path_c=zero,
            generation=jnp.zeros((), jnp.int32),
        )  # fmt: skip

    def init(design, value, feasible) -> CMAState:
        design = jnp.asarray(design, jnp.float32)
        value = _clean(jnp.asarray(value, jnp.float32))
        feasible = jnp.asarray(feasible, bool)
        mean = jnp.clip(to_unit(design), 0.0, 1.0)
        return CMAState(
            **fresh_run(mean), base=design, run_best=jnp.asarray(jnp.inf, jnp.float32),
            stale=jnp.zeros((), jnp.int32),
            restarts=jnp.zeros((), jnp.int32),
            bests=Bests(design, value, design, jnp.where(feasible, value, jnp.inf)),
            count=jnp.zeros((), jnp.int32),
        )  # fmt: skip

    def ask(key, state: CMAState):
        z = jax.random.normal(key, (lam, n), jnp.float32)
        y = (z * state.scale) @ state.basis.T  # rows: B D z_k
        u = reflect(state.mean + state.sigma * y, 0.0, 1.0)
        return jax.vmap(lambda uu: to_design(uu, state.base))(u)

    def tell_with_draws(u_fresh, state: CMAState, proposals, values, feasible):
        """``tell`` with the uniform draw (n,) of a fresh restart given."""
        f, ok = _clean_batch(values, feasible, state.best_value.dtype)
        proposals = jnp.asarray(proposals, jnp.float32)
        bests, new_feas, j = _batch_bests(state, proposals, f, ok)
        # selection: the best μ, NaN/inf ones weighted 0
        order = jnp.argsort(f, stable=True)[:mu]
        wts = weights * jnp.isfinite(f[order])
        total = jnp.sum(wts)
        any_finite = total > 0
        wts = jnp.where(any_finite, wts / jnp.where(any_finite, total, 1.0), 0.0)
        y = (to_unit(proposals[order]) - state.mean) / state.sigma  # (μ, n)
        inv_sqrt = (state.basis / state.scale) @ state.basis.T  # C^−1/2
        maha = jnp.linalg.norm(y @ inv_sqrt, axis=1)
        y = y * jnp.minimum(1.0, y_max / jnp.maximum(maha, 1e-30))[:, None]
        y_w = wts @ y
        mean = jnp.clip(state.mean + state.sigma * y_w, 0.0, 1.0)
        ps = (1 - c_sigma) * state.path_sigma + np.sqrt(
            c_sigma * (2 - c_sigma) * mueff) * (inv_sqrt @ y_w)  # fmt: skip
        gen = state.generation + 1
        ps_norm = jnp.linalg.norm(ps)
        h_sigma = ps_norm / jnp.sqrt(1 - (1 - c_sigma) ** (2.0 * gen)) < (
            1.4 + 2 / (n + 1)) * chi_n  # fmt: skip
        hs = h_sigma.astype(jnp.float32)
        pc = (1 - c_c) * state.path_c + hs * np.sqrt(c_c * (2 - c_c) * mueff) * y_w
        rank_mu = (y * wts[:, None]).T @ y
        cov = (
            (1 - c_1 - c_mu) * state.cov
            + c_1 * (jnp.outer(pc, pc) + (1 - hs) * c_c * (2 - c_c) * state.cov)
            + c_mu * rank_mu
        )
        cov = 0.5 * (cov + cov.T)
        step = jnp.clip((c_sigma / d_sigma) * (ps_norm / chi_n - 1), -1.0, 1.0)
        sig = jnp.clip(state.sigma * jnp.exp(step), 1e-12, 10.0)
        evals, basis = jnp.linalg.eigh(cov)
        scale = jnp.sqrt(jnp.maximum(evals, 1e-20))
        upd = dict(mean=mean, sigma=sig, cov=cov, basis=basis, scale=scale, path_sigma=ps,
                   path_c=pc, generation=gen)  # fmt: skip
        old = {name: getattr(state, name) for name in upd}
        run = {name: jnp.where(any_finite, upd[name], old[name]) for name in upd}
        f_min = jnp.min(f)
        improved = f_min < state.run_best
        run_best = jnp.minimum(state.run_best, f_min)
        stale = jnp.where(improved, 0, state.stale + 1)
        restarts = state.restarts
        if r > 0:
            restart = stale >= r
            if restart_to == "fresh":
                start = u_fresh
            else:
                start = jnp.clip(to_unit(bests.best_design), 0.0, 1.0)
            again = fresh_run(start.astype(jnp.float32))
            run = {name: jnp.where(restart, again[name], run[name]) for name in run}
            run_best = jnp.where(restart, jnp.inf, run_best)
            stale = jnp.where(restart, 0, stale)
            restarts = restarts + restart.astype(jnp.int32)
        else:
            restart = jnp.zeros((), bool)
        new = CMAState(
            **run, base=state.base, run_best=run_best, stale=stale, restarts=restarts,
            bests=bests, count=state.count + 1,
        )  # fmt: skip
        return new, CMAInfo(proposals, f, ok, new_feas, j, state.sigma, restart)

    def tell(key, state, proposals, values, feasible):
        return tell_with_draws(jax.random.uniform(key, (n,)), state, proposals, values, feasible)

    def current(state: CMAState):
        return to_design(state.mean, state.base)[None]

    def rescore(state: CMAState, values, bests: Bests) -> CMAState:
        """The run's lowest F becomes the mean's F on the new objective (so stagnation is
        judged on it); the distribution (mean, sigma, C, paths) is kept."""
        v = _clean(jnp.reshape(jnp.asarray(values, jnp.float32), ()))
        return state._replace(run_best=v, bests=_as_bests(bests))

    return Annealer(init, ask, tell, tell_with_draws, _chain(ask, tell), current, rescore,
                    lambda state: {})  # fmt: skip


# ------------------------------------------------------------ kernels from settings, compiled once

#: the methods ``make_annealer`` builds (``search.METHODS``, JAX-free, is the same tuple)
METHODS = ("sa", "pt", "chains", "restarts", "cmaes")
#: the fraction of the run after which ``restart_after=None`` restarts (restarts, pt, cmaes)
RESTART_FRACTION = 0.25


def restart_after(method: str, iterations: int, cfg: dict) -> int:
    """Iterations without a new best after which ``method`` restarts (0: never):
    ``cfg["restart_after"]``, or when that is None the method's default (chains and
    sa: never; restarts, pt, cmaes: ``RESTART_FRACTION`` of the run, at least 1)."""
    r = cfg.get("restart_after")
    if r is None:
        if method in ("sa", "chains"):
            return 0
        return max(1, int(round(RESTART_FRACTION * iterations)))
    if isinstance(r, bool) or int(r) != r or r < 0:
        raise ValueError(f"restart_after must be a whole number >= 0 or None, got {r!r}")
    return int(r)


def make_annealer(method: str, iterations: int, cfg: dict) -> Annealer:
    """The kernel of ``method`` with the settings of ``cfg`` (``search.DEFAULTS``'s
    keys, ``KERNEL_KEYS``): T and the step are held for ``explore_fraction`` of the run,
    then decay exponentially to their end values at the last iteration (sa, pt, chains,
    restarts); ``replicas`` is K, the proposals per iteration, of every method but sa."""
    import optax

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} ({', '.join(METHODS)})")
    hold = int(round(cfg["explore_fraction"] * iterations))

    def expo(a, b):
        decay = optax.exponential_decay(a, max(iterations - hold, 1), b / a)
        return optax.join_schedules([optax.constant_schedule(a), decay], [hold])

    temp = expo(cfg["t_start"], cfg["t_end"])
    step = expo(cfg["step_start"], cfg["step_end"])
    restart = restart_after(method, iterations, cfg)
    if method == "sa":
        return simulated_annealing(temp, step, move_prob=cfg["move_prob"])
    if method == "pt":
        return parallel_tempering(
            cfg["replicas"], temp, step, cfg["ladder_ratio"], move_prob=cfg["move_prob"],
            adapt_ladder=bool(cfg["adapt_ladder"]), target_swap=cfg["target_swap"],
            restart_after=restart,
        )  # fmt: skip
    if method in ("chains", "restarts"):
        return annealing_chains(
            cfg["replicas"], temp, step, restart_after=restart, restart_to=cfg["restart_to"],
            restart_clock=hold if cfg["restart_reset_clock"] else None,
            move_prob=cfg["move_prob"],
        )  # fmt: skip
    return cma_es(
        cfg["replicas"], sigma=cfg["cmaes_sigma"], restart_after=restart,
        restart_to=cfg["restart_to"],
    )  # fmt: skip


#: the config entries ``make_annealer`` reads: runs that agree on them (and on the
#: method and the iteration count) share one kernel and its compiled ask / tell
KERNEL_KEYS = ("replicas", "t_start", "t_end", "step_start", "step_end", "explore_fraction",
               "move_prob", "ladder_ratio", "restart_after", "restart_to",
               "restart_reset_clock", "adapt_ladder", "target_swap", "cmaes_sigma")  # fmt: skip


def compiled(method: str, iterations: int, cfg: dict):
    """(kernel, jitted ask, jitted tell) of ``make_annealer(method, iterations, cfg)``,
    reused by later runs with the same settings (seeds of a study, a resume in the same
    process, the rounds of ``search.run_until_feasible``): the same programs, compiled once."""
    try:
        key = (method, int(iterations)) + tuple(
            (k, type(cfg.get(k)).__name__, cfg.get(k)) for k in KERNEL_KEYS
        )
        hash(key)
    except TypeError:  # an unhashable setting: build it afresh
        return _build(method, iterations, cfg)
    if key not in _KERNELS:
        if len(_KERNELS) >= 32:
            _KERNELS.pop(next(iter(_KERNELS)))
        _KERNELS[key] = _build(method, iterations, cfg)
    return _KERNELS[key]


_KERNELS: dict = {}


def _build(method, iterations, cfg):
    kernel = make_annealer(method, iterations, cfg)
    return kernel, jax.jit(kernel.ask), jax.jit(kernel.tell)
