"""Spread of the outputs under uncertain floor (or other) parameters (docs/robust.md).

One family of estimators, all through the same batched evaluator (``engine.Evaluator``):

* ``fosm`` — first-order second-moment (paper Eqs. 35–36):
  μ_Out = Out(x, U),  σ_Out = √(Σ_j (∂Out/∂u_j)² σ_j²), with ∂Out/∂u from
  ``jax.jacfwd`` through the whole rollout (forward mode goes through MJX's
  solver loop; reverse mode does not).  Values and Jacobians come out of one
  call: a batch of designs → (values, Jacobians).  MJX only (``gives_jacobians``).
* ``finite_difference`` — central differences (Out(u + h e_j) − Out(u − h e_j)) / 2h,
  the check on ``jax.jacfwd``; use a float64 evaluator.
* ``Estimate`` — the sample (or quadrature) statistics of every output on a common set
  of parameter vectors: mean, std, the standing fraction (N_s = n_output_steps), the
  feasible fraction (|X_d| ≤ 30 mm, |R_d| ≤ 5°, Z_h ≥ 200 mm, standing) and its exact
  (Clopper–Pearson) lower bound.  ``monte_carlo`` (pseudo-random samples, in chunks),
  ``sample_estimate`` (given floors, e.g. ``qmc_floors``) and ``sigma_point_estimate``
  (quadrature points) all return one; ``estimate_from`` computes it from outcomes.

The uncertain parameters are the evaluator's ``params`` (default friction and
restitution); add one with ``make_evaluator(params=FLOOR + (p,))`` and every
function here works unchanged (docs/robust.md "Uncertain parameters beyond the floor").

Outputs (``outcome.OUTPUTS``, units ``outcome.UNITS``): Y_d, X_d, Z_h in mm, R_d in deg;
Jacobians in output unit per parameter unit.  A design whose nominal rollout falls
(N_s below the evaluator's ``n_output_steps``) has no meaningful derivative: its FOSM σ
is +inf.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_gait import objective as obj
from mjx_gait.engine import Evaluator
from mjx_gait.evaluator import check_designs, make_evaluator
from mjx_gait.outcome import OUTPUTS, UNITS  # noqa: F401  (UNITS re-exported)

DEFAULT_SIGMA_FRACTION = 0.1  #: σ_u default = 10 % of the nominal (0.01 for the floor)
MC_CHUNK = 256  #: rollouts per evaluator call of a Monte Carlo (one compiled shape in MJX)


class Outputs(NamedTuple):
    """One array per output, leading axis = the design batch."""

    y_d: np.ndarray
    x_d: np.ndarray
    r_d: np.ndarray
    z_h: np.ndarray


class FOSM(NamedTuple):
    """``fosm`` result for B designs and n uncertain parameters."""

    mean: Outputs  # (B,) each: outputs at the mean parameters (Eq. 35)
    std: Outputs  # (B,) each: σ by Eq. 36; +inf where the nominal rollout falls
    jacobian: Outputs  # (B, n) each: ∂Out/∂u_j
    n_s: np.ndarray  # (B,) nominal N_s
    u: np.ndarray  # (n,) the mean parameters
    sigma: np.ndarray  # (n,) σ_u


@functools.lru_cache(maxsize=4)
def default_evaluator(dtype: str = "float32") -> Evaluator:
    """The bundled robot's evaluator (cached per dtype): float32 for FOSM and Monte
    Carlo, float64 for finite differences."""
    return make_evaluator(dtype=jnp.dtype(dtype))


def parameter_vector(v, n: int, what: str, *, at_least=None, above=None) -> np.ndarray:
    """``v`` as (n,) finite numbers, one per uncertain parameter (a single number is
    repeated n times), optionally each >= ``at_least`` or > ``above``; a one-line
    ``ValueError`` otherwise.  The one check of mean and σ vectors (``fosm``, the
    estimators, ``study``'s sweeps)."""
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be {n} numbers, got {v!r}") from None
    if a.size == 1 and n > 1:
        a = np.repeat(a, n)
    if a.shape != (n,):
        raise ValueError(f"{what} must have {n} entries (one per parameter), got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a.tolist()}")
    if at_least is not None and np.any(a < at_least):
        raise ValueError(f"{what} must be >= {at_least:g}, got {a.tolist()}")
    if above is not None and np.any(a <= above):
        raise ValueError(f"{what} must be > {above:g}, got {a.tolist()}")
    return a


def mean_and_sigma(ev: Evaluator, mean=None, sigma=None) -> tuple[np.ndarray, np.ndarray]:
    """The mean parameters U (default ``ev.nominal``; each checked by its ``Parameter``)
    and their σ (default ``DEFAULT_SIGMA_FRACTION`` of |U|; >= 0), both (n_params,) in
    parameter units."""
    n = ev.n_params
    u = ev.nominal if mean is None else parameter_vector(mean, n, "mean")
    for i, p in enumerate(ev.params):
        if p.check is not None:
            p.check(u[i])
    if sigma is None:
        return u, DEFAULT_SIGMA_FRACTION * np.abs(u)
    return u, parameter_vector(sigma, n, "sigma", at_least=0)


def _stack_outputs(out):
    return jnp.stack([getattr(out, k) for k in OUTPUTS])


def _with_jacobian(rollout):
    """``f(design, u) -> (Outcome, (4, n) ∂Out/∂u)`` by ``jax.jacfwd`` (one primal pass)."""

    def f(design, u):
        def g(uu):
            out = rollout(design, uu)
            return _stack_outputs(out), out

        jac, out = jax.jacfwd(g, has_aux=True)(u)
        return out, jac

    return f


def _with_directional_derivative(rollout):
    """``f(design, [u, e]) -> (Outcome, (4,) ∂Out/∂t at u + t e)``: ``jax.jacfwd`` along
    one direction ``e`` (one row of the batch per parameter)."""

    def f(design, ue):
        n = ue.shape[0] // 2
        u, e = ue[:n], ue[n:]

        def g(t):
            out = rollout(design, u + t * e)
            return _stack_outputs(out), out

        col, out = jax.jacfwd(g, has_aux=True)(jnp.zeros((), u.dtype))
        return out, col

    return f


def _require_jax(ev, what: str) -> None:
    """Jacobians come from ``jax.jacfwd``: refuse an evaluator of another engine (one line)."""
    if not ev.gives_jacobians:
        raise ValueError(
            f"{what} needs jax.jacfwd through the rollout; engine={ev.engine!r} gives values only: "
            'use make_evaluator(engine="jax")'
        )


def values_and_jacobians(designs, u, *, evaluator: Evaluator | None = None, layout: str = "auto"):
    """Outcomes and ∂(Y_d, X_d, R_d, Z_h)/∂u of B designs at parameters ``u``.

    Args:
      designs: (B, 4, 5) [deg].
      u: (n,) one parameter vector for all designs, or (B, n) one per design.
      evaluator: default ``default_evaluator()`` (float32).
      layout: ``"joint"``: one batch row per design, ``jax.jacfwd`` over all n
        parameters at once (the primal is computed once per design);
        ``"split"``: one row per (design, parameter), each ``jax.jacfwd`` along one
        direction — more arithmetic, but B·n rows keep every device busy when
        B is smaller than the device count (one SA proposal on 2 CPU cores);
        ``"auto"`` (default): split when B < the number of devices.

    Returns:
      ``(Outcome with (B,) leaves, (B, 4, n) Jacobian)`` as numpy arrays; the
      Jacobian's rows follow ``OUTPUTS``.
    """
    ev = evaluator or default_evaluator()
    _require_jax(ev, "values_and_jacobians")
    d, e, shape = ev.flatten(designs, u)
    if len(shape) != 1:
        raise ValueError(f"u must be ({ev.n_params},) or (B, {ev.n_params}), got a batch of floors")
    if layout not in ("auto", "joint", "split"):
        raise ValueError(f"layout must be 'auto', 'joint' or 'split', got {layout!r}")
    b, n = shape[0], ev.n_params
    if layout == "joint" or (layout == "auto" and b >= ev.n_devices):
        fn = ev.cached_map("jacfwd", _with_jacobian(ev.rollout), chunk=ev.jacobian_chunk)
        out, jac = ev.run_flat(fn, d, e)
        return jax.tree_util.tree_map(np.asarray, out), np.asarray(jac)
    fn = ev.cached_map(
        "jacfwd-split", _with_directional_derivative(ev.rollout), chunk=ev.jacobian_chunk
    )
    basis = jnp.tile(jnp.eye(n, dtype=e.dtype), (b, 1))  # (B n, n)
    ue = jnp.concatenate([jnp.repeat(e, n, axis=0), basis], axis=1)
    out, cols = ev.run_flat(fn, jnp.repeat(d, n, axis=0), ue)
    out = jax.tree_util.tree_map(lambda x: np.asarray(x)[::n], out)
    jac = np.asarray(cols).reshape(b, n, len(OUTPUTS)).transpose(0, 2, 1)
    return out, jac


def fosm(
    designs, mean=None, sigma=None, *, evaluator: Evaluator | None = None, layout: str = "auto"
) -> FOSM:
    """First-order second-moment spread of every output (Eqs. 35–36).

    Args:
      designs: (B, 4, 5) [deg] (one design: ``design[None]``).
      mean: mean parameters U, default the evaluator's nominal (0.1, 0.1).
      sigma: their standard deviations, default 10 % of the mean (0.01, 0.01).
      evaluator: default the bundled robot in float32.
      layout: how the derivatives are batched (``values_and_jacobians``).

    Returns:
      ``FOSM``: means, σ (inf where the nominal rollout falls) and Jacobians.
    """
    ev = evaluator or default_evaluator()
    _require_jax(ev, "fosm")
    u, s = mean_and_sigma(ev, mean, sigma)
    out, jac = values_and_jacobians(designs, u, evaluator=ev, layout=layout)
    return fosm_from(out, jac, u, s, ev.n_output_steps)


def values_and_jacobians_each(designs, u, *, evaluator: Evaluator | None = None):
    """``values_and_jacobians`` one design a call, concatenated: the shape a search's
    single proposals compiled already (no new program for B designs)."""
    d = np.asarray(designs, float)
    parts = [values_and_jacobians(d[i : i + 1], u, evaluator=evaluator) for i in range(len(d))]
    out = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *[p[0] for p in parts])
    return out, np.concatenate([p[1] for p in parts])


