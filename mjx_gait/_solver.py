"""MJX's Newton constraint solver, restructured for a model whose constraints are all
elliptic contacts of condim 3 (the bundled robot: the soles' floor contacts).

``mujoco.mjx._src.solver.solve`` is generic: it walks the contacts in Python,
gathers and scatters their rows one slice at a time, and builds the cone Hessian
as a dense ``nefc × nefc`` matrix with one update per contact.  On a CPU each of
those small operations is a separate XLA kernel, run for every lane of every
physics step, so the solver is most of a step's cost (docs/performance.md
"A solver for condim-3 contacts").  When every constraint row belongs to a
condim-3 contact and contact ``i`` owns rows ``3i..3i+2`` (what MJX builds when a
model has no equality, friction-loss or limit rows), the rows reshape to
``(ncon, 3)`` and every step of MJX's algorithm becomes a few batched array
operations.

This is the same algorithm, step for step: the warm start (the cheaper of
``qacc_warmstart`` and ``qacc_smooth``), the elliptic cone's three zones
(``_update_constraint``), the Newton Hessian ``M + Jᵀ (D·active + H_cone) J`` and
its Cholesky solve (``_update_gradient``), the bracketing line search of
``opt.ls_iterations`` steps with its acceptance tolerance (``_linesearch``), and
the stopping rule (``opt.iterations``, improvement or gradient below
``opt.tolerance`` scaled by the trace of M), plus one round-off stop (below).
Otherwise only the order of floating-point sums differs, so the solution agrees
with MJX's to round-off (``tests/test_solver.py``).  The line search runs as a
``while_loop`` instead of MJX's fixed-length ``scan`` of ``cond``s; a finished lane
keeps its values either way.

Stopping.  MJX stops on an iteration limit, or when the cost's improvement or the
gradient's norm, each divided by the trace of M, falls below ``opt.tolerance``
(1e-10 for the bundled robot).  In float32 that tolerance is below what the
gradient ``M qacc - qfrc_smooth - qfrc_constraint`` can resolve, so after the one
exact Newton step of a typical physics step MJX runs a second iteration that gains
nothing and then stops on the improvement.  This solver also stops once
``|grad| < 8 eps (|M qacc| + |qfrc_smooth| + |qfrc_constraint|)``: the gradient is
then round-off of its own terms and a further step would move ``qacc`` by noise.
It is the one deliberate difference from MJX; in float64 the floor lies orders of
magnitude below the tolerance, so there it never decides.  Its effect on outcomes
is measured in docs/performance.md ("A solver for condim-3 contacts", "The round-off stop").

``solve(m, d)`` falls back to MJX's own solver for any model outside that case.
"""

from __future__ import annotations

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco.mjx._src import solver as _mjx_solver
from mujoco.mjx._src import support
from mujoco.mjx._src.types import ConeType, DisableBit, SolverType

_MINVAL = mujoco.mjMINVAL
#: MJX's own solver, as imported (mjx_gait._mjx imports this module before it swaps
#: ``solver.solve`` while a rollout is traced)
MJX_SOLVE = _mjx_solver.solve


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


def applies(m, d) -> bool:
    """True when ``solve`` runs the restructured solver for (m, d) (decided at trace time)."""
    impl = d._impl
    if m.opt.solver != SolverType.NEWTON or m.opt.cone != ConeType.ELLIPTIC:
        return False
    if impl.ne or impl.nf or impl.nl:
        return False
    if m.opt.iterations < 2:
        return False
    dim = np.asarray(impl.contact.dim)
    adr = np.asarray(impl.contact.efc_address)
    ncon = dim.size
    return (
        ncon > 0
        and bool(np.all(dim == 3))
        and np.array_equal(adr, 3 * np.arange(ncon))
        and impl.efc_J.shape[-2] == 3 * ncon
    )


def _norm_rows(x):
    """``mujoco.mjx._src.math.norm`` of each row: 0 where the row is all within 1e-8 of 0."""
    zero = jnp.all(jnp.abs(x) <= 1e-8, axis=-1)
    x = jnp.where(zero[..., None], jnp.ones_like(x), x)
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.sum(x * x, axis=-1)))


