"""The one evaluator interface that both engines satisfy (docs/api.md).

``make_evaluator()`` returns the MJX evaluator (``evaluator.Evaluator``: batched, sharded,
differentiable); ``make_evaluator(engine="c")`` the C MuJoCo one (``engine_c.CEvaluator``:
values only).  Code that takes "an evaluator" (estimators, studies, the pipeline) relies on
this protocol only and asks ``gives_jacobians`` instead of branching on the class or on
attribute lookups.  JAX-free.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

ENGINES = ("jax", "c")  #: ``make_evaluator(engine=)``


@runtime_checkable
class Evaluator(Protocol):
    """What every evaluator offers.

    Attributes:
      engine: ``"jax"`` (MJX) or ``"c"`` (C MuJoCo).
      gives_jacobians: True when ``jax.jacfwd`` runs through it (FOSM,
        ``uncertainty.values_and_jacobians``); False for values only.
      params: the uncertain parameters each env row holds, in order.
      n_params: ``len(params)``.
      nominal: (n_params,) nominal value of each parameter.
      n_output_steps: 0.02 s steps per rollout (240 = 4.8 s).

    The call: ``evaluator(designs (B, 4, 5) [deg], env (n,) | (B, n) | (B, P, n) |
    (1, P, n)) -> Outcome`` with leaves (B,) or (B, P).
    """

    engine: str
    gives_jacobians: bool
    params: tuple
    n_output_steps: int

    @property
    def n_params(self) -> int: ...

    @property
    def nominal(self) -> np.ndarray: ...

    def __call__(self, designs, env): ...


class ParamsMixin:
    """``n_params`` and ``nominal`` from ``self.params``, shared by both engines."""

    params: tuple

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def nominal(self) -> np.ndarray:
        """Nominal value of each uncertain parameter, (n_params,)."""
        return np.array([p.nominal for p in self.params], dtype=float)
