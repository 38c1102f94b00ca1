"""Import ``mujoco.mjx`` once, quietly, with forward-mode derivatives safe at zero friction.

1. ``mujoco.mjx`` prints "Failed to import warp" when the optional Warp backend
   is absent; we only use ``impl="jax"``, so that output is swallowed.
2. MJX's elliptic-cone line search takes ``jnp.sqrt`` of the squared tangential
   contact force (and of a product of cost terms), which is exactly 0 for
   contacts that carry no friction — the inactive torso contact, a lifted foot.
   The derivative of √x at 0 is infinite, so ``jax.jacfwd`` through
   ``mjx.step`` returns NaN from the very first step.  We give the solver module
   a ``sqrt`` whose value is ``jnp.sqrt`` unchanged and whose JVP is 0 at x = 0
   (the one-sided limit of nothing happening there).  Simulated values are
   bit-identical; only NaN tangents become finite.  Checked by
   ``tests/test_floor.py::test_floor_parameters_are_traced_in_mjx``.
"""

import contextlib
import io
import types

import jax
import jax.numpy as jnp

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
    from mujoco.mjx._src import solver as _solver


@jax.custom_jvp
def safe_sqrt(x):
    """``jnp.sqrt`` with a JVP of 0 where x = 0 (instead of inf · 0 = NaN)."""
    return jnp.sqrt(x)


@safe_sqrt.defjvp
def _safe_sqrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = jnp.sqrt(x)
    pos = x > 0
    return y, jnp.where(pos, dx / (2 * jnp.where(pos, y, 1)), jnp.zeros_like(dx))


class _JnpWithSafeSqrt(types.ModuleType):
    def __getattr__(self, name):
        return getattr(jnp, name)


_jp = _JnpWithSafeSqrt("jax.numpy (mjx_gait safe sqrt)")
_jp.sqrt = safe_sqrt
if getattr(_solver, "jp", None) is jnp:
    _solver.jp = _jp