def fosm_from(out, jac, u, sigma, n_steps: int) -> FOSM:
    """Eq. 36 from outcomes (B,) and Jacobians (B, 4, n) already computed."""
    jac = np.asarray(jac, dtype=float)
    var = np.sum((jac * np.asarray(sigma)[None, None, :]) ** 2, axis=-1)  # (B, 4)
    n_s = np.asarray(out.n_s)
    fallen = n_s < n_steps
    std = np.where(fallen[:, None] | ~np.isfinite(var), np.inf, np.sqrt(var))
    mean = Outputs(*(np.asarray(getattr(out, k), dtype=float) for k in OUTPUTS))
    return FOSM(
        mean=mean,
        std=Outputs(*std.T),
        jacobian=Outputs(*np.moveaxis(jac, 1, 0)),
        n_s=n_s,
        u=np.asarray(u, dtype=float),
        sigma=np.asarray(sigma, dtype=float),
    )


FD_STEP = (1e-6, 1e-5)  #: default central-difference steps for (friction, restitution)


def finite_difference(
    designs, mean=None, step=FD_STEP, *, evaluator: Evaluator | None = None
) -> Outputs:
    """Central finite-difference Jacobians, (B, n) per output.

    ``step`` is one step for every parameter or one per parameter (parameter
    units).  Use a float64 evaluator (the default here): contact dynamics are
    too rough for float32 differences at small steps.  The default steps
    (1e-6 for friction, 1e-5 for restitution) balance the two errors of a
    central difference on this model: truncation (the outputs curve strongly
    in friction — stick/slip — so 1e-5 is already 3 % off for a swaying gait)
    and a noise floor of a few 1e-9 mm per rollout (contact onsets at discrete
    steps), which dominates the small restitution derivatives below 1e-5.
    """
    ev = evaluator or default_evaluator("float64")
    d = check_designs(designs, fixed_zero=False)  # the evaluator checks Eq. 22
    u, _ = mean_and_sigma(ev, mean, 0.0)
    n = ev.n_params
    h = np.asarray(step, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.repeat(h, n)
    elif h.size == 2 and n > 2 and np.array_equal(h, FD_STEP):
        h = np.concatenate([h, np.full(n - 2, 1e-6)])
    if h.shape != (n,) or not np.all(np.isfinite(h) & (h > 0)):
        raise ValueError(f"step must be > 0, one value or one per parameter ({n}), got {step}")
    offsets = np.concatenate([np.diag(h), -np.diag(h)])  # (2n, n)
    out = ev(d, (u + offsets)[None])  # (B, 2n)
    jac = []
    for k in OUTPUTS:
        v = np.asarray(getattr(out, k), dtype=float)
        jac.append((v[:, :n] - v[:, n:]) / (2 * h))
    return Outputs(*jac)


# ------------------------------------------------------------------ parameter draws

MAX_REDRAWS = 100  #: rounds of redrawing invalid parameter vectors before a draw gives up


def _count(n, what: str) -> int:
    if int(n) != n or n < 1:
        raise ValueError(f"{what} must be a whole number >= 1, got {n}")
    return int(n)


def _valid_rows(params, u: np.ndarray) -> np.ndarray:
    """(N,) bool: every ``Parameter`` with a check accepts its column of ``u`` (N, n)."""
    ok = np.ones(len(u), bool)
    for i, p in enumerate(params or ()):
        if p.check is None:
            continue
        for r in np.flatnonzero(ok):
            try:
                p.check(u[r, i])
            except ValueError:
                ok[r] = False
    return ok


def _draw_valid(draw, n: int, mean, sigma, params, what: str) -> np.ndarray:
    """The one redraw: ``n`` rows of ``draw(m)`` ((m, n_params) candidates a call) that
    ``params`` accept, in the order drawn; the missing rows are drawn again, up to
    ``MAX_REDRAWS`` times, so the distribution is the one drawn truncated to the valid
    range.  A one-line ``ValueError`` when rows are still missing after that."""
    out = draw(n)
    out = out[_valid_rows(params, out)]
    for _ in range(MAX_REDRAWS):
        if len(out) == n:
            break
        u = draw(n - len(out))
        out = np.concatenate([out, u[_valid_rows(params, u)]])  # the last redraw is checked too
    if len(out) < n:
        names = ", ".join(p.name for p in params or () if p.check is not None)
        raise ValueError(
            f"{n - len(out)} of {n} {what} still outside the valid range of ({names}) "
            f"after {MAX_REDRAWS} redraws: sigma {np.asarray(sigma).tolist()} is too wide for "
            f"mean {np.asarray(mean).tolist()} (parameter units)"
        )
    return out


def sample_parameters(n: int, mean, sigma, seed: int = 0, params=None) -> np.ndarray:
    """N pseudo-random samples u ~ N(mean, diag σ²), (N, n_params), from ``seed`` (numpy
    PCG64).

    Samples that ``params`` refuse (friction ≤ 0, restitution outside (0, 1)) are redrawn
    (``_draw_valid``), so the distribution is the normal truncated to the valid range; with
    the paper's 0.1 ± 0.01 that never happens (10 σ away).
    """
    n = _count(n, "samples")
    mean, sigma = np.asarray(mean, float), np.asarray(sigma, float)
    rng = np.random.default_rng(seed)
    return _draw_valid(lambda m: mean + sigma * rng.standard_normal((m, mean.size)), n, mean,
                       sigma, params, "samples")  # fmt: skip


def qmc_floors(n: int, mean, sigma, seed: int = 0, params=None) -> np.ndarray:
    """``n`` quasi-random floors u ~ N(mean, diag σ²), (n, n_params): a scrambled Sobol
    sequence (``scipy.stats.qmc``, seeded by ``seed``) through the normal quantile.

    Floors that ``params`` refuse are replaced by the next points of the same sequence
    (``_draw_valid``), so the distribution is the normal truncated to the valid range
    (never needed at the paper's 0.1 ± 0.01, 10 σ from a bound).  A power of two keeps the
    Sobol balance properties.
    """
    from scipy.stats import norm, qmc

    n = _count(n, "floors")
    mean, sigma = np.asarray(mean, float), np.asarray(sigma, float)
    gen = qmc.Sobol(d=mean.size, scramble=True, seed=np.random.default_rng(seed))

    def draw(m):
        return mean + sigma * norm.ppf(np.clip(gen.random(m), 1e-12, 1 - 1e-12))

    return _draw_valid(draw, n, mean, sigma, params, "floors")


# ------------------------------------------------------------------ the estimates
#
# Every design runs on the same set of P parameter vectors (common random numbers), and
# the statistics are the sample (or quadrature-weighted) moments of each output, the
# standing fraction and the feasible fraction with a one-sided lower confidence bound
# (docs/robust.md "Estimators: samples, sigma points and FOSM").  Unlike FOSM (Eq. 36),
# they see a V-shaped response (zero slope at the nominal floor) and falls.

CONFIDENCE = 0.95  #: one-sided confidence of the feasible fraction's lower bound


class Estimate(NamedTuple):
    """A sampled (or sigma-point) estimate for B designs on P common parameter vectors.

    Fields:
      mean, std: (B,) each output's weighted mean and standard deviation over the P
        points (fallen and infeasible points count; sample std with ddof = 1).
      standing_fraction: (B,) weighted share of points with N_s = n_output_steps (no fall).
      feasible_fraction: (B,) weighted share of points meeting every constraint
        (|X_d| ≤ 30 mm, |R_d| ≤ 5°, Z_h ≥ 200 mm, standing).
      feasible_lower: (B,) one-sided exact (Clopper–Pearson, ``exact_lower``) lower bound
        of the feasible probability at ``confidence`` (a sample); for sigma points, which
        are not a random sample, the weighted fraction itself.
      n: P, points per design.
      points: (P, n_params) the parameter vectors (floors, samples; common to every design).
      weights: (P,) their weights (1/P for a sample).
      values: (B, P) each output at every point; n_s: (B, P).
      method: "monte-carlo" (``monte_carlo``), "sample" (``sample_estimate``),
        "sigma-ut" or "sigma-gh" (``sigma_point_estimate``), "sigma-cd" (``central_from``:
        ``feasible_fraction`` the Gaussian chance, ``weights`` equal), or what the caller of
        ``estimate_from`` named it.
    """

    mean: Outputs
    std: Outputs
    standing_fraction: np.ndarray
    feasible_fraction: np.ndarray
    feasible_lower: np.ndarray
    n: int
    points: np.ndarray
    weights: np.ndarray
    values: Outputs
    n_s: np.ndarray
    method: str


def exact_lower(k, n, confidence: float = CONFIDENCE):
    """One-sided exact (Clopper–Pearson) lower bound of a binomial proportion: k successes
    of n trials (arrays broadcast), at ``confidence``.  Its coverage is at least
    ``confidence`` for every true p (Wilson's is not: at k = n it undercovers).  At k = n it
    is (1 − confidence)^(1/n); at k = 0 it is 0."""
    from scipy.stats import beta

    if not 0.5 <= confidence < 1:
        raise ValueError(f"confidence must be in [0.5, 1), got {confidence}")
    k, n = np.asarray(k, float), np.asarray(n, float)
    if np.any(n < 1) or np.any(k < 0) or np.any(k > n):
        raise ValueError("exact_lower needs 0 <= k <= n and n >= 1")
    with np.errstate(invalid="ignore"):
        lo = beta.ppf(1 - confidence, np.maximum(k, 1e-300), n - k + 1)
    return np.where(k > 0, np.clip(lo, 0.0, 1.0), 0.0)


def exact_interval(k, n, level: float = 0.95):
    """Two-sided exact (Clopper–Pearson) interval ``(lo, hi)`` of a binomial proportion at
    ``level`` (each tail (1 − level)/2)."""
    tail = 1 - (1 - float(level)) / 2
    k, n = np.asarray(k, float), np.asarray(n, float)
    return exact_lower(k, n, tail), 1.0 - exact_lower(n - k, n, tail)


def sigma_points(mean, sigma, rule: str = "ut") -> tuple[np.ndarray, np.ndarray]:
    """Deterministic floors and weights that integrate N(mean, diag σ²) exactly up to
    degree 3 (``"ut"``: the unscented transform, 2n + 1 points at mean ± √(n + κ) σ_j e_j
    with κ = max(3 − n, 0), weights κ/(n + κ) and 1/(2(n + κ))) or degree 5 per axis
    (``"gh"``: the 3ⁿ tensor grid of 3-point Gauss–Hermite, nodes 0, ±√3 σ_j with
    weights 2/3, 1/6, 1/6).  Returns ``(points (P, n), weights (P,))``, weights summing to 1.
    For one parameter both are the same 3 points.  ``"cd"``: central differences, the
    2n + 1 points mean, mean ± σ_j e_j (one σ along each axis), for ``central_from``, with
    equal weights (those of its standing fraction; its moments are not weighted sums)."""
    mean, sigma = np.asarray(mean, float).reshape(-1), np.asarray(sigma, float).reshape(-1)
    n = mean.size
    if rule == "ut":
        kappa = max(3.0 - n, 0.0)
        c = np.sqrt(n + kappa)
        eye = np.diag(c * sigma)
        pts = np.concatenate([mean[None], mean + eye, mean - eye])
        w = np.full(2 * n + 1, 1.0 / (2 * (n + kappa)))
        w[0] = kappa / (n + kappa)
        return pts, w
    if rule == "gh":
        nodes, w1 = np.array([0.0, np.sqrt(3.0), -np.sqrt(3.0)]), np.array([4.0, 1.0, 1.0]) / 6
        grid = np.stack(np.meshgrid(*[nodes] * n, indexing="ij"), -1).reshape(-1, n)
        wg = np.prod(np.stack(np.meshgrid(*[w1] * n, indexing="ij"), -1).reshape(-1, n), 1)
        return mean + grid * sigma, wg
    if rule == "cd":
        eye = np.diag(sigma)
        pts = np.concatenate([mean[None], mean + eye, mean - eye])
        return pts, np.full(2 * n + 1, 1.0 / (2 * n + 1))
    raise ValueError(f"rule must be 'ut', 'gh' or 'cd', got {rule!r}")


def estimate_from(out, points, weights, n_steps: int, *, confidence: float = CONFIDENCE,
                  method: str = "sample") -> Estimate:  # fmt: skip
    """The statistics of ``Estimate`` from outcomes with (B, P) leaves on ``points``.

    ``weights`` None: a random (or quasi-random) sample, equal weights, ddof-1 std and the
    exact lower bound at ``confidence``; otherwise quadrature weights (sigma points):
    weighted moments and the weighted feasible fraction as its own "bound".  ``n_steps``:
    the evaluator's ``n_output_steps`` (a point stands when N_s equals it)."""
    pts = np.asarray(points, float)
    vals = Outputs(*(np.asarray(getattr(out, k), dtype=float) for k in OUTPUTS))
    b, p = vals.y_d.shape
    n_s = np.asarray(out.n_s)
    ok = np.asarray(obj.feasible(out, n_steps), bool)
    standing = n_s == n_steps
    if weights is None:
        w = np.full(p, 1.0 / p)
        ddof = 1 if p > 1 else 0
        mean = Outputs(*(v.mean(axis=1) for v in vals))
        std = Outputs(*(v.std(axis=1, ddof=ddof) for v in vals))
        frac = ok.mean(axis=1)
        lower = exact_lower(ok.sum(axis=1), p, confidence)
    else:
        w = np.asarray(weights, float)
        mean = Outputs(*(v @ w for v in vals))
        std = Outputs(*(np.sqrt(np.maximum((v - m[:, None]) ** 2 @ w, 0.0))
                        for v, m in zip(vals, mean, strict=True)))  # fmt: skip
        frac = ok.astype(float) @ w
        lower = frac
    return Estimate(
        mean=mean, std=std, standing_fraction=standing.astype(float) @ w,
        feasible_fraction=frac, feasible_lower=np.asarray(lower, float), n=p, points=pts,
        weights=w, values=vals, n_s=n_s, method=method,
    )  # fmt: skip


def _two_sided(mean, std, limit):
    """P(|u| ≤ limit) for u ~ N(mean, std²) (std 0: 1 or 0)."""
    from scipy.special import ndtr

    s = np.maximum(np.asarray(std, float), 1e-12)
    return ndtr((limit - mean) / s) - ndtr((-limit - mean) / s)


def central_from(out, points, n_steps: int, *, method: str = "sigma-cd") -> Estimate:
    """The central-difference estimate (docs/robust.md "A central-difference chance") from
    outcomes with (B, 2n + 1) leaves on ``sigma_points(..., "cd")``: point 0 the mean, then
    mean + σ_j e_j, then mean − σ_j e_j.

    Per output and axis j, d1_j = (f⁺_j − f⁻_j)/2 and d2_j = (f⁺_j + f⁻_j)/2 − f₀ (the
    first and second differences at one σ); mean = f₀ and var = Σ d1_j² + Σ d2_j².  The
    first-order part is FOSM with secants one σ wide (it sees the V of the heading in the
    friction that FOSM's tangent at the tip misses, docs/robust.md "Estimators"); the
    second-order part guards against a V at the mean, where d1 = 0 (on |u|: var σ² against
    the true (1 − 2/π)σ²).  A quadratic's exact moments would add Σ d2_j to the mean and
    Σ d2_j² once more to the variance; measured under ``hobby`` (34 axes) the summed d2
    of rollouts is mostly the contact dynamics' roughness, and those terms moved the mean
    heading of a gait feasible on 0.86 of samples by 7°, so they are left out.  The
    feasible fraction is the Gaussian chance
    P(|X_d| ≤ 30 mm) · P(|R_d| ≤ 5°) · P(Z_h ≥ 200 mm) under N(mean, var) of each output,
    times the fraction of the points that stand; it is its own "bound" (the points are not
    a random sample).  Smooth in every output, so F has no sample noise; its error is the
    model's: a response far from quadratic over ±1 σ, or outputs that are not independent."""
    from scipy.special import ndtr

    pts = np.asarray(points, float)
    vals = Outputs(*(np.asarray(getattr(out, k), dtype=float) for k in OUTPUTS))
    p = vals.y_d.shape[1]
    n = (p - 1) // 2
    if p != 2 * n + 1 or n < 1:
        raise ValueError(f"central_from needs 2n + 1 points with n >= 1, got {p}")
    n_s = np.asarray(out.n_s)
    standing = (n_s == n_steps).mean(axis=1)  # (B,): the share of the points that stand

    def moments(v):
        f0, fp, fm = v[:, :1], v[:, 1 : n + 1], v[:, n + 1 :]
        d1, d2 = (fp - fm) / 2, (fp + fm) / 2 - f0
        return f0[:, 0], np.sqrt((d1**2).sum(1) + (d2**2).sum(1))

    pairs = [moments(v) for v in vals]
    mean = Outputs(*(m for m, _ in pairs))
    std = Outputs(*(s for _, s in pairs))
    with np.errstate(invalid="ignore", divide="ignore"):
        chance = (_two_sided(mean.x_d, std.x_d, obj.X_LIMIT_MM)
                  * _two_sided(mean.r_d, std.r_d, obj.R_LIMIT_DEG)
                  * ndtr((mean.z_h - obj.Z_MIN_MM) / np.maximum(std.z_h, 1e-12))
                  * standing)  # fmt: skip
    chance = np.where(np.isfinite(chance), chance, 0.0)
    w = np.full(p, 1.0 / p)
    return Estimate(
        mean=mean, std=std, standing_fraction=standing, feasible_fraction=chance,
        feasible_lower=chance, n=p, points=pts, weights=w, values=vals, n_s=n_s, method=method,
    )  # fmt: skip


def outcomes_on(ev: Evaluator, d: np.ndarray, pts: np.ndarray, chunk: int | None):
    """Outcomes (B, P) (numpy) of designs ``d`` on the common ``pts`` (P, n_params): one
    evaluator call, or with ``chunk`` calls of at most ``chunk`` rollouts each."""
    if chunk is None:
        return jax.tree_util.tree_map(np.asarray, ev(d, pts[None]))
    per = min(max(1, _count(chunk, "chunk") // d.shape[0]), len(pts))
    parts = []
    for i in range(0, len(pts), per):
        block = pts[i : i + per]
        if len(block) < per and ev.gives_jacobians:
            # MJX compiles a program per shape: pad the last block with its first point
            block = np.concatenate([block, np.repeat(block[:1], per - len(block), 0)])
        parts.append(jax.tree_util.tree_map(np.asarray, ev(d, block[None])))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1)[:, : len(pts)], *parts)


def sample_estimate(designs, floors, *, evaluator: Evaluator | None = None,
                    confidence: float = CONFIDENCE, chunk: int | None = None,
                    method: str = "sample") -> Estimate:  # fmt: skip
    """Every design on every one of the common ``floors`` (P, n_params) → ``Estimate``
    (sample moments, exact lower bound at ``confidence``).  One evaluator call (B × P
    rollouts), or with ``chunk`` calls of at most ``chunk`` rollouts (bounds memory).  Draw
    the floors with ``qmc_floors`` (or ``sample_parameters``); any number of parameters
    works."""
    ev = evaluator or default_evaluator()
    pts = np.asarray(floors, float)
    if pts.ndim != 2 or pts.shape[1] != ev.n_params or len(pts) == 0:
        raise ValueError(f"floors must be (P, {ev.n_params}) with P >= 1, got shape {pts.shape}")
    d = check_designs(designs, fixed_zero=False)  # the evaluator checks Eq. 22
    out = outcomes_on(ev, d, pts, chunk)
    return estimate_from(out, pts, None, ev.n_output_steps, confidence=confidence, method=method)


def monte_carlo(
    designs,
    n: int = 256,
    mean=None,
    sigma=None,
    seed: int = 0,
    *,
    evaluator: Evaluator | None = None,
    chunk: int = MC_CHUNK,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """Monte Carlo spread of every output: ``n`` pseudo-random samples
    u ~ N(mean, diag σ²) (``sample_parameters``), common to all designs.

    Args:
      designs: (B, 4, 5) [deg].
      n: number of samples N.
      mean, sigma: as in ``fosm`` (default the evaluator's nominal and 10 % of it).
      seed: seed of the parameter samples.
      evaluator: default the bundled robot in float32; ``make_evaluator(engine="c")``
        (C MuJoCo, values only) works too.
      chunk: rollouts per evaluator call (bounds memory; one compile per size).
      confidence: of the feasible fraction's exact lower bound.

    Returns:
      ``Estimate`` (method "monte-carlo"): mean, std (ddof 1), standing and feasible
      fractions, the bound, the samples as ``points`` (N, n_params) and the raw values.
    """
    ev = evaluator or default_evaluator()
    u, s = mean_and_sigma(ev, mean, sigma)
    samples = sample_parameters(n, u, s, seed, ev.params)
    return sample_estimate(designs, samples, evaluator=ev, confidence=confidence, chunk=chunk,
                           method="monte-carlo")  # fmt: skip


def sigma_point_estimate(designs, mean=None, sigma=None, rule: str = "ut", *,
                         evaluator: Evaluator | None = None) -> Estimate:  # fmt: skip
    """``sigma_points`` of N(mean, diag σ²) (defaults as ``fosm``) for every design in
    one evaluator call → ``Estimate`` with quadrature-weighted moments (``"cd"``: the
    central-difference moments and Gaussian chance of ``central_from``)."""
    ev = evaluator or default_evaluator()
    u, s = mean_and_sigma(ev, mean, sigma)
    pts, w = sigma_points(u, s, rule)
    out = jax.tree_util.tree_map(np.asarray, ev(designs, pts[None]))
    if rule == "cd":
        return central_from(out, pts, ev.n_output_steps)
    return estimate_from(out, pts, w, ev.n_output_steps, method=f"sigma-{rule}")
