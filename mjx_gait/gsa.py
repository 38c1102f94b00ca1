"""Global sensitivity and tolerance of a design's outputs to an error model (docs/real-robot.md).

Engine-free: every function takes a *vectorised model* ``f(X) -> Y``, X (N, D) in the error
model's units (``mjx_gait.errormodel``), Y (N, k) (or (N,)), called ONCE per sample set (or once
per refinement round of the tolerance search) — how the batched evaluator is meant to run them.
A 0/1 feasibility column is an output like any other.

* ``sobol_indices`` — first-order S1 and total ST Sobol indices per output and per group, from
  SALib's Saltelli/Sobol sampling (N (G + 2) rows; N (2G + 2) with second order) and
  ``SALib.analyze.sobol`` (Saltelli 2010 for S1, Jansen for ST), with their bootstrap
  confidence half-widths.
* ``morris_screen`` — Morris elementary effects (μ, μ*, σ) per output and group, r (G + 1) rows.
* ``tolerance`` — per group, the largest σ scale s at which the feasible fraction stays
  ≥ target, on common samples scaled by s (monotone in practice, reproducible), with the exact
  (Clopper–Pearson) interval at that σ.

Groups: ``"factor"`` (one group per factor: the 10 servo offsets are one), ``"column"`` (each
column its own group), or a sequence giving each column's group name.  Columns with zero spread
(e.g. the factors ``ErrorModel.only`` holds) get no rows and no index: ``names`` lists the
groups that vary.

Both SALib methods sample the error model's *unit cube* (one uniform per column) and map the
points through ``ErrorModel.from_unit`` (the inverse CDFs), so every distribution of an error
model works and SALib's own ``dists`` are not needed; a SALib problem dict is accepted too and
sampled in its own space.  Morris samples the quantile range [tail, 1 − tail] (its levels 0 and
1 would be ±∞ for a normal); its μ* is in output units per sweep of that range (SALib's
Δy/Δ with Δ a fraction of the range).

On top of these, ``design_outputs`` makes ``f`` of one design from an evaluator (either
engine, built with ``make_evaluator(params=model.parameters())``) and ``analyse`` runs the
three for a design; ``python -m mjx_gait.sensitivity`` (``mjx_gait.cli.sensitivity``) is the
command around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjx_gait.errormodel import ErrorModel


@dataclass(frozen=True)
class _Setup:
    problem: dict
    names: tuple  # group (or column) names the indices are reported for
    to_x: object  # unit (or problem) points → X for f


def _group_list(model: ErrorModel, groups) -> list | None:
    if isinstance(groups, str):
        if groups == "factor":
            return list(model.groups)
        if groups == "column":
            return None
        raise ValueError(
            f"groups must be 'factor', 'column' or one name per column, got {groups!r}"
        )
    groups = [str(g) for g in groups]
    if len(groups) != model.D:
        raise ValueError(f"groups has {len(groups)} names, the error model has {model.D} columns")
    return groups


def _setup(model, groups, bounds=(0.0, 1.0)) -> _Setup:
    if isinstance(model, dict):  # a SALib problem in its own space
        problem = dict(model)
        if groups == "column":
            problem.pop("groups", None)
        elif not isinstance(groups, str):
            problem["groups"] = list(groups)
        names = tuple(dict.fromkeys(problem.get("groups") or problem["names"]))
        return _Setup(problem, names, lambda U: U)
    if not isinstance(model, ErrorModel):
        raise ValueError(f"model must be an ErrorModel or a SALib problem dict, got {type(model)}")
    glist = _group_list(model, groups)
    on = np.flatnonzero(model.std > 0)  # columns held at one value need no rows
    if on.size == 0:
        raise ValueError(f"error model {model.name!r} has no column with a nonzero spread")
    columns = [model.columns[i] for i in on]
    problem = {"num_vars": on.size, "names": columns, "bounds": [list(bounds)] * on.size}
    if glist is not None:
        glist = [glist[i] for i in on]
        problem["groups"] = glist
    names = tuple(dict.fromkeys(glist)) if glist is not None else tuple(columns)
    if len(names) == 1 and on.size > 1:  # SALib would silently treat the columns as ungrouped
        raise ValueError(f"only one group varies ({names[0]!r}): its indices are 1 by "
                         "definition; use groups='column' to rank its columns")  # fmt: skip

    def to_x(U):
        full = np.full((len(U), model.D), 0.5)  # any u gives a zero-spread column its value
        full[:, on] = U
        return model.from_unit(full)

    return _Setup(problem, names, to_x)


def _outputs(Y, n_rows: int, outputs) -> tuple[np.ndarray, tuple]:
    Y = np.asarray(Y, float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape[0] != n_rows:
        raise ValueError(f"f must return (N, k) or (N,) for N = {n_rows} rows, got {Y.shape}")
    if not np.all(np.isfinite(Y)):
        raise ValueError("f returned non-finite values (NaN or inf)")
    names = tuple(outputs) if outputs is not None else tuple(f"y{i}" for i in range(Y.shape[1]))
    if len(names) != Y.shape[1]:
        raise ValueError(f"{len(names)} output names for {Y.shape[1]} output columns")
    return Y, names


@dataclass(frozen=True)
class SobolIndices:
    """Sobol indices, arrays (k outputs, G groups); ``constant[j]``: output j did not vary
    (its indices are 0, not NaN)."""

    names: tuple
    outputs: tuple
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    constant: np.ndarray
    n_base: int
    n_evaluations: int
    S2: np.ndarray | None = None  # (k, G, G) second-order indices (upper triangle), if asked

    def ranking(self, output=0, by: str = "ST") -> list[tuple[str, float]]:
        """(group, index) pairs, largest first."""
        j = self.outputs.index(output) if isinstance(output, str) else int(output)
        v = getattr(self, by)[j]
        return [(self.names[i], float(v[i])) for i in np.argsort(-v, kind="stable")]

    def to_dict(self) -> dict:
        return {"method": "sobol", "names": list(self.names), "outputs": list(self.outputs),
                **{k: getattr(self, k).tolist() for k in ("S1", "S1_conf", "ST", "ST_conf",
                                                          "constant")},
                "n_base": self.n_base, "n_evaluations": self.n_evaluations,
                "S2": None if self.S2 is None else self.S2.tolist()}  # fmt: skip


def sobol_indices(f, model, n: int = 1024, seed: int = 0, groups="factor", outputs=None,
                  second_order: bool = False, num_resamples: int = 100,
                  conf_level: float = 0.95) -> SobolIndices:  # fmt: skip
    """Sobol S1 and ST of every output of ``f`` (module docstring), from ``n`` base samples
    (a power of two) of SALib's Sobol sequence; one call of ``f`` with every row."""
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    if int(n) != n or n < 2:
        raise ValueError(f"n must be a whole number >= 2, got {n}")
    s = _setup(model, groups)
    U = sample.sample(s.problem, int(n), calc_second_order=second_order, seed=seed)
    Y, names = _outputs(f(s.to_x(U)), len(U), outputs)
    G = len(s.names)
    out = {k: np.zeros((Y.shape[1], G)) for k in ("S1", "S1_conf", "ST", "ST_conf")}
    constant = np.zeros(Y.shape[1], bool)
    S2 = np.zeros((Y.shape[1], G, G)) if second_order else None
    for j in range(Y.shape[1]):
        if np.ptp(Y[:, j]) == 0:
            constant[j] = True
            continue
        r = analyze.analyze(s.problem, Y[:, j], calc_second_order=second_order,
                            num_resamples=num_resamples, conf_level=conf_level,
                            seed=seed)  # fmt: skip
        for k in out:
            out[k][j] = np.nan_to_num(np.asarray(r[k], float))
        if second_order:
            S2[j] = np.nan_to_num(np.asarray(r["S2"], float))
    return SobolIndices(s.names, names, out["S1"], out["S1_conf"], out["ST"], out["ST_conf"],
                        constant, int(n), len(U), S2)  # fmt: skip


