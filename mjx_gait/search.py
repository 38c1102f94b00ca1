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
    "iterations": None,  # None: default_iterations(method): 500 for sa, BATCH_ITERATIONS else
    "seed": 0,
    "method": "restarts",  # the commands' default (benchmarks/search.py; docs/annealing.md)
    "replicas": 16,  # K, proposals per iteration of the batch methods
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
    "ladder_ratio": 10.0,  # PT: hottest / coldest temperature (the start of an adapted ladder)
    # batch methods (pt, chains, restarts, cmaes: K = "replicas" proposals per iteration;
    # docs/annealing.md "Methods that use the batch width")
    "restart_after": None,  # restart / re-seed after this many iterations without a new
    # best [iterations]; None: the method's own default (chains: never; restarts, pt and
    # cmaes: 25 % of the run, at least 1); 0: never
    "restart_to": "best",  # chains, restarts, cmaes: where a restart begins: "best" (warm:
    # the best current state of the other chains; CMA-ES: the best design seen) or "fresh"
    # (a uniform draw over the box)
    "restart_reset_clock": False,  # chains, restarts: a restarted chain's T / step clock
    # goes back to the first iteration of the decay (False: it keeps cooling)
    "adapt_ladder": True,  # PT: adapt the ladder's log spacings to the target swap rate
    "target_swap": 0.3,  # PT: swap acceptance the ladder adapts to (in (0, 1); 0.2-0.4)
    "cmaes_sigma": 0.3,  # CMA-ES: initial step size sigma0, fraction of each entry's width
}
METHODS = ("sa", "pt", "chains", "restarts", "cmaes")
#: iterations of a batch method by default: at K = 16 the same MJX wall time as the paper's
#: 500 single-proposal SA iterations on the 2-core CPU (500 x t(1) / t(16) = 500 x 0.525 s /
#: 2.538 s, measured by benchmarks/search.py; docs/annealing.md)
BATCH_ITERATIONS = 103
SA_ITERATIONS = 500  #: the paper's (section 4.1)


def default_iterations(method: str) -> int:
    """Iterations of ``method`` when none are given: ``SA_ITERATIONS`` for sa,
    ``BATCH_ITERATIONS`` for the batch methods."""
    return SA_ITERATIONS if method == "sa" else BATCH_ITERATIONS


def resolve_iterations(cfg: dict) -> dict:
    """``cfg`` with ``iterations`` filled in from ``default_iterations`` if None."""
    if cfg.get("iterations") is None:
        cfg = dict(cfg, iterations=default_iterations(cfg["method"]))
    return cfg


#: the fraction of the run after which ``restart_after=None`` restarts (restarts, pt, cmaes)
RESTART_FRACTION = 0.25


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
    swap_acceptance: float | None = None  # pt: running mean of the swap acceptance
    coldest_value: float | None = None  # F of the coldest replica's current design (pt),
    # of the best current chain (chains, restarts); None for sa and cmaes


def make_annealer(method: str, iterations: int, cfg: dict):
    """The ``anneal`` kernel of ``method`` with the settings of ``cfg`` (see DEFAULTS):
    T and the step are held for ``explore_fraction`` of the run, then decay
    exponentially to their end values at the last iteration (sa, pt, chains,
    restarts); ``replicas`` is K, the proposals per iteration, of every method but sa."""
    import optax

    from mjx_gait import anneal

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} ({', '.join(METHODS)})")
    hold = int(round(cfg["explore_fraction"] * iterations))

    def expo(a, b):
        decay = optax.exponential_decay(a, max(iterations - hold, 1), b / a)
        return optax.join_schedules([optax.constant_schedule(a), decay], [hold])

    temp = expo(cfg["t_start"], cfg["t_end"])
    step = expo(cfg["step_start"], cfg["step_end"])
    restart = restart_after(method, iterations, cfg)
    if method == "sa":
        return anneal.simulated_annealing(temp, step, move_prob=cfg["move_prob"])
    if method == "pt":
        return anneal.parallel_tempering(
            cfg["replicas"], temp, step, cfg["ladder_ratio"], move_prob=cfg["move_prob"],
            adapt_ladder=bool(cfg["adapt_ladder"]), target_swap=cfg["target_swap"],
            restart_after=restart,
        )  # fmt: skip
    if method in ("chains", "restarts"):
        return anneal.annealing_chains(
            cfg["replicas"], temp, step, restart_after=restart, restart_to=cfg["restart_to"],
            restart_clock=hold if cfg["restart_reset_clock"] else None,
            move_prob=cfg["move_prob"],
        )  # fmt: skip
    return anneal.cma_es(
        cfg["replicas"], sigma=cfg["cmaes_sigma"], restart_after=restart,
        restart_to=cfg["restart_to"],
    )  # fmt: skip


