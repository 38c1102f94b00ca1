"""The annealing host loop: ask → evaluate → tell over iterations, with history,
bests, checkpoints and a deferred Ctrl-C (paper §3.4–3.5, §4.1; docs/annealing.md).

The loop is a library function: it takes an objective callable and callbacks
and prints nothing (a progress bar only when ``progress=True``)::

    from mjx_gait import objective, search
    f = objective.deterministic_objective(mg.make_evaluator())   # F = −Y_d + γP (Eq. 16)
    out = search.run(f, mg.PRESETS["paper-initial"], iterations=500, seed=0)
    out["history"], out["best"]                                  # Tab. 3, the optimum

``objective(designs (N, 4, 5)) -> objective.Evaluation``; the kernels, and the kernel of
a method from its settings (``make_annealer``, compiled once), are those of
``mjx_gait.anneal``.  ``run_until_feasible`` goes on with further rounds when a run ends
without a feasible design.  The commands ``python -m mjx_gait.sa`` and ``.robust``
(``mjx_gait.cli``) drive it.

Elsewhere, and re-exported here: ``Evaluation`` (``objective``), ``Progress``
(``progress``), ``format_history`` / ``format_design`` (``tables``), ``save_snapshot`` /
``snapshot_from`` (``checkpoint``); ``make_annealer``, ``restart_after``, ``KERNEL_KEYS``,
``RESTART_FRACTION`` (``anneal``, loaded on first use: it imports JAX).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjx_gait import results as res
from mjx_gait.checkpoint import save_snapshot, snapshot_from  # noqa: F401 (re-exported)
from mjx_gait.objective import Evaluation
from mjx_gait.progress import Progress
from mjx_gait.progress import callback as _progress_callback
from mjx_gait.settings import RUN_DEFAULTS
from mjx_gait.tables import format_design, format_history  # noqa: F401 (re-exported)

#: the search algorithm's settings (the command settings are ``settings.RUN_DEFAULTS``)
ALGORITHM_DEFAULTS = {
    "iterations": None,  # None: default_iterations(method): 500 for sa, BATCH_ITERATIONS else
    "seed": 0,
    "method": "restarts",  # the commands' default (benchmarks/search.py; docs/annealing.md)
    "replicas": 16,  # K, proposals per iteration of the batch methods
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
    # run_until_feasible (docs/annealing.md "When a run finds no walker"): further rounds
    # of the same method and iteration count when a run ends with no feasible design
    "extra_rounds": 2,  # at most this many further rounds (0: none)
    "extra_start": "start",  # each round starts from: "start" (the run's start design, a
    # new seed) or "fresh" (a uniform draw over the bounds, fixed entries kept)
}
#: ALGORITHM_DEFAULTS and the command settings together (what ``robust.config`` merges
#: today; a merge of ``ALGORITHM_DEFAULTS`` and ``settings.RUN_DEFAULTS`` is the same)
DEFAULTS = {**ALGORITHM_DEFAULTS, **RUN_DEFAULTS}
METHODS = ("sa", "pt", "chains", "restarts", "cmaes")  #: the same as ``anneal.METHODS``
EXTRA_STARTS = ("start", "fresh")
#: iterations of a batch method by default: at K = 16 the same MJX wall time as the paper's
#: 500 single-proposal SA iterations on the 2-core CPU (500 x t(1) / t(16) = 500 x 0.525 s /
#: 2.538 s, measured by benchmarks/search.py; docs/annealing.md)
BATCH_ITERATIONS = 103
SA_ITERATIONS = 500  #: the paper's (section 4.1)
#: numpy SeedSequence entropy of the extra rounds' seeds and fresh starts.  The number is
#: also ``robust.TUNING_STREAM``'s; kept, since changing it would change every committed run
#: with extra rounds.  The two feed unrelated draws (a JAX PRNG seed of an SA round here, a
#: numpy sample generator there), so a shared SeedSequence couples nothing either consumes.
EXTENSION_STREAM = 16003

_FROM_ANNEAL = ("make_annealer", "restart_after", "KERNEL_KEYS", "RESTART_FRACTION")


def __getattr__(name):  # the kernel factory and its settings live in anneal (JAX)
    if name in _FROM_ANNEAL:
        from mjx_gait import anneal

        return getattr(anneal, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def default_iterations(method: str) -> int:
    """Iterations of ``method`` when none are given: ``SA_ITERATIONS`` for sa,
    ``BATCH_ITERATIONS`` for the batch methods."""
    return SA_ITERATIONS if method == "sa" else BATCH_ITERATIONS


def resolve_iterations(cfg: dict) -> dict:
    """``cfg`` with ``iterations`` filled in from ``default_iterations`` if None."""
    if cfg.get("iterations") is None:
        cfg = dict(cfg, iterations=default_iterations(cfg["method"]))
    return cfg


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
    best feasible design appeared (the paper's "Run" column, Tab. 3), and, for an
    objective with a floor schedule, an event row (``"event"``, the iteration, the
    dropped design's outputs and F on the new floors) where a floor renewal dropped the
    best feasible design because it is not feasible on the new set.

    Args:
      objective: ``objective(designs (N, 4, 5)) -> Evaluation``; N = 1 for SA,
        K = ``config["replicas"]`` for the batch methods (pt, chains, restarts, cmaes).
        An objective with ``stage_of(it)`` and ``renew(stage)`` (robust's
        ``SampledObjective``) has its floor set renewed when the stage changes; the
        kernel's current designs and its bests are then re-scored on the new set
        (``_Loop.rescore``), for every method.
      method, iterations, seed, config: the kernel (``anneal.make_annealer``) and its
        schedules; ``config`` entries override ``DEFAULTS`` (whose ``replicas`` is K
        of the batch methods).  ``method`` defaults to the paper's ``"sa"`` here (the
        commands default to ``DEFAULTS["method"]``); ``iterations=None``:
        ``default_iterations(method)``.
      progress: a callable receiving a ``Progress`` after every iteration, or
        True for a tqdm bar labelled ``label`` (False: silent).
      checkpoint: called with a snapshot (a dict of the whole run state, see
        ``checkpoint.save_snapshot``) every ``checkpoint_every`` iterations, after the
        last one, and on Ctrl-C — at the end of the running iteration, after which
        KeyboardInterrupt is raised.
      resume: a snapshot to continue: with the same objective and config the
        result is exactly that of the uninterrupted run.
    """
    check_seed(seed)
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