class _Problem:
    """The solve's constant arrays in the contact layout."""

    def __init__(self, m, d):
        impl = d._impl
        ncon = impl.contact.dim.size
        self.J = impl.efc_J.reshape(ncon, 3, m.nv)  # (C, 3, nv)
        self.D = impl.efc_D.reshape(ncon, 3)
        self.aref = impl.efc_aref.reshape(ncon, 3)
        friction = impl.contact.friction[:, :2]  # (C, 2): the two tangential coefficients
        mu = impl.contact.friction[:, 0] / jnp.sqrt(m.opt.impratio)
        self.friction = friction
        self.mu = mu
        self.fri = jnp.concatenate((mu[:, None], friction), axis=1)  # (C, 3)
        self.dm = self.D[:, 0] / jnp.maximum(mu * mu * (1 + mu * mu), _MINVAL)
        self.M = support.full_m(m, d)
        self.qfrc_smooth = d.qfrc_smooth
        self.qacc_smooth = d.qacc_smooth
        self.trace = jnp.maximum(_MINVAL, jnp.trace(self.M)) if m.nv else jnp.array(_MINVAL)

    def jmul(self, v):  # J v: (nv,) -> (C, 3)
        return jnp.einsum("crv,v->cr", self.J, v)

    def jtmul(self, f):  # Jᵀ f: (C, 3) -> (nv,)
        return jnp.einsum("crv,cr->v", self.J, f)


def _constraint(p: _Problem, qacc, jaref, ma):
    """``_update_constraint`` at ``qacc``, with the cone Hessian (Newton), and the gradient."""
    u = jaref * p.fri  # (C, 3)
    mu, n = p.mu, u[:, 0]
    t = _norm_rows(u[:, 1:])
    bottom = ((t <= 0) & (n < 0)) | ((t > 0) & ((mu * n + t) <= 0))
    middle = (t > 0) & (n < mu * t) & ((mu * n + t) > 0)
    active = jnp.broadcast_to(bottom[:, None], u.shape)
    force = p.D * -jaref * active
    cost = 0.5 * jnp.sum(p.D * jaref * jaref * active)
    nmt = n - mu * t
    cost = cost + 0.5 * jnp.sum(p.dm * nmt * nmt * middle)
    fn = -p.dm * nmt * mu * middle
    ff = -fn / (t + ~middle * _MINVAL)
    force = force + jnp.concatenate((fn[:, None], ff[:, None] * u[:, 1:] * p.friction), axis=1)
    qfrc = p.jtmul(force)
    gauss = 0.5 * jnp.dot(ma - p.qfrc_smooth, qacc - p.qacc_smooth)
    # the cone Hessian; _hessian_solve adds D·active and maps it through J
    tc = jnp.maximum(t, _MINVAL)
    ttt = jnp.maximum(tc * tc * tc, _MINVAL)
    h = (mu * n / ttt)[:, None, None] * u[:, :, None] * u[:, None, :]
    h = h + (mu * mu - mu * n / tc)[:, None, None] * jnp.eye(3, dtype=u.dtype)
    h0 = jnp.concatenate((jnp.ones_like(mu)[:, None], -(mu / tc)[:, None] * u[:, 1:]), axis=1)
    h = h.at[:, 0, :].set(h0).at[:, :, 0].set(h0)
    h = h * (p.dm[:, None, None] * p.fri[:, :, None] * p.fri[:, None, :])
    h = h * middle[:, None, None]
    c = h + jnp.eye(3, dtype=u.dtype) * (p.D * active)[:, :, None]
    return dict(
        u=u,
        cone=c,
        force=force,
        qfrc=qfrc,
        cost=cost + gauss,
        gauss=gauss,
        grad=ma - p.qfrc_smooth - qfrc,
    )


def _hessian_solve(p: _Problem, cone, grad):
    """``_update_gradient`` (Newton): H⁻¹ grad, H = M + Jᵀ (D·active + H_cone) J."""
    h = p.M + jnp.einsum("cri,crs,csj->ij", p.J, cone, p.J)
    h = (h + h.T) * 0.5
    return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(h), grad)


