"""The annealing host loop: ask → evaluate → tell over iterations, with history,
bests, checkpoints and a deferred Ctrl-C (paper §3.4–3.5, §4.1; docs/annealing.md).

The loop is a library function: it takes an objective callable and callbacks
and prints nothing (a progress bar only when ``progress=True``)::

    from mjx_gait import objective, search
    f = objective.deterministic_objective(mg.make_evaluator())   # F = −Y_d + γP (Eq. 16)
    out = search.run(f, mg.PRESETS["paper-initial"], iterations=500, seed=0)
    out["history"], out["best"]                                  # Tab. 3, the optimum

``objective(designs (N, 4, 5)) -> Evaluation``; the kernels are those of
``mjx_gait.anneal`` (``make_annealer`` builds them from a config).  The
commands ``python -m mjx_gait.sa`` and ``.robust`` (``mjx_gait.cli``) drive it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mjx_gait import results as res

DEFAULTS = {
    "iterations": 500,
    "seed": 0,
    "method": "sa",
    "replicas": 8,
    "start": "paper-initial",
    "friction": 0.1,
    "restitution": 0.1,
    "gamma": 1.0,  # penalty coefficient γ of Eq. 16
    "xml": None,  # robot MJCF (None: the bundled one)
    "engine": "jax",  # the commands' evaluator: "jax" (MJX) or "c" (C MuJoCo, values only)
    # annealing schedules (exponential in the iteration count), chosen on this model
    # (docs/annealing.md): start almost uniform over the box, end local
    "t_start": 50.0,  # temperature at the first iteration [objective units: mm]
    "t_end": 0.2,  # ... at the last
    "step_start": 0.5,  # move size, fraction of each bound's width
    "step_end": 0.02,
    "explore_fraction": 0.3,  # fraction of the run held at the starting T and step
    "move_prob": 1.0,  # probability that each free coefficient moves in a proposal
    "ladder_ratio": 10.0,  # PT: hottest / coldest temperature
}
METHODS = ("sa", "pt")


class Evaluation(NamedTuple):
    """What an objective returns for a batch of N designs."""

    value: np.ndarray  # (N,) objective F (inf for NaN)
    feasible: np.ndarray  # (N,) bool
    outcome: dict  # name -> (N,) arrays: the outputs to record in the history


class Progress(NamedTuple):
    """What the ``progress`` callback of ``run`` receives after each iteration."""

    iteration: int  # 1-based
    iterations: int  # of the whole run
    best_value: float  # lowest F so far
    n_feasible: int  # rows in the history (new best feasible designs)
    best_y_d: float | None  # Y_d [mm] of the best feasible design, None before one


def make_annealer(method: str, iterations: int, cfg: dict):
    """The ``anneal`` kernel of ``method`` with the schedules of ``cfg`` (see DEFAULTS):
    T and the step are held for ``explore_fraction`` of the run, then decay
    exponentially to their end values at the last iteration."""
    import optax

    from mjx_gait import anneal

    hold = int(round(cfg["explore_fraction"] * iterations))

    def expo(a, b):
        decay = optax.exponential_decay(a, max(iterations - hold, 1), b / a)
        return optax.join_schedules([optax.constant_schedule(a), decay], [hold])

    temp = expo(cfg["t_start"], cfg["t_end"])
    step = expo(cfg["step_start"], cfg["step_end"])
    if method == "sa":
        return anneal.simulated_annealing(temp, step, move_prob=cfg["move_prob"])
    if method == "pt":
        return anneal.parallel_tempering(
            cfg["replicas"], temp, step, cfg["ladder_ratio"], move_prob=cfg["move_prob"]
        )
    raise ValueError(f"unknown method {method!r} ({' or '.join(METHODS)})")


def run(
    objective: Callable,
    start,
    *,
    method: str = "sa",
    iterations: int = 500,
    seed: int = 0,
    config: dict | None = None,
    progress: bool | Callable[[Progress], None] = False,
    label: str = "SA",
    checkpoint: Callable[[dict], None] | None = None,
    checkpoint_every: int = 25,
    resume: dict | None = None,
) -> dict:
    """Anneal from ``start`` (4, 5) [deg] for ``iterations``; returns the history and bests.

    The history lists every iteration (1-based; 0 = the start) at which a new
    best feasible design appeared (the paper's "Run" column, Tab. 3).

    Args:
      objective: ``objective(designs (N, 4, 5)) -> Evaluation``; N = 1 for SA,
        the replica count for PT.
      method, iterations, seed, config: the kernel (``make_annealer``) and its
        schedules; ``config`` entries override ``DEFAULTS``.
      progress: a callable receiving a ``Progress`` after every iteration, or
        True for a tqdm bar labelled ``label`` (False: silent).
      checkpoint: called with a snapshot (a dict of the whole run state, see
        ``save_snapshot``) every ``checkpoint_every`` iterations, after the last
        one, and on Ctrl-C — at the end of the running iteration, after which
        KeyboardInterrupt is raised.
      resume: a snapshot to continue: with the same objective and config the
        result is exactly that of the uninterrupted run.
    """
    loop = _Loop(objective, np.asarray(start, dtype=float), method, iterations, seed, config)
    if resume is None:
        loop.begin()
    else:
        loop.restore(resume)
    report = _progress_callback(progress, iterations, label, loop.done)
    stop = _DeferredInterrupt() if checkpoint is not None else None
    try:
        for it in range(loop.done + 1, iterations + 1):
            loop.step(it)
            if report is not None:
                report(loop.progress(it))
            if checkpoint is not None and (
                it % checkpoint_every == 0 or it == iterations or stop.requested
            ):
                checkpoint(loop.snapshot(it))
            if stop is not None and stop.requested:
                raise KeyboardInterrupt
    finally:
        if report is not None and hasattr(report, "close"):
            report.close()
        if stop is not None:
            stop.restore()
    if checkpoint is not None and iterations == loop.done:
        checkpoint(loop.snapshot(loop.done))
    return loop.result()


class _Loop:
    """The state of one ``run``: kernel state, key, history and bests."""

    def __init__(self, objective, start, method, iterations, seed, config):
        import jax

        self.cfg = dict(DEFAULTS, **(config or {}))
        self.kernel = make_annealer(method, iterations, self.cfg)
        self.objective, self.start, self.method, self.seed = objective, start, method, seed
        self.iterations = iterations
        self.k = self.cfg["replicas"] if method == "pt" else 1
        self.ask, self.tell = jax.jit(self.kernel.ask), jax.jit(self.kernel.tell)

    def begin(self):
        import jax
        import jax.numpy as jnp

        first = self.objective(self.start[None])
        self.state = self.kernel.init(jnp.asarray(self.start), first.value[0], first.feasible[0])
        self.key = jax.random.key(self.seed)
        self.history = []
        self.best_outcome = {n: float(v[0]) for n, v in first.outcome.items()}
        self.best_feasible = bool(first.feasible[0])
        self.best_iteration = 0
        if self.best_feasible:
            self.history.append(dict(_row(0, first, 0), rollouts=1))
        self.rollouts, self.done = 1, 0

    def restore(self, snap: dict):
        import jax
        import jax.numpy as jnp

        template = self.kernel.init(jnp.asarray(self.start), 0.0, False)
        self.state = template._replace(
            **{f: jnp.asarray(snap["state"][f], getattr(template, f).dtype)
               for f in template._fields}
        )  # fmt: skip
        self.key = jax.random.wrap_key_data(jnp.asarray(snap["key"], jnp.uint32))
        self.history = list(snap["history"])
        self.best_outcome = dict(snap["best_outcome"])
        self.best_feasible = bool(snap["best_feasible"])
        self.best_iteration = int(snap["best_iteration"])
        self.rollouts, self.done = int(snap["rollouts"]), int(snap["iteration"])

    def step(self, it: int):
        import jax
        import jax.numpy as jnp

        self.key, k1, k2 = jax.random.split(self.key, 3)
        x = np.asarray(self.ask(k1, self.state))
        pt = self.method == "pt"
        xs = x if pt else x[None]
        ev = self.objective(xs)
        if pt:
            self.state, info = self.tell(k2, self.state, jnp.asarray(xs), ev.value, ev.feasible)
            j = int(info.best_proposal)
        else:
            self.state, info = self.tell(
                k2, self.state, jnp.asarray(x), ev.value[0], ev.feasible[0]
            )
            j = 0
        self.rollouts += self.k
        if bool(info.new_best_feasible):
            self.history.append(dict(_row(it, ev, j), rollouts=self.rollouts))
            self.best_outcome = {n: float(v[j]) for n, v in ev.outcome.items()}
            self.best_feasible, self.best_iteration = True, it
        elif not self.best_feasible:
            i = int(np.argmin(ev.value))
            if ev.value[i] <= float(self.state.best_value) and ev.value[i] < np.inf:
                self.best_outcome = {n: float(v[i]) for n, v in ev.outcome.items()}
                self.best_iteration = it
        self.done = it

    def progress(self, it: int) -> Progress:
        best_y = self.history[-1]["y_d"] if self.history else None
        return Progress(
            it, self.iterations, float(self.state.best_value), len(self.history), best_y
        )

    def snapshot(self, it: int) -> dict:
        import jax

        return {
            "iteration": it,
            "state": {f: np.asarray(getattr(self.state, f)) for f in self.state._fields},
            "key": np.asarray(jax.random.key_data(self.key)),
            "history": [dict(r) for r in self.history],  # copies: the run goes on
            "best_outcome": dict(self.best_outcome),
            "best_feasible": self.best_feasible,
            "best_iteration": self.best_iteration,
            "rollouts": self.rollouts,
        }

    def result(self) -> dict:
        s = self.state
        design = s.feasible_design if self.best_feasible else s.best_design
        value = float(s.feasible_value if self.best_feasible else s.best_value)
        return {
            "history": self.history,
            "best": {
                "design": res.design_list(np.asarray(design)),
                "outcome": res.outcome_dict(self.best_outcome),
                "feasible": self.best_feasible,
                "iteration": self.best_iteration,
                "objective": round(value, 4) if np.isfinite(value) else None,
            },
            "first_feasible_iteration": self.history[0]["iteration"] if self.history else None,
            "rollouts": self.rollouts,
        }


def _row(it: int, ev: Evaluation, j: int) -> dict:
    row = {"iteration": it}
    row.update(res.outcome_dict({n: v[j] for n, v in ev.outcome.items()}))
    f = float(ev.value[j])
    row["objective"] = round(f, 4) if np.isfinite(f) else None
    return row


class _DeferredInterrupt:
    """Ctrl-C (SIGINT) during a checkpointed run: finish the iteration, checkpoint,
    then raise KeyboardInterrupt, so the checkpoint is a whole iteration."""

    def __init__(self):
        import signal
        import threading

        self.requested = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame):
        self.requested = True

    def restore(self):
        if self._old is not None:
            import signal

            signal.signal(signal.SIGINT, self._old)
            self._old = None


class _Bar:
    """``progress=True``: a tqdm bar showing the best F, or the best Y_d once feasible."""

    def __init__(self, total: int, label: str, initial: int):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, desc=label, unit="it", dynamic_ncols=True)

    def __call__(self, p: Progress):
        self.bar.update(1)
        if p.best_y_d is not None:
            self.bar.set_postfix(best_Yd=f"{p.best_y_d:.1f} mm", feasible=p.n_feasible)
        else:
            self.bar.set_postfix(best_F=f"{p.best_value:.1f}", feasible=0)

    def close(self):
        self.bar.close()


def _progress_callback(progress, total, label, initial):
    if progress is True:
        return _Bar(total, label, initial)
    return progress or None


# ------------------------------------------------------------ snapshots


def save_snapshot(path: str, snap: dict, meta: dict) -> None:
    """Write a ``run`` snapshot plus ``meta`` (config, stage, ...) as a checkpoint."""
    from mjx_gait import checkpoint as ckpt

    arrays = {f"state.{f}": v for f, v in snap["state"].items()}
    arrays["key"] = snap["key"]
    rest = {k: v for k, v in snap.items() if k not in ("state", "key")}
    ckpt.save(path, dict(meta, snapshot=rest), arrays)


def snapshot_from(meta: dict, arrays: dict) -> dict:
    """The ``run(resume=...)`` snapshot of a loaded checkpoint."""
    snap = dict(meta["snapshot"])
    snap["state"] = {k[6:]: v for k, v in arrays.items() if k.startswith("state.")}
    snap["key"] = arrays["key"]
    return snap


# ------------------------------------------------------------ tables


def format_history(history: list, title: str = "Feasible results (Tab. 3)") -> str:
    """The Tab. 3 layout of a ``run`` history (Y_d, X_d, Z_h [mm], R_d [deg])."""
    lines = [
        title,
        f"{'Run':>5} {'Y_d':>8} {'X_d':>8} {'R_d':>7} {'Z_h':>7} {'N_s':>4}  Feasibility",
    ]
    for r in history:
        lines.append(
            f"{r['iteration']:5d} {r['y_d']:8.1f} {r['x_d']:8.1f} {r['r_d']:7.1f} "
            f"{r['z_h']:7.1f} {r['n_s']:4d}  Feasible"
        )
    if not history:
        lines.append("  (no feasible design found)")
    return "\n".join(lines)


def format_design(design, title: str) -> str:
    """A (4, 5) design [deg] in the Tab. 4 layout."""
    d = np.asarray(design)
    lines = [title, f"{'Function':8s} " + " ".join(f"{c + '_i':>7s}" for c in "abcde")]
    for i in range(4):
        lines.append(f"GF_{i + 1:<5d} " + " ".join(f"{v:7.1f}" for v in d[i]))
    return "\n".join(lines)
