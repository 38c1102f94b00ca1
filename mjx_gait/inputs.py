"""Input checks shared by the engines (MJX ``evaluator`` and C ``engine_c``): the
same bad input gets the same one-line ``ValueError`` whichever engine runs it.  JAX-free."""

from __future__ import annotations

import sys

import numpy as np

from mjx_gait.gait import FIXED_ZERO, fixed_zero_error
from mjx_gait.params import FLOOR


def is_tracer(x) -> bool:
    """True for a JAX tracer (a call from inside the user's jit, vmap or jacfwd); False,
    without importing JAX, while JAX is not imported (no tracer can exist then)."""
    jax = sys.modules.get("jax")
    return jax is not None and isinstance(x, jax.core.Tracer)


def check_designs(designs, fixed_zero: bool = True) -> np.ndarray:
    """Validate a batch of designs: shape (B, 4, 5), finite and, with ``fixed_zero``,
    b_1 = d_1 = e_1 = 0 (Eq. 22; ``False`` for rollouts of other gaits,
    ``Evaluator.from_rollout``).  Returns float64 numpy.  The bounds (Eqs. 23–26)
    are not checked: the evaluator runs designs outside them too."""
    d = np.asarray(designs, dtype=float)
    if d.ndim == 2 and d.shape == (4, 5):
        raise ValueError("designs must be a batch (B, 4, 5); for one design pass design[None]")
    if d.ndim != 3 or d.shape[1:] != (4, 5) or d.shape[0] == 0:
        raise ValueError(f"designs must have shape (B, 4, 5) with B >= 1, got {d.shape}")
    if not np.all(np.isfinite(d)):
        b, i, j = np.argwhere(~np.isfinite(d))[0]
        raise ValueError(f"designs[{b}] GF_{i + 1} {'abcde'[j]}_{i + 1} is not finite")
    if fixed_zero:
        rows, cols = zip(*FIXED_ZERO, strict=True)
        bad = np.flatnonzero(np.any(np.abs(d[:, rows, cols]) > 1e-9, axis=1))
        if bad.size:
            raise ValueError(fixed_zero_error(d[bad[0]], f"designs[{bad[0]}]"))
    return d


def check_env(env, n_designs: int, params=FLOOR) -> np.ndarray:
    """Validate floors ``env`` against B designs and the uncertain ``params``
    (default friction, restitution); returns it as numpy (n,), (B, n) or (B|1, P, n)."""
    n = len(params)
    names = ", ".join(p.name for p in params)
    try:
        e = np.asarray(env, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"env must be an array of ({names}) values") from None
    if e.shape[-1:] != (n,) or e.ndim not in (1, 2, 3):
        raise ValueError(
            f"env must be ({n},), (B, {n}), (B, P, {n}) or (1, P, {n}) of ({names}); "
            f"got shape {e.shape}"
        )
    if e.ndim == 2 and e.shape[0] != n_designs:
        raise ValueError(
            f"env (B, 2) must have one floor per design (B = {n_designs}), got {e.shape}; "
            "for a common set of P floors pass env[None] with shape (1, P, 2)"
        )
    if e.ndim == 3 and e.shape[0] not in (1, n_designs):
        raise ValueError(f"env (B, P, 2) needs B = {n_designs} or 1, got {e.shape}")
    if e.ndim == 3 and e.shape[1] == 0:
        raise ValueError("env has no floors (P = 0)")
    for i, p in enumerate(params):
        if p.check is not None:
            p.check(e[..., i])
    return e