def _linesearch(m, p: _Problem, st, search):
    """``_linesearch``: MJX's bracketing Newton line search along ``search``.

    The three trial points of an iteration are evaluated as one batch."""
    jaref, u = st["jaref"], st["u"]
    smag = _norm_rows(search[None])[0] * p.trace
    gtol = m.opt.tolerance * m.opt.ls_tolerance * smag
    mv = p.M @ search
    jv = p.jmul(search)
    quad_gauss = jnp.stack(
        (
            st["gauss"],
            jnp.dot(search, st["ma"]) - jnp.dot(search, p.qfrc_smooth),
            0.5 * jnp.dot(search, mv),
        )
    )
    quad = jnp.stack((0.5 * jaref * jaref, jv * jaref, 0.5 * jv * jv), axis=-1) * p.D[..., None]
    quad = jnp.sum(quad, axis=1)  # (C, 3): each contact's rows summed into its normal row
    v = jv * p.fri
    uu = jnp.sum(u[:, 1:] * u[:, 1:], axis=1)
    v0 = v[:, 0]
    uv = jnp.sum(u[:, 1:] * v[:, 1:], axis=1)
    vv = jnp.sum(v[:, 1:] * v[:, 1:], axis=1)
    mu, u0, dm0 = p.mu, u[:, 0], p.dm

    def points(alpha):  # (k,) step sizes -> (k, 4): alpha, cost, deriv_0, deriv_1
        a = alpha[:, None]
        n = u0 + a * v0
        tsqr = uu + a * (2 * uv + a * vv)
        t = safe_sqrt(tsqr)  # as MJX's solver module gets it (mjx_gait._mjx)
        bottom = ((tsqr <= 0) & (n < 0)) | ((tsqr > 0) & ((mu * n + t) <= 0))
        middle = (tsqr > 0) & (n < (mu * t)) & ((mu * n + t) > 0)
        qt = quad_gauss + jnp.sum(bottom[:, :, None] * quad, axis=1)
        t = t + (t == 0) * _MINVAL
        tsqr = tsqr + (tsqr == 0) * _MINVAL
        t1 = (uv + a * vv) / t
        t2 = vv / t - (uv + a * vv) * t1 / tsqr
        dm = dm0 * middle
        nmt = n - mu * t
        cost = 0.5 * jnp.sum(dm * nmt * nmt, axis=1)
        d0 = jnp.sum(dm * nmt * (v0 - mu * t1), axis=1)
        d1 = jnp.sum(dm * ((v0 - mu * t1) ** 2 - nmt * mu * t2), axis=1)
        cost = cost + alpha * alpha * qt[:, 2] + alpha * qt[:, 1] + qt[:, 0]
        d0 = d0 + 2 * alpha * qt[:, 2] + qt[:, 1]
        d1 = d1 + 2 * qt[:, 2] + (qt[:, 2] == 0) * _MINVAL
        return jnp.stack((alpha, cost, d0, d1), axis=1)

    p0 = points(jnp.zeros((1,), search.dtype))[0]
    rows_0 = jnp.maximum(p0[1] - quad_gauss[0], 0.0)
    rows_2 = jnp.maximum(0.5 * p0[3] - quad_gauss[2], 0.0)
    dmag = 2.0 * jnp.sqrt(rows_0 * rows_2) + jnp.abs(quad_gauss[1])
    gtol_accept = jnp.maximum(gtol, 8 * jnp.finfo(dmag.dtype).eps * dmag)

    def in_bracket(x, y):
        return (x < y) & (y < 0) | (x > y) & (y > 0)

    def converged(q):
        return (jnp.abs(q[..., 2]) < gtol_accept) & (q[..., 1] < p0[1])

    def cond(c):
        lo, hi, swap, it = c
        done = (it >= m.opt.ls_iterations) | ~swap | converged(lo) | converged(hi)
        return ~done

    def body(c):
        lo, hi, _, it = c
        cand = points(
            jnp.stack((lo[0] - lo[2] / lo[3], hi[0] - hi[2] / hi[3], 0.5 * (lo[0] + hi[0])))
        )
        lo_next, hi_next, mid = cand[0], cand[1], cand[2]
        s1 = in_bracket(lo[2], lo_next[2])
        lo = jnp.where(s1, lo_next, lo)
        s2 = in_bracket(lo[2], mid[2])
        lo = jnp.where(s2, mid, lo)
        s3 = in_bracket(lo[2], hi_next[2])
        lo = jnp.where(s3, hi_next, lo)
        s4 = in_bracket(hi[2], hi_next[2]) | ((hi[2] < 0) & (hi_next[2] > 0))
        hi = jnp.where(s4, hi_next, hi)
        s5 = in_bracket(hi[2], mid[2])
        hi = jnp.where(s5, mid, hi)
        s6 = in_bracket(hi[2], lo_next[2])
        hi = jnp.where(s6, lo_next, hi)
        swap = s1 | s2 | s3 | s4 | s5 | s6
        ok = converged(cand)
        best = cand[jnp.argmin(jnp.where(ok, cand[:, 1], jnp.inf))]
        done = ok.any()
        lo = jnp.where(done, best, lo)
        hi = jnp.where(done, best, hi)
        return lo, hi, swap & ~done, it + 1

    first = points(p0[:1] - p0[2:3] / p0[3:4])[0]
    less = first[2] < p0[2]
    hi = jnp.where(less, p0, first)
    lo = jnp.where(less, first, p0)
    lo, hi, _, _ = jax.lax.while_loop(cond, body, (lo, hi, jnp.array(True), jnp.array(0)))
    improved = (lo[1] < p0[1]) | (hi[1] < p0[1])
    alpha = jnp.where(lo[1] < hi[1], lo[0], hi[0]) * improved
    return st["qacc"] + search * alpha, st["ma"] + mv * alpha, jaref + jv * alpha


