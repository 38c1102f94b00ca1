"""The evaluator in your own study: the data that ``mjx_gait.plots`` draws.

    grid = study.sweep(designs, {"friction": np.linspace(0.05, 0.5, 10),
                                 "restitution": np.linspace(0.05, 0.5, 10)})
    grid.outcome.y_d  # (B, 10, 10) mm; grid.feasible (B, 10, 10) bool

* ``sweep`` / ``floor_map``: outcome grids over one or two uncertain parameters.  Every
  design runs on every grid point in **one** evaluator call (the grid is the common set
  of P parameter vectors, ``env`` shape (1, P, n)); parameters not on the grid stay at
  their nominal value.  ``plots.map_figure`` and ``plots.sweep_figure`` draw the result.
* ``parameter_sweep`` / ``parameter_sweeps``: named designs against one uncertain
  parameter over mean ± kσ with FOSM's linear estimate at the mean (Eqs. 35–36), as
  JSON-ready dicts; ``plots.parameter_sweep_figure`` draws one.
* ``com_trajectories``: centre-of-mass paths for Fig. 5 (``plots.com_figure``).
* ``write_figures`` / ``write_sweep_figures``: simulate what a results document's figures
  (or the sweep figures) need, then let ``plots`` draw and write them.

Everything here takes any ``engine.Evaluator``; the FOSM parts need one that
``gives_jacobians`` (MJX) and are left out, with a note, for the others.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import jax
import numpy as np

from mjx_gait import objective
from mjx_gait import uncertainty as unc
from mjx_gait.engine import Evaluator
from mjx_gait.evaluator import make_evaluator
from mjx_gait.outcome import OUTPUTS, Outcome
from mjx_gait.results import design_list, finite_json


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


# ------------------------------------------------------------------ Fig. 5


def com_trajectories(designs, env=(0.1, 0.1), *, evaluator=None, model=None) -> np.ndarray:
    """Centre-of-mass trajectories (N, n_output_steps, 3) [mm] of designs (N, 4, 5) on one
    floor ``env``, by an evaluator built with ``trajectory=True`` (the same rollout as the
    numbers).

    ``evaluator``: such an evaluator (reuse it: it is one compile); default: an MJX one is
    built for ``model`` (default the bundled robot).
    """
    ev = evaluator if evaluator is not None else make_evaluator(model, trajectory=True)
    if not ev.trajectory:
        raise ValueError("com_trajectories needs an evaluator built with trajectory=True")
    out = ev(np.asarray(designs, float), np.asarray(env, float))
    return np.asarray(out.com, float)


def _floor(doc: Mapping) -> tuple:
    """The nominal floor of a results document (robust: ``config.mean``; SA: its
    ``friction`` and ``restitution``)."""
    cfg = doc.get("config", {})
    if "mean" in cfg:
        return tuple(float(v) for v in cfg["mean"])
    return float(cfg.get("friction", 0.1)), float(cfg.get("restitution", 0.1))


def write_figures(
    doc: Mapping, out_dir: str, *, com: Mapping | None = None, evaluator=None, model=None,
    com_figure_: bool = True,
) -> tuple[list, list]:  # fmt: skip
    """``plots.write_figures`` of a results document, with Fig. 5's centre-of-mass
    trajectories simulated at the run's nominal floor (``com_trajectories`` of
    ``plots.compared_designs``) unless ``com`` (name → (T, 3) mm) is given;
    ``com_figure_=False`` leaves Fig. 5 out.  ``evaluator`` (built with
    ``trajectory=True``) or ``model``: as for ``com_trajectories``.

    A failing simulation or figure does not stop the others.  Returns (paths written,
    one-line error messages).
    """
    from mjx_gait import plots

    errors = []
    if com is None and com_figure_:
        try:
            designs = plots.compared_designs(doc)
            trajs = com_trajectories(
                np.stack(list(designs.values())), _floor(doc), evaluator=evaluator, model=model
            )
            com = dict(zip(designs, trajs, strict=True))
        except Exception as exc:  # noqa: BLE001 - a figure never stops a run
            errors.append(f"fig05_com.png: {type(exc).__name__}: {exc}")
    written, more = plots.write_figures(doc, out_dir, com=com)
    return written, errors + more


# ------------------------------------- FOSM's linear estimate against a sweep


def _sweep_inputs(designs, mean, sigma, evaluator):
    """(names, designs (B, 4, 5), evaluator, U, σ) checked; σ > 0 (a sweep needs a width)."""
    from mjx_gait.plots import named_designs  # the figures' names (JAX-free, no simulation)

    named = named_designs(designs)
    ev = evaluator or unc.default_evaluator()  # float32, cached: the one ``fosm`` uses
    u, s = unc.mean_and_sigma(ev, mean, sigma)
    unc.parameter_vector(s, ev.n_params, "sigma", above=0)
    return list(named), np.stack(list(named.values())), ev, u, s


def _sweep_values(ev, index: int, u, s, k: float, n: int) -> np.ndarray:
    """The n points of parameter ``index`` over u ± kσ (checked: cheap, before any rollout)."""
    if not 0 <= index < ev.n_params:
        raise ValueError(f"index must be 0..{ev.n_params - 1}, got {index}")
    if int(n) != n or n < 2:
        raise ValueError(f"n must be a whole number >= 2, got {n}")
    n = int(n)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"k must be > 0, got {k}")
    x = np.linspace(u[index] - k * s[index], u[index] + k * s[index], n)
    if n % 2:
        x[n // 2] = u[index]  # the mean itself is a sample: the tangent's point of contact
    p = ev.params[index]
    if p.check is not None:
        p.check(x)  # one line, e.g. "friction must be finite and > 0, got -0.02"
    return x


def _fosm_at_mean(d, u, ev, jacobians=None):
    """(Outcome (B,), Jacobian (B, 4, n)) at ``u`` by ``jax.jacfwd``, one design a call (the
    program the robust validation has compiled already), on ``jacobians`` if given (an
    MJX evaluator beside a values-only ``ev``: the same parameters, horizon and model),
    else on ``ev``; None when neither gives Jacobians."""
    jev = ev if jacobians is None else jacobians
    if jacobians is not None:
        same = ([p.name for p in jacobians.params] == [p.name for p in ev.params]
                and jacobians.n_output_steps == ev.n_output_steps)  # fmt: skip
        if not same:
            raise ValueError(
                "jacobians= must have the evaluator's parameters and horizon, got "
                f"{[p.name for p in jacobians.params]} over {jacobians.n_output_steps} steps "
                f"against {[p.name for p in ev.params]} over {ev.n_output_steps}"
            )
        if not jacobians.gives_jacobians:
            raise ValueError(f"jacobians= must give Jacobians (engine 'jax'), got "
                             f"engine {jacobians.engine!r}")  # fmt: skip
    if not jev.gives_jacobians:
        return None
    return unc.values_and_jacobians_each(d, u, evaluator=jev)


def _sweep(names, d, index, u, s, k, n, ev, lin, jacobians=None) -> dict:
    """One ``parameter_sweep`` document from checked inputs; ``lin`` from ``_fosm_at_mean``."""
    x = _sweep_values(ev, index, u, s, k, n)
    p = ev.params[index]
    axes = {p.name: x}
    # sweep holds the parameters off its grid at their nominal: one held elsewhere (a mean
    # other than the nominal) goes on the grid as a one-value axis
    moved = [i for i in range(ev.n_params) if i != index and u[i] != ev.nominal[i]]
    if len(moved) > 1:
        raise ValueError(
            "a sweep holds at most one other parameter away from its nominal value, got "
            + ", ".join(ev.params[i].name for i in moved)
        )
    axes.update({ev.params[i].name: [u[i]] for i in moved})
    grid = sweep(d, axes, evaluator=ev)  # every design × every point: one call
    b = d.shape[0]
    vals = {key: np.asarray(getattr(grid.outcome, key), float).reshape(b, -1)
            for key in (*OUTPUTS, "n_s")}  # fmt: skip
    ok = np.asarray(grid.feasible, bool).reshape(b, -1)
    steps = int(ev.n_output_steps)
    note = None if lin is not None else (
        f"engine {ev.engine!r} gives values only: no FOSM line (needs jax.jacfwd, engine 'jax')"
    )  # fmt: skip
    rows = {}
    for i, name in enumerate(names):
        row = {
            "design": design_list(d[i]),
            "outputs": {key: vals[key][i].tolist() for key in OUTPUTS},
            "n_s": vals["n_s"][i].astype(int).tolist(),
            "feasible": ok[i].tolist(),
            "fosm": None,
        }
        if lin is not None:
            out, jac = lin
            n_s0 = int(np.asarray(out.n_s)[i])
            fallen = n_s0 < steps
            mu = {key: float(np.asarray(getattr(out, key))[i]) for key in OUTPUTS}
            dj = {key: float(jac[i, j, index]) for j, key in enumerate(OUTPUTS)}
            # σ_FOSM of this parameter alone (Eq. 36 with one term); a fall at the mean: inf
            sd = {key: math.inf if fallen else abs(dj[key]) * float(s[index]) for key in dj}
            row["fosm"] = {"mean": mu, "jacobian": dj, "std": sd, "n_s": n_s0,
                           "fallen": fallen}  # fmt: skip
        rows[name] = row
    doc = {
        "parameter": p.name,
        "index": int(index),
        "unit": p.unit,
        "mean": float(u[index]),
        "sigma": float(s[index]),
        "k": float(k),
        "u0": [float(v) for v in u],
        "params": [q.name for q in ev.params],
        "values": x.tolist(),
        "n_output_steps": steps,
        "engine": ev.engine,
        "fosm": lin is not None,
        "fosm_engine": None if lin is None else (jacobians or ev).engine,
        "fosm_note": note,
        "limits": {
            "x_d": objective.X_LIMIT_MM,
            "r_d": objective.R_LIMIT_DEG,
            "z_h_min": objective.Z_MIN_MM,
        },  # fmt: skip
        "designs": rows,
    }
    return finite_json(doc)


def parameter_sweep(
    designs, index: int = 0, mean=None, sigma=None, k: float = 3.0, n: int = 25, *,
    evaluator: Evaluator | None = None, jacobians: Evaluator | None = None,
) -> dict:  # fmt: skip
    """Outputs of named designs against one uncertain parameter over mean ± kσ, with
    FOSM's linear estimate at the mean: the data of ``plots.parameter_sweep_figure``.

    Every design runs on every one of the ``n`` points in one evaluator call
    (``sweep``); the other parameters stay at ``mean``.  The FOSM side (the outcome μ
    and ∂Out/∂u_index at the mean) comes from ``uncertainty.values_and_jacobians_each``
    (``jax.jacfwd``), so only for an evaluator that ``gives_jacobians`` (MJX); for
    another ``fosm`` is False and ``fosm_note`` says why.

    Args:
      designs: named designs ``{name: (4, 5)}`` [deg], or (B, 4, 5) / (4, 5).
      index: which parameter of the evaluator (0 friction, 1 restitution).
      mean, sigma: the parameters' mean U and σ_u (one value per parameter; default the
        evaluator's nominal and 10 % of it, as ``uncertainty.fosm``); σ > 0.
      k: half-width of the sweep in σ (default ±3σ); ``n`` points (an odd ``n``
        puts the mean itself on the grid).
      evaluator: default ``uncertainty.default_evaluator()`` (float32, 4.8 s).
      jacobians: an MJX evaluator for the FOSM side when ``evaluator`` gives values only
        (C MuJoCo); it must have the same parameters and horizon.  ``engine`` then names
        the samples' engine and ``fosm_engine`` the Jacobians'.

    Returns:
      A JSON-ready dict (non-finite numbers as None): ``parameter``, ``unit``,
      ``mean``, ``sigma``, ``k``, ``values`` (n,), ``n_output_steps``, ``engine``,
      ``fosm``, ``fosm_note``, ``limits`` and per design ``designs[name]``:
      ``outputs`` (y_d, x_d, r_d, z_h: (n,) each; mm, deg), ``n_s`` (n,),
      ``feasible`` (n,) bool, and ``fosm``: ``mean`` (μ per output),
      ``jacobian`` (d out / d parameter, output unit per parameter unit),
      ``std`` (σ_FOSM = |J| σ of this parameter alone; None where the design
      falls at the mean), ``n_s`` and ``fallen`` at the mean — or None.
    """
    names, d, ev, u, s = _sweep_inputs(designs, mean, sigma, evaluator)
    _sweep_values(ev, int(index), u, s, float(k), n)  # a bad argument fails before the Jacobian
    lin = _fosm_at_mean(d, u, ev, jacobians)
    return _sweep(names, d, int(index), u, s, float(k), n, ev, lin, jacobians)


def parameter_sweeps(
    designs, mean=None, sigma=None, *, evaluator: Evaluator | None = None, k: float = 3.0,
    n: int = 25, jacobians: Evaluator | None = None,
) -> dict:  # fmt: skip
    """``parameter_sweep`` over every uncertain parameter of the evaluator, sharing one
    ``values_and_jacobians_each`` at the mean: the sweeps document
    ``{"kind": "sweeps", "mean", "sigma", "k", "sweeps": {parameter: data}}`` that
    ``plots.write_sweep_figures`` draws (and writes as ``sweeps.json``).  One evaluator call
    per parameter (all designs × all points); every argument is checked before any
    rollout.  ``jacobians``: an MJX evaluator for the FOSM line when ``evaluator`` gives
    values only (C MuJoCo): the samples run in C, the tangent at the mean in MJX."""
    names, d, ev, u, s = _sweep_inputs(designs, mean, sigma, evaluator)
    for i in range(ev.n_params):  # a bad argument fails before the Jacobian
        _sweep_values(ev, i, u, s, float(k), n)
    lin = _fosm_at_mean(d, u, ev, jacobians)
    sweeps = {p.name: _sweep(names, d, i, u, s, float(k), n, ev, lin, jacobians)
              for i, p in enumerate(ev.params)}  # fmt: skip
    return {"kind": "sweeps", "mean": u.tolist(), "sigma": s.tolist(), "k": float(k),
            "sweeps": sweeps}  # fmt: skip


def write_sweep_figures(
    designs, out_dir: str, mean=None, sigma=None, *, evaluator: Evaluator | None = None,
    k: float = 3.0, n: int = 25, jacobians: Evaluator | None = None,
) -> list[str]:  # fmt: skip
    """``parameter_sweeps`` of named designs, drawn and written into ``out_dir`` by
    ``plots.write_sweep_figures``: ``sweep_<parameter>.png`` per uncertain parameter
    (friction, restitution) and ``sweeps.json``, each atomically.  Returns the paths
    written (the PNGs, then the JSON).  ``jacobians`` as ``parameter_sweeps``."""
    from mjx_gait import plots

    doc = parameter_sweeps(designs, mean, sigma, evaluator=evaluator, k=k, n=n,
                           jacobians=jacobians)  # fmt: skip
    return plots.write_sweep_figures(doc, out_dir)