@dataclass(frozen=True)
class MorrisIndices:
    """Morris screen, arrays (k outputs, G groups): μ, μ* (mean |EE|), σ of the EE, and μ*'s
    bootstrap confidence half-width."""

    names: tuple
    outputs: tuple
    mu: np.ndarray
    mu_star: np.ndarray
    sigma: np.ndarray
    mu_star_conf: np.ndarray
    n_evaluations: int

    def ranking(self, output=0) -> list[tuple[str, float]]:
        """(group, μ*) pairs, largest first."""
        j = self.outputs.index(output) if isinstance(output, str) else int(output)
        v = self.mu_star[j]
        return [(self.names[i], float(v[i])) for i in np.argsort(-v, kind="stable")]

    def to_dict(self) -> dict:
        return {"method": "morris", "names": list(self.names), "outputs": list(self.outputs),
                **{k: getattr(self, k).tolist() for k in ("mu", "mu_star", "sigma",
                                                          "mu_star_conf")},
                "n_evaluations": self.n_evaluations}  # fmt: skip


def morris_screen(
    f,
    model,
    trajectories: int = 32,
    seed: int = 0,
    groups="factor",
    outputs=None,
    num_levels: int = 4,
    tail: float = 0.01,
    num_resamples: int = 100,
    conf_level: float = 0.95,
) -> MorrisIndices:
    """Morris screen of every output of ``f``: ``trajectories`` one-at-a-time paths over the
    [tail, 1 − tail] quantile range; one call of ``f``."""  # fmt: skip
    from SALib.analyze import morris as analyze
    from SALib.sample import morris as sample

    if int(trajectories) != trajectories or trajectories < 2:
        raise ValueError(f"trajectories must be a whole number >= 2, got {trajectories}")
    if not 0 < tail < 0.5:
        raise ValueError(f"tail must be in (0, 0.5), got {tail}")
    s = _setup(model, groups, bounds=(tail, 1 - tail))
    U = sample.sample(s.problem, int(trajectories), num_levels=num_levels, seed=seed)
    Y, names = _outputs(f(s.to_x(U)), len(U), outputs)
    G = len(s.names)
    out = {k: np.zeros((Y.shape[1], G)) for k in ("mu", "mu_star", "sigma", "mu_star_conf")}
    for j in range(Y.shape[1]):
        r = analyze.analyze(s.problem, U, Y[:, j], num_resamples=num_resamples,
                            conf_level=conf_level, num_levels=num_levels,
                            seed=seed)  # fmt: skip
        for k in out:
            out[k][j] = np.nan_to_num(np.asarray(r[k], float))
    return MorrisIndices(s.names, names, out["mu"], out["mu_star"], out["sigma"],
                         out["mu_star_conf"], len(U))  # fmt: skip


