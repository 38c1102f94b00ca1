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
3. ``implicit_solver_tangents()``: while a rollout is traced, MJX's constraint
   solver gets tangents from the implicit function theorem instead of being
   differentiated through its Newton and line-search iterations (below).
4. Every float32 rollout the package traces takes its constraint-solver values
   from ``mjx_gait._solver`` (MJX's algorithm, vectorized for condim-3 contacts;
   MJX's own solver for other models and in float64): ``vectorized_solve``.
"""

import contextlib
import io
import threading
import types

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
    from mujoco.mjx._src import solver as _solver

from mjx_gait import _solver as vectorized  # before any swap of solver.solve below
from mjx_gait._solver import safe_sqrt


class _JnpWithSafeSqrt(types.ModuleType):
    def __getattr__(self, name):
        return getattr(jnp, name)


_jp = _JnpWithSafeSqrt("jax.numpy (mjx_gait safe sqrt)")
_jp.sqrt = safe_sqrt
if getattr(_solver, "jp", None) is jnp:
    _solver.jp = _jp


# ------------------------------------------------------------ implicit solver tangents

_unrolled_solve = _solver.solve
_patch_lock = threading.RLock()


#: "vectorized" (``mjx_gait._solver``) or "mjx" (MJX's ``solver.solve``), read when a
#: rollout is traced; benchmarks/throughput.py --mjx-solver times the latter (with the
#: traced-program store off: its key does not see this switch)
VALUES_SOLVER = "vectorized"


def vectorized_solve(m, d):
    """The values solver: ``mjx_gait._solver.solve`` (MJX's algorithm in the contact
    layout) where it applies, in float32; MJX's own ``solver.solve`` elsewhere.

    float64 is the precision in which derivatives are checked against finite
    differences and MJX against C MuJoCo, so it keeps MJX's own solver: those
    checks check MJX itself.  The two solvers' equality is checked in float64
    directly (``tests/test_solver.py``).  Central differences at 1e-6 in friction
    sit at the rollouts' noise floor of a few 1e-9 mm, which the two solvers
    reach by different round-off (docs/performance.md)."""
    if VALUES_SOLVER == "mjx" or d.qacc.dtype == jnp.float64:
        return _unrolled_solve(m, d)
    return vectorized.solve(m, d)


def _fields(d):
    return d.qacc, d.qfrc_constraint, d._impl.efc_force


def implicit_solve(m, d):
    """``solver.solve`` with the same values and implicit-function-theorem tangents.

    The solver minimises the convex constraint cost over qacc; at its minimum the
    cost's gradient g(qacc, θ) = M qacc − qfrc_smooth − Jᵀ f(J qacc − aref) is 0,
    so a tangent of the inputs θ moves the solution by

        qacc' = −H⁻¹ (∂g/∂θ) θ'

    with H the solver's own Newton Hessian at the solution (M + Jᵀ C J, the
    cone's second derivatives included).  ``qfrc_constraint'`` and ``efc_force'``
    follow from qacc' by the chain rule.  One Hessian factorisation and one
    triangular solve per tangent replace forward-mode through up to
    ``opt.iterations`` Newton steps of ``opt.ls_iterations`` line-search steps
    each.  Both are the derivative of the converged solution; they differ by
    the solver's residual (measured in float64 over 0.6 s of walking: 1e-8
    relative for friction, 6e-6 for the small restitution slopes; the
    central-difference check of ``tests/test_uncertainty.py``
    holds for either).
    """
    leaves, treedef = jax.tree_util.tree_flatten((m, d))
    # only traced leaves enter the custom-JVP function; MJX needs the rest as is
    # (numpy index arrays drive Python loops inside the solver)
    idx = [i for i, x in enumerate(leaves) if isinstance(x, jax.core.Tracer)]

    def rebuild(dyn):
        ls = list(leaves)
        for i, x in zip(idx, dyn, strict=True):
            ls[i] = x
        return jax.tree_util.tree_unflatten(treedef, ls)

    def residual(dyn, qacc):
        m, d = rebuild(dyn)
        ctx = _solver.Context.create(m, d.replace(qacc=qacc), grad=False)
        grad = ctx.Ma - d.qfrc_smooth - ctx.qfrc_constraint
        return grad, ctx.qfrc_constraint, ctx.efc_force

    @jax.custom_jvp
    def solve(dyn):
        return _fields(vectorized_solve(*rebuild(dyn)))

    @solve.defjvp
    def solve_jvp(primals, tangents):
        (dyn,), (tdyn,) = primals, tangents
        m, d = rebuild(dyn)
        out = _fields(vectorized_solve(m, d))
        qacc = out[0]
        zeros = jnp.zeros_like(qacc)
        _, (dg, _, _) = jax.jvp(residual, (dyn, qacc), (tdyn, zeros))
        # H⁻¹ dg with MJX's Newton Hessian at the solution: _update_gradient
        # computes H⁻¹ (Ma − qfrc_smooth − qfrc_constraint), so pass Ma = dg, 0, 0.
        ctx = _solver.Context.create(m, d.replace(qacc=qacc), grad=False)
        ctx = ctx.replace(Ma=dg, qfrc_constraint=zeros)
        t_qacc = -_solver._update_gradient(m, d.replace(qfrc_smooth=zeros), ctx).Mgrad
        _, (_, t_qfrc, t_efc) = jax.jvp(residual, (dyn, qacc), (tdyn, t_qacc))
        return out, (t_qacc, t_qfrc, t_efc)

    qacc, qfrc, efc = solve([leaves[i] for i in idx])
    return d.tree_replace({"qfrc_constraint": qfrc, "qacc": qacc, "_impl.efc_force": efc})


@contextlib.contextmanager
def implicit_solver_tangents(enabled: bool = True):
    """While active (at trace time), ``mjx.step`` uses ``implicit_solve``.

    MJX looks ``solver.solve`` up when a step is traced, so the swap affects
    only functions traced inside the block; compiled functions keep what they
    were traced with.  The lock keeps two threads from tracing with the swap
    half done; nested blocks are fine.
    """
    with _patch_lock:
        previous = _solver.solve
        _solver.solve = implicit_solve if enabled else vectorized_solve
        try:
            yield
        finally:
            _solver.solve = previous