def restart_after(method: str, iterations: int, cfg: dict) -> int:
    """Iterations without a new best after which ``method`` restarts (0: never):
    ``cfg["restart_after"]``, or when that is None the method's default (chains and
    sa: never; restarts, pt, cmaes: ``RESTART_FRACTION`` of the run, at least 1)."""
    r = cfg.get("restart_after")
    if r is None:
        if method in ("sa", "chains"):
            return 0
        return max(1, int(round(RESTART_FRACTION * iterations)))
    if isinstance(r, bool) or int(r) != r or r < 0:
        raise ValueError(f"restart_after must be a whole number >= 0 or None, got {r!r}")
    return int(r)


def run(
    objective: Callable,
    start,
    *,
    method: str = "sa",
    iterations: int | None = None,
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
        K = ``config["replicas"]`` for the batch methods (pt, chains, restarts, cmaes).
      method, iterations, seed, config: the kernel (``make_annealer``) and its
        schedules; ``config`` entries override ``DEFAULTS`` (whose ``replicas`` is K
        of the batch methods).  ``method`` defaults to the paper's ``"sa"`` here (the
        commands default to ``DEFAULTS["method"]``); ``iterations=None``:
        ``default_iterations(method)``.
      progress: a callable receiving a ``Progress`` after every iteration, or
        True for a tqdm bar labelled ``label`` (False: silent).
      checkpoint: called with a snapshot (a dict of the whole run state, see
        ``save_snapshot``) every ``checkpoint_every`` iterations, after the last
        one, and on Ctrl-C — at the end of the running iteration, after which
        KeyboardInterrupt is raised.
      resume: a snapshot to continue: with the same objective and config the
        result is exactly that of the uninterrupted run.
    """
    if iterations is None:
        iterations = default_iterations(method)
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
        self.cfg = dict(DEFAULTS, **(config or {}))
        self.kernel, self.ask, self.tell = _compiled(method, iterations, self.cfg)
        self.objective, self.start, self.method, self.seed = objective, start, method, seed
        self.iterations = iterations
        self.batch = method != "sa"  # K proposals per iteration, one objective call
        self.k = int(self.cfg["replicas"]) if self.batch else 1

    def _stage(self, it: int):
        """The objective's floor-set stage at iteration ``it`` (None: it has none)."""
        stage_of = getattr(self.objective, "stage_of", None)
        return None if stage_of is None else int(stage_of(it))

    def begin(self):
        import jax
        import jax.numpy as jnp

        if self._stage(0) is not None:
            self.objective.renew(self._stage(0))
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
        missing = [f for f in template._fields if f not in snap["state"]]
        if missing:
            raise ValueError(
                f"the checkpoint has no {', '.join(missing)} in its {self.method} state "
                "(written by an older mjx_gait): it cannot be resumed by this one"
            )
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
        if self._stage(self.done) is not None:
            self.objective.renew(self._stage(self.done))

    def rescore(self):
        """After the objective's floor set is renewed: the kernel's current designs and
        its bests get their F on the new set, so proposals and incumbents are compared on
        the same floors.  A best feasible design that is not feasible on the new set
        keeps its place in the history (it was on its own set) but any feasible
        proposal now replaces it (its F becomes +inf)."""
        import jax.numpy as jnp

        s = self.state
        if not hasattr(s, "best_value") or self.method == "cmaes":
            raise ValueError(
                f"floor renewal supports sa, chains, restarts and pt, not {self.method}"
            )
        if self.batch:
            cur = self.objective(np.asarray(s.designs))
            inc = self.objective(
                np.stack(
                    [np.asarray(s.best_design), np.asarray(s.feasible_design)]  # fmt: skip
                    + [np.asarray(s.best_design)] * (self.k - 2)
                )
            )
            n = 2 * self.k  # two calls of K designs
        else:
            # one design a call: the objective's usual shape (no new compile)
            cur = self.objective(np.asarray(s.design)[None])
            best = self.objective(np.asarray(s.best_design)[None])
            feas = self.objective(np.asarray(s.feasible_design)[None])
            inc = Evaluation(np.concatenate([best.value, feas.value]),
                             np.concatenate([best.feasible, feas.feasible]), {})  # fmt: skip
            n = 3
        best_v, feas_v, feas_ok = float(inc.value[0]), float(inc.value[1]), bool(inc.feasible[1])
        values = np.asarray(cur.value, float)
        had_feasible = np.isfinite(float(s.feasible_value))
        best = min(best_v, float(np.min(values)))
        feasible = feas_v if had_feasible and feas_ok else np.inf
        fields = dict(
            best_value=jnp.asarray(best, s.best_value.dtype),
            feasible_value=jnp.asarray(feasible, s.feasible_value.dtype),
        )
        if self.batch:
            fields["values"] = jnp.asarray(values, s.values.dtype)
            if hasattr(s, "chain_best"):
                fields["chain_best"] = jnp.asarray(values, s.chain_best.dtype)
        else:
            fields["value"] = jnp.asarray(values[0], s.value.dtype)
        if best_v > float(np.min(values)):  # a current design is now the best on this set
            i = int(np.argmin(values))
            d = np.asarray(s.designs)[i] if self.batch else np.asarray(s.design)
            fields["best_design"] = jnp.asarray(d, s.best_design.dtype)
        self.state = s._replace(**fields)
        self.rollouts += n

    def step(self, it: int):
        import jax
        import jax.numpy as jnp

        stage = self._stage(it)
        if stage is not None and stage != self._stage(it - 1):
            self.objective.renew(stage)
            self.rescore()
        self.key, k1, k2 = jax.random.split(self.key, 3)
        x = np.asarray(self.ask(k1, self.state))
        xs = x if self.batch else x[None]
        ev = self.objective(xs)
        if self.batch:
            self.state, info = self.tell(k2, self.state, jnp.asarray(xs), ev.value, ev.feasible)
        else:
            self.state, info = self.tell(
                k2, self.state, jnp.asarray(x), ev.value[0], ev.feasible[0]
            )
        j = int(info.best_proposal)
        self.rollouts += self.k
        if bool(info.new_best_feasible):
            self.history.append(dict(_row(it, ev, j), rollouts=self.rollouts))
            self.best_outcome = {n: float(v[j]) for n, v in ev.outcome.items()}
            self.best_feasible, self.best_iteration = True, it
        elif not self.best_feasible:
            values = np.where(np.isnan(ev.value), np.inf, ev.value)
            i = int(np.argmin(values))
            if values[i] <= float(self.state.best_value) and values[i] < np.inf:
                self.best_outcome = {n: float(v[i]) for n, v in ev.outcome.items()}
                self.best_iteration = it
        self.done = it

    def progress(self, it: int) -> Progress:
        s = self.state
        best_y = self.history[-1]["y_d"] if self.history else None
        swap = cold = None
        if self.method == "pt":
            swap, cold = float(s.swap_rate), float(s.values[0])
        elif self.method in ("chains", "restarts"):
            cold = float(np.min(np.asarray(s.values)))
        return Progress(
            it, self.iterations, float(s.best_value), len(self.history), best_y, swap, cold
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
        out = {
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
            "method": self.method,
            "replicas": self.k,
        }
        if self.method == "pt":
            out["ladder"] = [float(f"{t:.6g}") for t in np.asarray(s.temperatures).tolist()]
        return out


#: the config entries ``make_annealer`` reads: runs that agree on them (and on the
#: method and the iteration count) share one kernel and its compiled ask / tell
KERNEL_KEYS = ("replicas", "t_start", "t_end", "step_start", "step_end", "explore_fraction",
               "move_prob", "ladder_ratio", "restart_after", "restart_to",
               "restart_reset_clock", "adapt_ladder", "target_swap", "cmaes_sigma")  # fmt: skip


def _compiled(method: str, iterations: int, cfg: dict):
    """(kernel, jitted ask, jitted tell) of ``make_annealer(method, iterations, cfg)``,
    reused by later runs with the same settings (seeds of a study, a resume in the same
    process): the same programs, compiled once."""
    try:
        key = (method, int(iterations)) + tuple(
            (k, type(cfg.get(k)).__name__, cfg.get(k)) for k in KERNEL_KEYS
        )
        hash(key)
    except TypeError:  # an unhashable setting: build it afresh
        return _build(method, iterations, cfg)
    if key not in _KERNELS:
        if len(_KERNELS) >= 32:
            _KERNELS.pop(next(iter(_KERNELS)))
        _KERNELS[key] = _build(method, iterations, cfg)
    return _KERNELS[key]


_KERNELS: dict = {}


def _build(method, iterations, cfg):
    import jax

    kernel = make_annealer(method, iterations, cfg)
    return kernel, jax.jit(kernel.ask), jax.jit(kernel.tell)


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
    """``progress=True``: a tqdm bar showing the best F, or the best Y_d once feasible,
    and where the method has them the coldest / best current chain's F and the swap rate."""

    def __init__(self, total: int, label: str, initial: int):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, desc=label, unit="it", dynamic_ncols=True)

    def __call__(self, p: Progress):
        self.bar.update(1)
        if p.best_y_d is not None:
            post = dict(best_Yd=f"{p.best_y_d:.1f} mm", feasible=p.n_feasible)
        else:
            post = dict(best_F=f"{p.best_value:.1f}", feasible=0)
        if p.coldest_value is not None:
            post["cold_F"] = f"{p.coldest_value:.1f}"
        if p.swap_acceptance is not None:
            post["swap"] = f"{p.swap_acceptance:.2f}"
        self.bar.set_postfix(post)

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