@dataclass(frozen=True)
class Tolerance:
    """Tolerance of one group: the largest σ scale ``scale`` found at which the feasible
    fraction is ≥ target; ``sigma`` (per column of the group, its ``unit``) = scale × σ;
    ``k`` of ``n`` feasible there, ``interval`` its exact (Clopper–Pearson) interval;
    ``bracket`` (last scale that held, first that failed; None past ``s_max``); ``status``:
    ``ok``, ``beyond_max`` (held up to ``s_max``) or ``fails_at_zero`` (the other groups alone
    break it); ``monotone``: False if a larger scale tried held again.  Scale 0 with status
    ``ok`` held at s = 0 only: the answer is below ``bracket[1]``, the smallest scale tried
    (the report prints "< σ" there)."""

    group: str
    scale: float
    sigma: tuple
    unit: str
    k: int
    n: int
    interval: tuple
    bracket: tuple
    status: str
    monotone: bool
    model_sigma: tuple  #: the group's σ at scale 1 (the model's own), per column

    @property
    def fraction(self) -> float:
        return self.k / self.n

    def to_dict(self) -> dict:
        return {"group": self.group, "scale": self.scale, "sigma": list(self.sigma),
                "unit": self.unit, "k": self.k, "n": self.n, "fraction": self.fraction,
                "interval": list(self.interval), "bracket": list(self.bracket),
                "status": self.status, "monotone": self.monotone,
                "model_sigma": list(self.model_sigma)}  # fmt: skip