def check_seed(seed) -> None:
    """A run's seed must be a whole number >= 0: it enters numpy ``SeedSequence``s (extra
    rounds, floor sets), which refuse negative entropy (``ValueError``, one line)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")


def round_seed(seed: int, round_: int) -> int:
    """The PRNG seed of extra round ``round_`` (1-based) of a run with ``seed``."""
    ss = np.random.SeedSequence([EXTENSION_STREAM, int(seed), int(round_)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def round_start(start, seed: int, round_: int, how: str = "start") -> np.ndarray:
    """The start (4, 5) [deg] of extra round ``round_``: ``start`` itself (``how``
    "start") or a uniform draw over the bounds (Eqs. 23–26) with ``start``'s fixed
    entries ("fresh"), from a seed of (``seed``, ``round_``)."""
    from mjx_gait.gait import FREE, LOWER, UPPER

    start = np.asarray(start, float)
    if how == "start":
        return start.copy()
    if how != "fresh":
        raise ValueError(f"extra_start must be one of {', '.join(EXTRA_STARTS)}, got {how!r}")
    rng = np.random.default_rng(np.random.SeedSequence([EXTENSION_STREAM, int(seed),
                                                        int(round_), 1]))  # fmt: skip
    u = rng.uniform(size=start.shape)
    return np.where(FREE, np.clip(LOWER + u * (UPPER - LOWER), LOWER, UPPER), start)


def run_until_feasible(
    objective: Callable,
    start,
    *,
    method: str = "sa",
    iterations: int | None = None,
    seed: int = 0,
    config: dict | None = None,
    extra_rounds: int | None = None,
    extra_start: str | None = None,
    progress: bool | Callable[[Progress], None] = False,
    label: str = "SA",
    checkpoint: Callable[[dict], None] | None = None,
    checkpoint_every: int = 25,
    resume: dict | None = None,
    announce: Callable[[str], None] | None = None,
) -> dict:
    """``run``, and when it ends with no feasible design, up to ``extra_rounds`` further
    rounds of the same method and ``iterations`` (seeds ``round_seed(seed, r)``, starts
    ``round_start(start, seed, r, extra_start)``), stopping after the first round that
    finds one (docs/annealing.md "When a run finds no walker").

    ``extra_rounds`` / ``extra_start`` default to ``config``'s (``DEFAULTS``: 2 rounds,
    from the start design).  The result is that of the first run if it found a feasible
    design (and then equal to ``run``'s, plus ``"extension"``); otherwise the found
    round's best (or, if none found one, the lowest F of all rounds), the histories of
    all rounds joined (a round's iterations offset by ``r × iterations``, its rows marked
    ``"round"``), ``rollouts`` of them all, and ``"extension"``: ``{"budget_rounds",
    "start", "rounds", "iterations", "rollouts", "found", "seeds"}`` (rounds, iterations
    and rollouts of the extra rounds only; ``rounds`` 0 when the first run found one).

    ``checkpoint`` / ``resume``: as ``run``'s; a snapshot taken in an extra round carries
    ``"extension"`` (the round and the results before it), so a resumed run goes on in
    that round and ends with exactly the uninterrupted result.  ``announce``: called with
    a one-line text when the extension starts and at each round (None: silent).
    """
    cfg = dict(DEFAULTS, **(config or {}))
    rounds = int(cfg["extra_rounds"] if extra_rounds is None else extra_rounds)
    how = cfg["extra_start"] if extra_start is None else extra_start
    if rounds < 0:
        raise ValueError(f"extra_rounds must be >= 0, got {rounds}")
    if how not in EXTRA_STARTS:
        raise ValueError(f"extra_start must be one of {', '.join(EXTRA_STARTS)}, got {how!r}")
    if iterations is None:
        iterations = default_iterations(method)
    say = announce or (lambda text: None)
    common = dict(method=method, iterations=iterations, config=config, progress=progress,
                  checkpoint_every=checkpoint_every)  # fmt: skip
    ext = (resume or {}).get("extension")
    if ext is None:
        main = run(objective, start, seed=seed, label=label, checkpoint=checkpoint,
                   resume=resume, **common)  # fmt: skip
        done, first_round, resume = [], 1, None
    else:
        main, done, first_round = ext["main"], list(ext["rounds"]), int(ext["round"])
    if main["best"]["feasible"] or rounds == 0:
        return dict(main, extension=_extension(rounds, how, [], seed, False))
    if ext is None:
        say(f"no feasible design after {iterations} iterations: up to {rounds} more "
            f"round(s) of {method} ({iterations} iterations each, from "
            f"{'the start design' if how == 'start' else 'uniform draws'})")  # fmt: skip
    for r in range(first_round, rounds + 1):
        state = {"round": r, "main": main, "rounds": list(done)}
        save = None if checkpoint is None else (
            lambda snap, state=state: checkpoint(dict(snap, extension=state)))  # fmt: skip
        say(f"extra round {r}/{rounds} (seed {round_seed(seed, r)})")
        out = run(objective, round_start(start, seed, r, how), seed=round_seed(seed, r),
                  label=f"{label} round {r}/{rounds}", checkpoint=save, resume=resume,
                  **common)  # fmt: skip
        resume = None
        done.append(out)
        if out["best"]["feasible"]:
            break
    return _joined(main, done, rounds, how, seed, iterations)


def _extension(budget, how, done, seed, found) -> dict:
    return {
        "budget_rounds": budget,
        "start": how,
        "rounds": len(done),
        "iterations": int(sum(_iterations_of(o) for o in done)),
        "rollouts": int(sum(o["rollouts"] for o in done)),
        "found": bool(found),
        "seeds": [round_seed(seed, r) for r in range(1, len(done) + 1)],
    }


def _iterations_of(out) -> int:
    return int(out.get("iterations", 0))


def _joined(main, done, budget, how, seed, iterations) -> dict:
    history = list(main["history"])
    for r, o in enumerate(done, 1):
        history += [dict(row, iteration=row["iteration"] + r * iterations, round=r)
                    for row in o["history"]]  # fmt: skip
    found = bool(done) and done[-1]["best"]["feasible"]
    runs = [main] + done
    if found:
        pick = len(done)
    else:
        values = [np.inf if o["best"]["objective"] is None else o["best"]["objective"]
                  for o in runs]  # fmt: skip
        pick = int(np.argmin(values))
    chosen = runs[pick]
    best = dict(chosen["best"], round=pick,
                iteration=chosen["best"]["iteration"] + pick * iterations)  # fmt: skip
    first = next((r["iteration"] for r in history if not r.get("event")), None)
    out = dict(chosen, history=history, best=best, first_feasible_iteration=first,
               rollouts=int(sum(o["rollouts"] for o in runs)))  # fmt: skip
    out["extension"] = _extension(budget, how, done, seed, found)
    return out


class _Loop:
    """The state of one ``run``: kernel state, key, history and bests.  It reads the
    kernel only through its common interface (``anneal.Annealer``: ``bests``,
    ``current``, ``rescore``, ``diagnostics``)."""

    def __init__(self, objective, start, method, iterations, seed, config):
        from mjx_gait import anneal

        self.cfg = dict(DEFAULTS, **(config or {}))
        self.kernel, self.ask, self.tell = anneal.compiled(method, iterations, self.cfg)
        self.objective, self.start, self.method, self.seed = objective, start, method, seed
        self.iterations = iterations
        # proposals per iteration, the width of every objective call
        self.k = 1 if method == "sa" else int(self.cfg["replicas"])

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
        self.history, self.stage_bests = [], []
        self.best_outcome = {n: float(v[0]) for n, v in first.outcome.items()}
        self.best_feasible = bool(first.feasible[0])
        self.best_iteration = 0
        if self.best_feasible:
            self.history.append(dict(_row(0, first, 0), design=res.design_list(self.start),
                                     rollouts=1))  # fmt: skip
        self.rollouts, self.done = 1, 0

    def restore(self, snap: dict):
        import jax
        import jax.numpy as jnp

        from mjx_gait import checkpoint as ckpt

        template = self.kernel.init(jnp.asarray(self.start), 0.0, False)
        self.state = ckpt.state_from(template, snap["state"], what=self.method)
        self.key = jax.random.wrap_key_data(jnp.asarray(snap["key"], jnp.uint32))
        self.history = list(snap["history"])
        self.stage_bests = list(snap.get("stage_bests", []))  # a snapshot from before: none
        self.best_outcome = dict(snap["best_outcome"])
        self.best_feasible = bool(snap["best_feasible"])
        self.best_iteration = int(snap["best_iteration"])
        self.rollouts, self.done = int(snap["rollouts"]), int(snap["iteration"])
        if self._stage(self.done) is not None:
            self.objective.renew(self._stage(self.done))

    def _evaluate(self, designs) -> Evaluation:
        """The objective of any number of designs in calls of its usual width K
        (padded with the last design: no new shape, no new compile)."""
        parts = []
        for a in range(0, len(designs), self.k):
            chunk = designs[a : a + self.k]
            m = len(chunk)
            pad = np.concatenate([chunk, np.repeat(chunk[-1:], self.k - m, axis=0)])
            parts.append((self.objective(pad), m))
            self.rollouts += self.k
        return Evaluation(
            np.concatenate([np.asarray(e.value, float)[:m] for e, m in parts]),
            np.concatenate([np.asarray(e.feasible, bool)[:m] for e, m in parts]),
            {n: np.concatenate([np.asarray(e.outcome[n])[:m] for e, m in parts])
             for n in parts[0][0].outcome},
        )  # fmt: skip

    def rescore(self, it: int):
        """After the objective's floor set is renewed (before iteration ``it``): the
        kernel's current designs, its best and its best feasible design get their F on
        the new set, so that proposals and incumbents are compared on the same floors, and
        the reported best's outcome and F come from the same floors.  A best feasible
        design that is still feasible keeps its place with its new outcome and F; one that
        is not is dropped (an event row in the history; the run is then not feasible until
        a proposal is), and the best design (lowest F on the new set among those designs)
        is reported with its new outcome.  Works for every method (``Annealer.rescore``)."""
        from mjx_gait import anneal

        s = self.state
        b = s.bests
        # the best by F of the set that ends here: a candidate of the robust stage's final
        # selection (robust.reselect), which re-scores a run's stage bests on fresh samples
        bv = float(b.best_value)
        self.stage_bests.append(
            {
                "iteration": it - 1,
                "design": res.design_list(b.best_design),
                "objective": round(bv, 4) if np.isfinite(bv) else None,
            }
        )
        cur = np.asarray(self.kernel.current(s), float)
        w = len(cur)
        incumbents = np.stack(
            [np.asarray(b.best_design, float), np.asarray(b.feasible_design, float)]
        )
        designs = np.concatenate([cur, incumbents])
        ev = self._evaluate(designs)
        values = np.where(np.isnan(ev.value), np.inf, ev.value)
        had = self.best_feasible and np.isfinite(float(b.feasible_value))
        f = w + 1  # the incumbent's row
        keep = had and bool(ev.feasible[f]) and np.isfinite(values[f])
        i = int(np.argmin(values))  # the lowest F on the new set (a current one on a tie)
        outcome = {n: float(v[f]) for n, v in ev.outcome.items()}
        if keep:
            self.best_outcome = outcome
        elif had:
            row = {"iteration": it, "event": "incumbent dropped: not feasible on the new floors"}
            row.update(res.outcome_dict(outcome))
            row["objective"] = round(float(values[f]), 4) if np.isfinite(values[f]) else None
            row["rollouts"] = self.rollouts
            self.history.append(row)
            self.best_feasible = False
        if not self.best_feasible:
            self.best_outcome = {n: float(v[i]) for n, v in ev.outcome.items()}
        bests = anneal.Bests(
            designs[i], values[i], designs[f] if keep else np.asarray(b.feasible_design),
            values[f] if keep else np.inf,
        )  # fmt: skip
        self.state = self.kernel.rescore(s, values[:w], bests)

    def step(self, it: int):
        import jax
        import jax.numpy as jnp

        stage = self._stage(it)
        if stage is not None and stage != self._stage(it - 1):
            self.objective.renew(stage)
            self.rescore(it)
        self.key, k1, k2 = jax.random.split(self.key, 3)
        x = np.asarray(self.ask(k1, self.state))
        xs = x if x.ndim == 3 else x[None]  # sa asks one (4, 5) design
        ev = self.objective(xs)
        self.state, info = self.tell(k2, self.state, jnp.asarray(xs), ev.value, ev.feasible)
        j = int(info.best_proposal)
        self.rollouts += self.k
        if bool(info.new_best_feasible):
            # the design too: a robust-feasible best may be dropped at a later renewal, and a
            # user may want any row of Tabs. 3/5 back
            row = dict(_row(it, ev, j), design=res.design_list(xs[j]), rollouts=self.rollouts)
            self.history.append(row)
            self.best_outcome = {n: float(v[j]) for n, v in ev.outcome.items()}
            self.best_feasible, self.best_iteration = True, it
        elif not self.best_feasible:
            values = np.where(np.isnan(ev.value), np.inf, ev.value)
            i = int(np.argmin(values))
            if values[i] <= float(self.state.bests.best_value) and values[i] < np.inf:
                self.best_outcome = {n: float(v[i]) for n, v in ev.outcome.items()}
                self.best_iteration = it
        self.done = it

    def _rows(self):
        return [r for r in self.history if not r.get("event")]

    def progress(self, it: int) -> Progress:
        rows = self._rows()
        best_y = rows[-1].get("y_d") if rows and self.best_feasible else None
        d = self.kernel.diagnostics(self.state)
        return Progress(
            it, self.iterations, float(self.state.bests.best_value), len(rows), best_y,
            d.get("swap_acceptance"), d.get("coldest_value"),
        )  # fmt: skip

    def snapshot(self, it: int) -> dict:
        import jax

        from mjx_gait import checkpoint as ckpt

        return {
            "iteration": it,
            "state": ckpt.state_arrays(self.state),
            "key": np.asarray(jax.random.key_data(self.key)),
            "history": [dict(r) for r in self.history],  # copies: the run goes on
            "stage_bests": [dict(r) for r in self.stage_bests],
            "best_outcome": dict(self.best_outcome),
            "best_feasible": self.best_feasible,
            "best_iteration": self.best_iteration,
            "rollouts": self.rollouts,
        }

    def result(self) -> dict:
        b = self.state.bests
        design = b.feasible_design if self.best_feasible else b.best_design
        value = float(b.feasible_value if self.best_feasible else b.best_value)
        rows = self._rows()
        out = {
            "history": self.history,
            "best": {
                "design": res.design_list(np.asarray(design)),
                "outcome": res.outcome_dict(self.best_outcome),
                "feasible": self.best_feasible,
                "iteration": self.best_iteration,
                "objective": round(value, 4) if np.isfinite(value) else None,
            },
            "first_feasible_iteration": rows[0]["iteration"] if rows else None,
            "rollouts": self.rollouts,
            "method": self.method,
            "replicas": self.k,
            "iterations": self.done,
        }
        if self.stage_bests:  # an objective with a floor schedule that renewed its set
            out["stage_bests"] = self.stage_bests
        ladder = self.kernel.diagnostics(self.state).get("ladder")
        if ladder is not None:
            out["ladder"] = [float(f"{t:.6g}") for t in ladder]
        return out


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
