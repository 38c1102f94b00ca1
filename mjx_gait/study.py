"""The evaluator in your own study: outcome maps over one or two uncertain parameters.

    grid = study.sweep(designs, {"friction": np.linspace(0.05, 0.5, 10),
                                 "restitution": np.linspace(0.05, 0.5, 10)})
    grid.outcome.y_d  # (B, 10, 10) mm; grid.feasible (B, 10, 10) bool

Every design runs on every grid point in **one** evaluator call (the grid is the
common set of P parameter vectors, ``env`` shape (1, P, n)); parameters not on
the grid stay at their nominal value.  ``mjx_gait.plots.map_figure`` and
``sweep_figure`` draw the result.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from mjx_gait import objective
from mjx_gait.evaluator import Evaluator, make_evaluator
from mjx_gait.rollout import Outcome


class Grid(NamedTuple):
    """Outcomes of B designs on a grid of parameter values.

    Fields:
      axes: parameter name -> (n_i,) values, in grid-axis order.
      outcome: ``Outcome`` with leaves (B, n_1[, n_2]) (numpy).
      feasible: (B, n_1[, n_2]) bool, every deterministic constraint met (docs/annealing.md).
      units: parameter name -> unit.
    """

    axes: dict
    outcome: Outcome
    feasible: np.ndarray
    units: dict


def sweep(designs, axes: dict, *, evaluator: Evaluator | None = None) -> Grid:
    """Evaluate designs (B, 4, 5) [deg] on the grid spanned by ``axes``
    (parameter name -> values; one or two names out of ``evaluator.params``).

    Args:
      designs: (B, 4, 5) gait coefficients [deg].
      axes: e.g. ``{"friction": f, "restitution": r}`` or ``{"servo_gain": g}``.
      evaluator: default ``make_evaluator()`` (friction, restitution).
    """
    ev = evaluator if evaluator is not None else make_evaluator()
    names = [p.name for p in ev.params]
    if not 1 <= len(axes) <= 2:
        raise ValueError(f"sweep over one or two parameters, got {len(axes)}")
    for k in axes:
        if k not in names:
            raise ValueError(f"unknown parameter {k!r} (this evaluator has {', '.join(names)})")
    values = {k: np.asarray(v, float).ravel() for k, v in axes.items()}
    mesh = np.meshgrid(*values.values(), indexing="ij")
    shape = mesh[0].shape
    env = np.tile(ev.nominal, (mesh[0].size, 1))
    for k, m in zip(values, mesh, strict=True):
        env[:, names.index(k)] = m.ravel()
    d = np.asarray(designs, float)
    out = ev(d, env[None])
    out = jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((d.shape[0], *shape)), out)
    ok = np.asarray(objective.feasible(out, ev.n_output_steps))
    units = {p.name: p.unit for p in ev.params if p.name in values}
    return Grid(values, out, ok, units)


def floor_map(designs, frictions, restitutions, *, evaluator: Evaluator | None = None) -> Grid:
    """``sweep`` over the floor: designs × frictions × restitutions (paper's U)."""
    return sweep(designs, {"friction": frictions, "restitution": restitutions}, evaluator=evaluator)