def tolerance(
    f,
    model: ErrorModel,
    groups=None,
    target: float = 0.95,
    n: int = 1024,
    seed: int = 0,
    others: str = "nominal",
    s_max: float = 4.0,
    points: int = 8,
    rounds: int = 3,
    confidence: float | None = None,
    level: float = 0.95,
) -> list[Tolerance]:
    """Per group (``groups``: factor or column names or ``ALL`` (every varying column at once:
    the whole model × s), ``"factor"`` (the default: every varying factor) or ``"column"``
    (every varying column: which servo to trim)), the largest σ scale
    s ∈ [0, s_max] at which ``f`` (X (N, D) → feasible (N,), 0/1) holds on ≥ ``target`` of
    ``n`` common samples (``model.unit_sample(n, seed)``, the group's deviations × s, the
    other groups × 1 (``others="nominal"``) or × 0 (``"zero"``)).

    Search: round 1 tries s = 0 and s_max · 2^−(points−2) … s_max (doubling); each later round
    tries ``points`` evenly spaced scales inside the bracket (last held, first failed), so
    ``rounds`` = 3 narrows a doubling bracket to 1/81 of it.  The answer is the largest scale
    below the first failure.  One call of ``f`` per round, every group's rows together
    (groups × points × n rows, a set of scales shared by several groups once).
    ``confidence``: hold on the exact lower bound at that confidence instead of the
    fraction."""
    from mjx_gait.uncertainty import exact_interval, exact_lower

    if not isinstance(model, ErrorModel):
        raise ValueError(f"tolerance needs an ErrorModel, got {type(model)}")
    if others not in ("nominal", "zero"):
        raise ValueError(f"others must be 'nominal' or 'zero', got {others!r}")
    if not 0 < target < 1:
        raise ValueError(f"target must be in (0, 1), got {target}")
    if not (s_max > 0 and points >= 2 and rounds >= 1):
        raise ValueError(f"need s_max > 0, points >= 2, rounds >= 1; got {s_max}, {points}, "
                         f"{rounds}")  # fmt: skip
    targets = group_columns(model, groups)
    groups = tuple(targets)
    base = np.full(model.D, 1.0 if others == "nominal" else 0.0)
    U = model.unit_sample(n, seed)
    n = len(U)

    def holds(k):
        if confidence is None:
            return k >= target * n
        return exact_lower(k, n, confidence) >= target

    def scale_of(g, s):
        v = base.copy()
        v[targets[g]] = s
        return v

    def run(trials):  # trials: [(group, scale)], one call of f
        # trials with the same scales on every column (s = 0 of each group with the others at
        # zero) are run once
        vecs = [scale_of(g, s) for g, s in trials]
        keys = [v.tobytes() for v in vecs]
        unique = dict(zip(keys, vecs, strict=True))  # first appearance order
        X = np.concatenate([model.from_unit(U, v) for v in unique.values()])
        y = np.asarray(f(X), float)
        if y.ndim == 2 and y.shape[1] == 1:
            y = y[:, 0]
        if y.shape != (len(X),):
            raise ValueError(f"f must return one feasibility value per row, (N,) for N = "
                             f"{len(X)}, got {y.shape}")  # fmt: skip
        if not np.all((y == 0) | (y == 1)):
            raise ValueError("f must return feasibility as 0/1 (or booleans)")
        counts = dict(zip(unique, (int(k) for k in y.reshape(len(unique), n).sum(axis=1)),
                          strict=True))  # fmt: skip
        return [counts[key] for key in keys]

    tried = {g: {} for g in groups}  # group -> {scale: k}
    first = [0.0] + [s_max * 2.0 ** -(points - 2 - i) for i in range(points - 1)]
    for r in range(rounds):
        trials = []
        for g in groups:
            if r == 0:
                trials += [(g, s) for s in first]
                continue
            lo, hi = _bracket(tried[g], holds)
            if lo is None or hi is None:  # fails at zero, or holds to s_max
                continue
            trials += [(g, lo + (hi - lo) * (i + 1) / (points + 1)) for i in range(points)]
        if not trials:
            break
        for (g, s), k in zip(trials, run(trials), strict=True):
            tried[g][float(s)] = k
    out = []
    std, units = model.std, model.units
    for g in groups:
        lo, hi = _bracket(tried[g], holds)
        scales = sorted(tried[g])
        monotone = not any(holds(tried[g][s]) for s in scales if hi is not None and s > hi)
        if lo is None:
            status, scale = "fails_at_zero", 0.0
        else:
            status, scale = ("beyond_max" if hi is None else "ok"), lo
        k = tried[g][scale]
        lo_i, hi_i = exact_interval(k, n, level)
        cols = targets[g]
        unit = units[cols[0]] if len({units[c] for c in cols}) == 1 else MIXED_UNITS
        out.append(Tolerance(g, scale, tuple(float(x) for x in scale * std[cols]),
                             unit, k, n, (float(lo_i), float(hi_i)),
                             (lo, hi), status, monotone,
                             tuple(float(x) for x in std[cols])))  # fmt: skip
    return out


