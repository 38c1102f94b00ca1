"""The deterministic objective of the paper (SPEC §6, Eqs. 16–21 as corrected there).

Pure functions of an ``Outcome`` (any batch shape).  A NaN anywhere in an
outcome, or a failed rollout, can never look good: the objective is +inf for
non-finite outcomes and the penalty h_1 = 240 − N_s grows with the fall.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from mjx_gait.rollout import N_OUTPUT_STEPS

X_LIMIT_MM = 30.0  #: |X_d| ≤ 30 mm (g_1)
R_LIMIT_DEG = 5.0  #: |R_d| ≤ 5° (g_2)
Z_MIN_MM = 200.0  #: Z_h ≥ 200 mm (g_3)
GAMMA = 1.0  #: penalty coefficient γ (Eq. 16)


class Constraints(NamedTuple):
    """g_j ≤ 0 and h_1 = 0 mean satisfied (SPEC §6)."""

    g1: jnp.ndarray  # |X_d| − 30 [mm]
    g2: jnp.ndarray  # |R_d| − 5 [deg]
    g3: jnp.ndarray  # 200 − Z_h [mm]
    h1: jnp.ndarray  # 240 − N_s [steps]


def constraints(out, n_steps: int = N_OUTPUT_STEPS) -> Constraints:
    """Eqs. 18–21 with the inequalities of Eqs. 18–19 the right way round (SPEC §9.1)."""
    return Constraints(
        g1=jnp.abs(out.x_d) - X_LIMIT_MM,
        g2=jnp.abs(out.r_d) - R_LIMIT_DEG,
        g3=Z_MIN_MM - out.z_h,
        h1=(n_steps - out.n_s).astype(jnp.result_type(out.y_d)),
    )


def penalty(out, n_steps: int = N_OUTPUT_STEPS):
    """P = Σ_j max(g_j, 0) + h_1 (Eq. 17)."""
    c = constraints(out, n_steps)
    return jnp.maximum(c.g1, 0) + jnp.maximum(c.g2, 0) + jnp.maximum(c.g3, 0) + c.h1


def _finite(out):
    ok = jnp.isfinite(out.y_d) & jnp.isfinite(out.x_d)
    return ok & jnp.isfinite(out.r_d) & jnp.isfinite(out.z_h)


def objective(out, gamma: float = GAMMA, n_steps: int = N_OUTPUT_STEPS):
    """F = −Y_d + γ P (Eq. 16), to be minimised; +inf for a non-finite outcome."""
    f = -out.y_d + gamma * penalty(out, n_steps)
    return jnp.where(_finite(out) & jnp.isfinite(f), f, jnp.inf)


def feasible(out, n_steps: int = N_OUTPUT_STEPS):
    """All g_j ≤ 0 and h_1 = 0 (and every output finite)."""
    c = constraints(out, n_steps)
    ok = (c.g1 <= 0) & (c.g2 <= 0) & (c.g3 <= 0) & (c.h1 == 0)
    return ok & _finite(out)