#: the round-off stop's factor, in units of the working precision's eps (8: a few
#: roundings for each of the sums behind the gradient; ``_solve_state``)
ROUNDOFF_ULPS = 8


def solve(m, d):
    """``mjx._src.solver.solve`` with the same result; see the module docstring."""
    if not applies(m, d):
        return MJX_SOLVE(m, d)
    st = _solve_state(m, d, ROUNDOFF_ULPS)  # read when traced: 0 gives MJX's rule
    return d.tree_replace(
        {
            "qfrc_constraint": st["qfrc"],
            "qacc": st["qacc"],
            "_impl.efc_force": st["force"].reshape(-1),
        }
    )


def _solve_state(m, d, roundoff_ulps: float):
    """The solver's final state (a dict; ``niter``: Newton iterations run).

    ``roundoff_ulps``: the round-off stop's factor (module docstring, "Stopping");
    0 turns the stop off, which leaves MJX's rule alone."""
    p = _Problem(m, d)
    qacc = d.qacc_smooth
    if not m.opt.disableflags & DisableBit.WARMSTART:

        def cost(q):  # Context.create(grad=False).cost; the unused outputs are dropped by XLA
            return _constraint(p, q, p.jmul(q) - p.aref, p.M @ q)["cost"]

        cost = jax.vmap(cost)(jnp.stack((d.qacc_warmstart, d.qacc_smooth)))
        qacc = jnp.where(cost[0] < cost[1], d.qacc_warmstart, d.qacc_smooth)

    def update(qacc, jaref, ma, prev_cost, niter):
        con = _constraint(p, qacc, jaref, ma)
        return dict(con, qacc=qacc, jaref=jaref, ma=ma, prev_cost=prev_cost, niter=niter)

    jaref = p.jmul(qacc) - p.aref
    st = update(qacc, jaref, p.M @ qacc, jnp.array(jnp.inf, qacc.dtype), jnp.array(0))

    eps = jnp.finfo(qacc.dtype).eps

    def cond(st):
        improvement = (st["prev_cost"] - st["cost"]) / p.trace
        grad = _norm_rows(st["grad"][None])[0]
        done = (st["niter"] >= m.opt.iterations) | (improvement < m.opt.tolerance)
        done = done | (grad / p.trace < m.opt.tolerance)
        # the round-off stop: grad = M qacc - qfrc_smooth - qfrc_constraint cannot be
        # resolved below the round-off of its three terms, so a further iteration can
        # only move qacc by noise (module docstring, "Stopping")
        floor = _norm_rows(jnp.stack((st["ma"], p.qfrc_smooth, st["qfrc"])))
        return ~(done | (grad < roundoff_ulps * eps * jnp.sum(floor)))

    def body(st):
        # MJX computes H⁻¹ grad at the end of each iteration; here it is computed at the
        # start of the next, so the last iteration skips a factorisation nobody uses
        search = -_hessian_solve(p, st["cone"], st["grad"])
        qacc, ma, jaref = _linesearch(m, p, st, search)
        return update(qacc, jaref, ma, st["cost"], st["niter"] + 1)

    return jax.lax.while_loop(cond, body, st)