#: The unit of a tolerance group whose columns have several (``ALL``): its answer is the scale.
MIXED_UNITS = "mixed"
#: The tolerance group that scales every varying column of the model at once: "how far must
#: the whole robot be trimmed" (the model × s), beside each factor alone.
ALL = "all"


def group_columns(model: ErrorModel, groups) -> dict[str, np.ndarray]:
    """Group name → the column indices it scales: ``None`` (every varying factor),
    ``"factor"``, ``"column"`` (every varying column), or a list of factor and column names
    and ``ALL`` (every varying column together)."""
    std = model.std
    by_factor = {g: np.arange(model.D)[sl] for g, sl in model.slices().items()}
    by_column = {c: np.array([i]) for i, c in enumerate(model.columns)}
    if groups is None or groups == "factor":
        return {g: by_factor[g] for g in model.varying()}
    if groups == "column":
        return {c: i for c, i in by_column.items() if std[i[0]] > 0}
    if isinstance(groups, str):
        groups = [groups]
    out = {}
    for g in groups:
        if g == ALL and g not in by_factor:
            out[g] = np.flatnonzero(std > 0)
            continue
        if g not in by_factor and g not in by_column:
            raise ValueError(f"no factor or column {g!r} in error model {model.name!r}; "
                             f"factors: {', '.join(model.factor_names)}")  # fmt: skip
        out[g] = by_factor.get(g, by_column.get(g))
    return out


def _bracket(tried: dict, holds) -> tuple:
    """(largest scale held below the first failure, the first failure); None for either side
    that does not exist."""
    lo = None
    for s in sorted(tried):
        if not holds(tried[s]):
            return lo, s
        lo = s
    return lo, None


# ------------------------------------------------------------------ a design on an evaluator

OUTPUT_COLUMNS = ("y_d", "x_d", "r_d", "feasible")  #: what ``design_outputs`` returns


def design_outputs(evaluate, design, model: ErrorModel, chunk: int | None = None):
    """``f(X) -> (N, 4)``: Y_d [mm], X_d [mm], R_d [deg] and feasibility (0/1, the paper's
    constraints on that one sample, ``objective.feasible``) of ``design`` (4, 5) [deg] on
    the error-model samples X (N, D), as one evaluator run in calls of ``chunk`` rollouts
    (default ``uncertainty.MC_CHUNK``).  ``evaluate``'s env rows must be ``model``'s columns
    (``model.parameters()``)."""
    from mjx_gait import objective as obj
    from mjx_gait import uncertainty as unc

    model.check_evaluator(evaluate)
    chunk = unc.MC_CHUNK if chunk is None else chunk
    d = np.asarray(design, float)[None]
    calls = []

    def f(X):
        out = unc.outcomes_on(evaluate, d, np.asarray(X, float), chunk)  # Outcome, (1, N)
        calls.append(len(X))
        ok = np.asarray(obj.feasible(out, evaluate.n_output_steps), float)
        cols = [np.asarray(getattr(out, k), float)[0] for k in OUTPUT_COLUMNS[:3]]
        return np.stack([*cols, ok[0]], axis=1)

    f.calls = calls  # rows of each call, for the record
    return f


PARTS = ("collapse", "sobol", "morris", "tolerance")  #: what ``analyse`` computes


