"""The deterministic objective of the paper (Eqs. 16–21 as corrected in docs/annealing.md).

Pure functions of an ``Outcome`` (any batch shape).  A NaN anywhere in an
outcome, or a failed rollout, can never look good: the objective is +inf for
non-finite outcomes and the penalty h_1 = 240 − N_s grows with the fall.

JAX-free at import: the functions compute with numpy on numpy outcomes (the C engine)
and with ``jax.numpy`` on JAX arrays or tracers (the MJX evaluator, inside ``jax.jit``).
``Evaluation`` is what every objective of ``search.run`` returns.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_gait.outcome import N_OUTPUT_STEPS

X_LIMIT_MM = 30.0  #: |X_d| ≤ 30 mm (g_1)
R_LIMIT_DEG = 5.0  #: |R_d| ≤ 5° (g_2)
Z_MIN_MM = 200.0  #: Z_h ≥ 200 mm (g_3)
GAMMA = 1.0  #: penalty coefficient γ (Eq. 16)
#: the height's scale in ``margin`` [mm]: the standing hip height (215.9 mm,
#: ``model.STANDING_HIP_HEIGHT_MM``) above the limit, so a robot that ends upright has m_z ≈ 1
Z_SCALE_MM = 15.9


class Evaluation(NamedTuple):
    """What an objective returns for a batch of N designs (``search.run``'s input)."""

    value: np.ndarray  # (N,) objective F (inf for NaN)
    feasible: np.ndarray  # (N,) bool
    outcome: dict  # name -> (N,) arrays: the outputs to record in the history


def _xp(*values):
    """``jax.numpy`` if any value is a JAX array or tracer, else numpy."""
    for v in values:
        if type(v).__module__.startswith(("jax", "jaxlib")):
            import jax.numpy as jnp

            return jnp
    return np


class Constraints(NamedTuple):
    """g_j ≤ 0 and h_1 = 0 mean satisfied (docs/annealing.md)."""

    g1: np.ndarray  # |X_d| − 30 [mm]
    g2: np.ndarray  # |R_d| − 5 [deg]
    g3: np.ndarray  # 200 − Z_h [mm]
    h1: np.ndarray  # 240 − N_s [steps]


def constraints(out, n_steps: int = N_OUTPUT_STEPS) -> Constraints:
    """Eqs. 18–21, Eqs. 18–19 the right way round (docs/deviations.md, item 1)."""
    jnp = _xp(out.y_d, out.x_d, out.r_d, out.z_h, out.n_s)
    return Constraints(
        g1=jnp.abs(out.x_d) - X_LIMIT_MM,
        g2=jnp.abs(out.r_d) - R_LIMIT_DEG,
        g3=Z_MIN_MM - out.z_h,
        h1=jnp.asarray(n_steps - out.n_s).astype(jnp.result_type(out.y_d)),
    )


def margin(out, n_steps: int = N_OUTPUT_STEPS):
    """The normalised margin of one rollout's feasibility (docs/robust.md "A soft chance"):
    m = min((30 − |X_d|)/30, (5 − |R_d|)/5, (Z_h − 200)/15.9) [dimensionless]: the two drifts
    in units of their limits, the height in units of the standing robot's margin above its
    limit (``Z_SCALE_MM``); −inf where the robot fell (N_s < ``n_steps``) or an output is
    not finite.  m ≥ 0 exactly where ``feasible`` holds."""
    c = constraints(out, n_steps)
    jnp = _xp(*c)
    m = jnp.minimum(jnp.minimum(-c.g1 / X_LIMIT_MM, -c.g2 / R_LIMIT_DEG), -c.g3 / Z_SCALE_MM)
    return jnp.where((c.h1 == 0) & _finite(out), m, -jnp.inf)


def penalty(out, n_steps: int = N_OUTPUT_STEPS):
    """P = Σ_j max(g_j, 0) + h_1 (Eq. 17)."""
    c = constraints(out, n_steps)
    jnp = _xp(*c)
    return jnp.maximum(c.g1, 0) + jnp.maximum(c.g2, 0) + jnp.maximum(c.g3, 0) + c.h1


def _finite(out):
    jnp = _xp(out.y_d, out.x_d, out.r_d, out.z_h)
    ok = jnp.isfinite(out.y_d) & jnp.isfinite(out.x_d)
    return ok & jnp.isfinite(out.r_d) & jnp.isfinite(out.z_h)


def objective(out, gamma: float = GAMMA, n_steps: int = N_OUTPUT_STEPS):
    """F = −Y_d + γ P (Eq. 16), to be minimised; +inf for a non-finite outcome."""
    f = -out.y_d + gamma * penalty(out, n_steps)
    jnp = _xp(f)
    return jnp.where(_finite(out) & jnp.isfinite(f), f, jnp.inf)


def feasible(out, n_steps: int = N_OUTPUT_STEPS):
    """All g_j ≤ 0 and h_1 = 0 (and every output finite)."""
    c = constraints(out, n_steps)
    ok = (c.g1 <= 0) & (c.g2 <= 0) & (c.g3 <= 0) & (c.h1 == 0)
    return ok & _finite(out)


# ------------------------------------------------------------------ robust (docs/robust.md)

K_SIGMA = 3.0  #: constraint margin in standard deviations (3σ, docs/robust.md)


class RobustWeights(NamedTuple):
    """Weights of the robust objective f (Eq. 28) and its constraint margin.

    f = (w_mu/s_mu) μ_Yd + variance_sign · (w_var/s_var) σ²_Yd is maximised
    (F = −f + γP is minimised).  ``variance_sign = −1`` penalises the variance
    (robust design, our default); ``+1`` is the printed Eq. 28 (preset
    ``paper-eq28``), which rewards it (docs/deviations.md, item 3).
    """

    w_mu: float = 1.0
    s_mu: float = 1.0  # [mm]
    w_var: float = 1.0
    s_var: float = 1.0  # [mm²]
    variance_sign: float = -1.0
    k_sigma: float = K_SIGMA


DEFAULT_WEIGHTS = RobustWeights()
ROBUST_PRESETS = {
    "default": DEFAULT_WEIGHTS,
    "paper-eq28": RobustWeights(variance_sign=1.0),
}


def robust_constraints(mean, std, n_s, n_steps: int = N_OUTPUT_STEPS, k: float = K_SIGMA):
    """docs/robust.md, with margins on the conservative side (docs/deviations.md, items 2 and 4):
    g_1 = |μ_Xd| + kσ_Xd − 30, g_2 = |μ_Rd| + kσ_Rd − 5, g_3 = 200 − (μ_Zh − kσ_Zh),
    h_1 = 240 − N_s at the nominal floor.  ``mean``/``std`` have fields x_d, r_d, z_h."""
    jnp = _xp(mean.y_d, mean.x_d, mean.r_d, mean.z_h, std.x_d, std.r_d, std.z_h, n_s)
    return Constraints(
        g1=jnp.abs(mean.x_d) + k * std.x_d - X_LIMIT_MM,
        g2=jnp.abs(mean.r_d) + k * std.r_d - R_LIMIT_DEG,
        g3=Z_MIN_MM - (mean.z_h - k * std.z_h),
        h1=(n_steps - jnp.asarray(n_s)).astype(jnp.result_type(mean.y_d)),
    )


def robust_f(mean_y, std_y, w: RobustWeights = DEFAULT_WEIGHTS):
    """f = (w_μ/s_μ) μ_Yd ± (w_v/s_v) σ²_Yd (Eq. 28, sign from ``w.variance_sign``)."""
    return (w.w_mu / w.s_mu) * mean_y + w.variance_sign * (w.w_var / w.s_var) * std_y**2


def robust_objective(
    mean, std, n_s, w: RobustWeights = DEFAULT_WEIGHTS, gamma: float = GAMMA,
    n_steps: int = N_OUTPUT_STEPS,
):  # fmt: skip
    """F = −f + γ P with the 3σ constraints; +inf if anything is non-finite (a
    design that falls at the nominal floor has σ = inf, so F = inf)."""
    c = robust_constraints(mean, std, n_s, n_steps, w.k_sigma)
    jnp = _xp(*c, std.y_d)
    p = jnp.maximum(c.g1, 0) + jnp.maximum(c.g2, 0) + jnp.maximum(c.g3, 0) + c.h1
    f = -robust_f(mean.y_d, std.y_d, w) + gamma * p
    ok = _finite(mean) & _finite(std) & jnp.isfinite(f)
    return jnp.where(ok, f, jnp.inf)


def robust_feasible(mean, std, n_s, n_steps: int = N_OUTPUT_STEPS, k: float = K_SIGMA):
    """Every 3σ constraint met and the nominal rollout standing (N_s = 240)."""
    c = robust_constraints(mean, std, n_s, n_steps, k)
    ok = (c.g1 <= 0) & (c.g2 <= 0) & (c.g3 <= 0) & (c.h1 == 0)
    return ok & _finite(mean) & _finite(std)


def deterministic_objective(evaluate, env=(0.1, 0.1), gamma: float = GAMMA):
    """The host-side objective of ``search.run`` for the deterministic stage:
    F = −Y_d + γP (Eq. 16) of designs (N, 4, 5) on one floor ``env`` (friction,
    restitution), through the batched evaluator ``evaluate``.

    Returns ``f(designs) -> Evaluation`` recording Y_d, X_d, Z_h [mm],
    R_d [deg] and N_s of every design.
    """
    import jax

    n = evaluate.n_output_steps

    @jax.jit
    def score(out):
        return objective(out, gamma, n), feasible(out, n)

    env = np.asarray(env, float)

    def f(designs):
        out = evaluate(np.asarray(designs), env)
        value, ok = score(out)
        fields = {k: np.asarray(getattr(out, k)) for k in ("y_d", "x_d", "r_d", "z_h", "n_s")}
        return Evaluation(np.asarray(value), np.asarray(ok), fields)

    return f