def _fraction(f, X) -> dict:
    """Feasible k of n on the samples X (every constraint met) with the exact 95 % interval,
    the mean Y_d [mm] and 3σ of R_d [deg]."""
    from mjx_gait.uncertainty import exact_interval

    y = f(X)
    k, n = int(y[:, 3].sum()), len(X)
    lo, hi = exact_interval(k, n, 0.95)
    return {"k": k, "n": n, "fraction": k / n, "interval_95": [float(lo), float(hi)],
            "mean_y_d": float(y[:, 0].mean()),
            "3sigma_r_d": float(3 * y[:, 2].std(ddof=1))}  # fmt: skip


def collapse_table(f, model: ErrorModel, n: int = 256, seed: int = 0) -> dict:
    """The design (``f`` of ``design_outputs``) on ``n`` fresh independent samples of the whole
    model, of the floor alone and of each other factor alone (``ErrorModel.only``): name →
    feasible k of n with its exact 95 % interval, mean Y_d [mm] and 3σ of R_d [deg]."""
    rows = {"all": model}
    floor = [g for g in ("friction", "restitution") if g in model.factor_names]
    if floor:
        rows["floor only"] = model.floor_alone()
    for g in model.varying():
        if g not in floor:
            rows[f"{g} only"] = model.only(g)
    return {name: _fraction(f, m.random(n, seed=2_000_003 + 7919 * seed + i))
            for i, (name, m) in enumerate(rows.items())}  # fmt: skip


def analyse(
    evaluate, design, model: ErrorModel, *, sobol_n: int = 128, morris_trajectories: int = 16,
    tolerance_n: int = 256, target: float = 0.95, others: str = "zero", s_max: float = 4.0,
    points: int = 5, rounds: int = 2, check_n: int = 256, collapse_n: int = 256, seed: int = 0,
    parts=PARTS, echo=None, tolerance_groups=None,
) -> dict:  # fmt: skip
    """For ``design`` under ``model``, the ``parts`` (default all of ``PARTS``):

    - ``collapse``: ``collapse_table`` on ``collapse_n`` fresh samples (the whole model, the
      floor alone, each factor alone);
    - ``sobol``: Sobol indices per factor (``sobol_indices``, ``sobol_n`` base samples);
    - ``morris``: a Morris screen per column (``morris_screen``: which servo);
    - ``tolerance``: per factor, the largest σ scale at which the design stays ≥ ``target``
      feasible on ``tolerance_n`` common samples (``tolerance``; ``others`` "zero": that factor
      alone), and for each tolerance found, a direct Monte Carlo check on ``check_n`` fresh
      independent samples at that σ (``ErrorModel.random``; 0: none).  Where two or more
      factors vary, the group ``ALL`` follows them: the whole model × s, every error at once.
      ``tolerance_groups``: only these groups (factor or column names, ``ALL``), in order.

    Returns a JSON-ready dict (keys ``error_model``, ``rollouts`` and one per part; the
    tolerance's checks under ``checks``).  ``echo``: called with a line as each part starts."""
    unknown = set(parts) - set(PARTS)
    if unknown or not parts:
        raise ValueError(f"parts must be some of {', '.join(PARTS)}, got {list(parts)}")
    echo = echo or (lambda text: None)
    f = design_outputs(evaluate, design, model)
    g = len(model.varying())
    doc = {"error_model": model.to_dict(), "outputs": list(OUTPUT_COLUMNS),
           "units": ["mm", "mm", "deg", "1"], "seed": int(seed), "parts": list(parts)}  # fmt: skip
    if "collapse" in parts:
        echo(f"collapse: {collapse_n} fresh samples each of the model, the floor and {g - 2} "
             "factors alone")  # fmt: skip
        doc["collapse"] = {"n": collapse_n, "rows": collapse_table(f, model, collapse_n, seed)}
    if "sobol" in parts:
        echo(f"Sobol: {sobol_n * (g + 2)} rollouts")
        doc["sobol"] = sobol_indices(f, model, n=sobol_n, seed=seed, groups="factor",
                                     outputs=OUTPUT_COLUMNS).to_dict()  # fmt: skip
    if "morris" in parts:
        echo(f"Morris: {morris_trajectories * (int(np.sum(model.std > 0)) + 1)} rollouts")
        doc["morris"] = morris_screen(
            f, model, trajectories=morris_trajectories, seed=seed, groups="column",
            outputs=OUTPUT_COLUMNS,
        ).to_dict()  # fmt: skip
    if "tolerance" in parts:
        groups = (list(tolerance_groups) if tolerance_groups is not None
                  else list(model.varying()) + ([ALL] if g > 1 else []))  # fmt: skip
        echo(f"tolerance: up to {rounds} rounds of {len(groups)} groups x {points} scales x "
             f"{tolerance_n} samples")  # fmt: skip
        tol = tolerance(lambda X: f(X)[:, 3], model, groups=groups, target=target,
                        n=tolerance_n, seed=seed, others=others, s_max=s_max, points=points,
                        rounds=rounds)  # fmt: skip
        doc["tolerance"] = {"target": target, "others": others, "n": tolerance_n,
                            "rounds": rounds, "points": points,
                            "groups": [t.to_dict() for t in tol]}  # fmt: skip
        doc["checks"] = tolerance_checks(f, model, tol, others, check_n, seed, echo)
    doc["rollouts"] = int(sum(f.calls))
    return doc


def check_index(model: ErrorModel, group: str) -> int:
    """The place of ``group`` in the model's own list of tolerance groups (every varying
    factor, then ``ALL``, then every column), which seeds its check's samples: a group's
    check is then the same whichever groups were asked for, and in whatever order."""
    canonical = list(model.varying()) + [ALL] + list(model.columns)
    return canonical.index(group)


def tolerance_checks(f, model, tol, others: str, n: int, seed: int = 0, echo=None) -> list:
    """A direct Monte Carlo on ``n`` fresh samples (``ErrorModel.random``) at each tolerance
    of ``tol`` found above s = 0, the other groups as in the search (``others``), with ``f``
    the outputs of ``design_outputs``: it "agrees" when its fraction lies in the tolerance's
    exact 95 % interval.  Each check's samples are seeded by ``seed`` and the group's place
    in the model's own list (``check_index``), not by its place in ``tol``."""
    if not n:
        return []
    echo = echo or (lambda text: None)
    echo(f"checks: {n} fresh samples at each tolerance found")
    out = []
    for t in tol:
        if t.status != "ok" or t.scale == 0:  # nothing to check where only s = 0 held
            continue
        scale = np.full(model.D, 1.0 if others == "nominal" else 0.0)
        scale[group_columns(model, [t.group])[t.group]] = t.scale
        j = check_index(model, t.group)
        row = _fraction(f, model.random(n, seed=1_000_003 + 7919 * seed + j, scale=scale))
        out.append({"group": t.group, "scale": t.scale, **row,
                    "tolerance_interval_95": list(t.interval),
                    "agrees": bool(t.interval[0] <= row["fraction"] <= t.interval[1])})  # fmt: skip
    return out


def _sigma_text(t: dict) -> str:
    if t["scale"] == 0 and t["status"] == "ok" and t["bracket"][1] is not None:
        # held at s = 0 only: the answer is below the smallest scale tried, not zero
        bound = t["bracket"][1]
        if t["unit"] == MIXED_UNITS:
            return f"model x < {bound:.3g}"
        if t.get("model_sigma"):  # documents written before 5cbd57f lack it
            return f"< {max(t['model_sigma']) * bound:.3g} {t['unit']}"
    if t["unit"] == MIXED_UNITS:
        return f"model x {t['scale']:.3g}"
    sig = sorted(set(round(v, 4) for v in t["sigma"]))
    text = f"{sig[0]:g}" if len(sig) == 1 else f"{sig[0]:g}..{sig[-1]:g}"
    return f"{text} {t['unit']}"


def tolerance_csv(doc: dict) -> str:
    """The tolerance table of an ``analyse`` document as CSV (one row per group): the scale
    that held, the smallest that failed (``failed_scale``, the bracket's top), σ at the scale
    that held, the counts and their exact 95 % interval, and the direct check."""
    checks = {c["group"]: c for c in doc.get("checks", [])}
    if "tolerance" not in doc:
        return ""
    lines = ["factor,status,scale,failed_scale,sigma,unit,k,n,fraction,lower_95,upper_95,"
             "check_k,check_n,check_fraction,check_agrees"]  # fmt: skip
    for t in doc["tolerance"]["groups"]:
        c = checks.get(t["group"], {})
        # one σ per row: the largest of the group's; none for a group of mixed units
        sig = "" if t["unit"] == MIXED_UNITS else round(max(t["sigma"], default=0.0), 5)
        # the bracket's top: the smallest scale tried that failed (empty: none failed), so a
        # tolerance that held only at s = 0 reads as "below failed_scale", not as σ 0
        failed = "" if t["bracket"][1] is None else round(t["bracket"][1], 4)
        row = [t["group"], t["status"], round(t["scale"], 4), failed, sig, t["unit"], t["k"],
               t["n"], round(t["fraction"], 4), round(t["interval"][0], 4),
               round(t["interval"][1], 4), c.get("k", ""), c.get("n", ""),
               "" if not c else round(c["fraction"], 4), "" if not c else c["agrees"]]  # fmt: skip
        lines.append(",".join(str(v) for v in row))
    return "\n".join(lines) + "\n"


def format_report(doc: dict) -> str:
    """The printed report of an ``analyse`` document: Sobol indices per factor, the Morris
    screen's largest columns, the tolerance table with its checks."""
    lines = []
    c = doc.get("collapse")
    if c:
        lines.append(f"The design on {c['n']} fresh samples of each: feasible [exact 95 %], "
                     "mean Y_d, 3sig R_d")  # fmt: skip
        for name, r in c["rows"].items():
            lines.append(f"  {name:18s} {r['fraction']:6.3f} [{r['interval_95'][0]:.3f}, "
                         f"{r['interval_95'][1]:.3f}]  {r['mean_y_d']:7.1f} mm  "
                         f"{r['3sigma_r_d']:6.1f} deg")  # fmt: skip
    s = doc.get("sobol")
    if s:
        outs = s["outputs"]
        lines.append(f"Sobol indices (S1 / ST) per factor, {s['n_evaluations']} rollouts "
                     f"(N = {s['n_base']})")  # fmt: skip
        lines.append(f"{'factor':12s} " + " ".join(f"{o:>13s}" for o in outs))
        for i, name in enumerate(s["names"]):
            cells = [f"{s['S1'][j][i]:6.2f}/{s['ST'][j][i]:5.2f}" for j in range(len(outs))]
            lines.append(f"{name:12s} " + " ".join(f"{c:>13s}" for c in cells))
    m = doc.get("morris")
    for out in ("r_d", "feasible") if m else ():
        j = m["outputs"].index(out)
        order = np.argsort(-np.asarray(m["mu_star"][j]), kind="stable")[:5]
        top = ", ".join(f"{m['names'][i]} {m['mu_star'][j][i]:.3g}" for i in order)
        lines.append(f"Morris mu* of {out}, largest ({m['n_evaluations']} rollouts): {top}")
    t = doc.get("tolerance")
    if not t:
        return "\n".join(lines)
    checks = {c["group"]: c for c in doc.get("checks", [])}
    lines.append(f"Tolerance: largest sigma with >= {t['target']:g} feasible on {t['n']} common "
                 f"samples (other factors: {t['others']}); check: fresh samples there")  # fmt: skip
    lines.append(f"{'factor':12s} {'status':13s} {'scale':>6s} {'sigma':>16s} {'feasible':>20s} "
                 f"{'check':>22s}")  # fmt: skip
    for g in t["groups"]:
        c = checks.get(g["group"])
        chk = "" if not c else (f"{c['k']}/{c['n']} = {c['fraction']:.3f} "
                                f"{'ok' if c['agrees'] else 'OUT'}")  # fmt: skip
        lines.append(
            f"{g['group']:12s} {g['status']:13s} {g['scale']:6.3f} {_sigma_text(g):>16s} "
            f"{g['k']:>4d}/{g['n']} [{g['interval'][0]:.3f}, {g['interval'][1]:.3f}] {chk:>22s}"
        )
    return "\n".join(lines)
