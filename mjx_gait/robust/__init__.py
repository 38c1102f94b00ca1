"""The package's main job as a function: deterministic SA, then robust SA, then
Monte Carlo validation (paper Fig. 1; docs/annealing.md, docs/robust.md).

``pipeline(evaluate, start, config(...))`` runs the three stages and returns the
results document; the command ``python -m mjx_gait.robust`` (``mjx_gait.cli.robust``)
calls it and writes the files.  The stages:

1. The deterministic search from ``paper-initial`` on F = −Y_d + γP at the nominal
   floor (μ_1, μ_2) = (0.1, 0.1): by default ``restarts`` (16 SA chains in one batch
   for 103 iterations, the MJX wall time of the paper's 500 single-proposal SA
   iterations; ``method="sa"`` for the paper's; docs/annealing.md).
2. If it found a feasible design: robust SA (1200 iterations) from its best on
   F = −f + γP, f = μ_Yd − σ²_Yd (Eq. 28 with the variance penalised; preset
   ``paper-eq28`` adds it as printed), the 3σ constraints of docs/robust.md and h_1 at
   the nominal floor.  σ from FOSM: ``jax.jacfwd`` through every rollout.
3. Monte Carlo validation of both final designs with common samples
   u ~ N((0.1, 0.1), diag(0.01², 0.01²)): FOSM and MC μ/σ side by side for all
   four outputs, and the share of samples that meet every constraint.

The command writes ``DIR/results.json`` (sections ``deterministic``, ``robust``,
``validation``), ``DIR/run.json`` (wall times) and the tables as CSV
(``tab3.csv``, ``tab5.csv``, ``tab6.csv``, ``validation.csv``), each atomically,
then the paper's figures as PNG (``fig05_com.png`` ... ``fig17_knee_ankle.png``,
``fosm_vs_mc.png``; see ``mjx_gait.plots``; ``--no-figures`` skips them) and, with
``--video``, ``walk.mp4`` of the robust optimum (``mjx_gait.video``).
``--quick`` runs a short budget from the bundled ``mjx-sa0`` design (the
deterministic optimum of the default run) so that every stage runs in minutes.
Both SA stages checkpoint to ``DIR/checkpoint.npz``; ``--resume DIR`` continues.
"""

from __future__ import annotations

import io
import time

import numpy as np

from mjx_gait import results as res
from mjx_gait import search

DEFAULTS = {
    # deterministic stage: search.DEFAULTS' method (restarts, K = 16) for
    # search.default_iterations(method) iterations (103; 500 for --method sa, the paper's)
    "iterations": None,
    "robust_method": "sa",  # the robust stage: the paper's one-proposal SA (docs/robust.md)
    # the robust stage's estimator (docs/robust.md "Estimators"): "sample" (P floors per
    # proposal, chance constraint), "sigma" (sigma points) or "fosm" (the paper's Eq. 36)
    "estimator": "sample",
    "robust_iterations": None,  # None: ROBUST_ITERATIONS[estimator]
    "floors": 32,  # P, floors per proposal of the sample estimator
    "screen": 8,  # ... of which a proposal runs the min(screen, floors) most extreme first,
    # the rest only if it is feasible on all of them
    "renew_every": 25,  # [iterations] a fresh floor set every this many (0: never)
    "target": 0.95,  # chance constraint: lower bound of P(feasible) >= target
    "confidence": 0.9,  # one-sided confidence of that lower bound (Wilson): with P = 32 it
    # reaches 0.95 only when all 32 floors are feasible (32/32 gives 0.951)
    "chance_weight": 100.0,  # [mm per unit of probability] penalty of a shortfall
    "sigma_rule": "ut",  # sigma points: "ut" (2n + 1) or "gh" (3^n)
    "mc_samples": 1024,  # validation floors, from a stream the optimizer never sees
    "mc_seed": 2024,  # seed of the validation floors (common to both designs)
    "mean": [0.1, 0.1],  # U = (friction, restitution), nominal (--friction, --restitution)
    "sigma": [0.01, 0.01],  # σ_u (docs/model.md)
    "weights": "default",  # or "paper-eq28"
    "start": "paper-initial",
    # robust SA starts from a feasible optimum: a local search, not a new exploration
    "robust_t_start": 10.0,  # [objective units]
    "robust_t_end": 0.1,
    # sample / sigma robust stages (measured, docs/robust.md); --estimator fosm: 0.1 -> 0.01
    "robust_step_start": None,  # fraction of each bound's width (None: by estimator)
    "robust_step_end": None,
    "robust_explore_fraction": 0.0,
}
QUICK = {
    "iterations": 10,
    "robust_iterations": 10,
    "mc_samples": 16,
    "start": "mjx-sa0",
    "floors": 8,
    "screen": 4,
    "renew_every": 5,
}
#: robust iterations by estimator when none are given (the pipeline's 30-minute budget on
#: the 2-core CPU for sample; the paper's 1200 for fosm; docs/robust.md)
ROBUST_ITERATIONS = {"sample": 200, "sigma": 400, "fosm": 1200}
#: the robust stage's move size (start, end) [fraction of each bound's width] by estimator:
#: the sampled estimators end finer, since their feasible set (every floor feasible) is narrow;
#: they start as large as FOSM's, which finds a first such design quickly (docs/robust.md)
ROBUST_STEPS = {"sample": (0.1, 0.005), "sigma": (0.1, 0.005), "fosm": (0.1, 0.01)}


# ---------------------------------------------------------------- objective


def robust_objective(evaluate, mean, sigma, weights="default", gamma: float = 1.0):
    """The robust F of designs (N, 4, 5) through FOSM (values and ``jax.jacfwd``
    Jacobians in one evaluator call) → ``search.Evaluation`` with μ and σ recorded."""
    from mjx_gait import objective as obj
    from mjx_gait import uncertainty as unc

    w = obj.ROBUST_PRESETS[weights] if isinstance(weights, str) else weights
    mean = np.asarray(mean, float)
    sigma = np.asarray(sigma, float)
    n = evaluate.n_output_steps

    def f(designs):
        out, jac = unc.values_and_jacobians(np.asarray(designs), mean, evaluator=evaluate)
        fo = unc.fosm_from(out, jac, mean, sigma, n)
        value = np.asarray(obj.robust_objective(fo.mean, fo.std, fo.n_s, w, gamma, n))
        ok = np.asarray(obj.robust_feasible(fo.mean, fo.std, fo.n_s, n, w.k_sigma))
        fields = {k: getattr(fo.mean, k) for k in unc.OUTPUTS}
        fields["n_s"] = fo.n_s
        fields.update({f"sigma_{k}": getattr(fo.std, k) for k in unc.OUTPUTS})
        return search.Evaluation(value, ok, fields)

    return f


ESTIMATORS = ("sample", "sigma", "fosm")  #: the robust stage's estimators (docs/robust.md)

#: seed streams (numpy SeedSequence entropy) of the floors: the optimizer's and the
#: validation's never overlap
OPTIMIZER_STREAM, VALIDATION_STREAM = 16001, 16002


def floor_seed(stream: int, seed: int, index: int = 0) -> int:
    """A 32-bit seed for floor set ``index`` of run ``seed`` in ``stream``."""
    ss = np.random.SeedSequence([int(stream), int(seed), int(index)])
    return int(ss.generate_state(1)[0])


class SampledObjective:
    """The robust F of designs (N, 4, 5) by a sampled or sigma-point estimator
    (docs/robust.md "Estimators"): every design on the same floors in one evaluator call.

    F = −μ_Yd + γ Σ_j max(g_j, 0) + w_c · max(0, target − L), where the g_j are the
    paper's bands from the same samples (|μ_Xd| + 3σ_Xd ≤ 30 mm, |μ_Rd| + 3σ_Rd ≤ 5°,
    μ_Zh − 3σ_Zh ≥ 200 mm), L the one-sided lower confidence bound of P(feasible)
    (falls and infeasible floors count) and w_c = ``chance_weight`` [mm per unit of
    probability].  A design is robust-feasible when every g_j ≤ 0 and L ≥ target.

    ``estimator="sample"``: P = ``floors`` quasi-random normal floors (``qmc_floors``),
    renewed every ``renew_every`` iterations (``stage_of`` / ``renew``, called by
    ``search.run``, which then re-scores its current and best designs on the new set).
    A design is first run on the ``screen`` most extreme floors of the set (largest
    normalised distance from the mean); only if it is feasible on all of them does it run
    on the rest (a design that fails one floor cannot reach L ≥ target at the default P,
    and its F already carries the penalty).
    ``estimator="sigma"``: the fixed ``sigma_points`` (``sigma_rule`` "ut": 2n + 1, "gh": 3ⁿ).
    """

    def __init__(self, evaluate, cfg: dict):
        from mjx_gait import objective as obj
        from mjx_gait import uncertainty as unc

        self.ev, self.unc, self.obj = evaluate, unc, obj
        self.estimator = cfg["estimator"]
        self.mean = np.asarray(cfg["mean"], float)
        self.sigma = np.asarray(cfg["sigma"], float)
        self.gamma, self.k = float(cfg["gamma"]), float(obj.K_SIGMA)
        self.target, self.weight = float(cfg["target"]), float(cfg["chance_weight"])
        self.confidence = float(cfg["confidence"])
        self.seed, self.every = int(cfg["seed"]), int(cfg["renew_every"])
        self.n_floors = int(cfg["floors"])
        self.screen = min(int(cfg["screen"]), self.n_floors)  # 0 < screen: checked in config
        self.n = evaluate.n_output_steps
        self.stage, self.weights = None, None
        if self.estimator == "sigma":
            self.points, self.weights = unc.sigma_points(self.mean, self.sigma, cfg["sigma_rule"])
            self.stage = 0
        elif self.estimator != "sample":
            raise ValueError(f"SampledObjective: estimator must be 'sample' or 'sigma', got "
                             f"{self.estimator!r}")  # fmt: skip
        elif self.screen < 1:
            raise ValueError(f"screen must be >= 1, got {self.screen}")

    # -- the floor schedule (search.run calls these)
    def stage_of(self, it: int) -> int:
        if self.estimator != "sample" or self.every <= 0 or it <= 0:
            return 0
        return (int(it) - 1) // self.every

    def renew(self, stage: int) -> None:
        if self.estimator != "sample" or stage == self.stage:
            return
        seed = floor_seed(OPTIMIZER_STREAM, self.seed, stage)
        pts = self.unc.qmc_floors(self.n_floors, self.mean, self.sigma, seed, self.ev.params)
        # the most extreme floors first (largest normalised distance from the mean): they
        # screen a proposal, since a gait that fails anywhere mostly fails at the tails (the
        # V of the heading); a proposal that passes runs on all P, so its estimate is unbiased
        z = np.sum(((pts - self.mean) / np.where(self.sigma > 0, self.sigma, 1.0)) ** 2, axis=1)
        self.points = pts[np.argsort(-z, kind="stable")]
        self.stage = stage

    # -- F
    def estimate(self, designs):
        """The ``Estimate`` of designs (N, 4, 5) on the current floors (screened)."""
        import jax

        unc = self.unc
        d = np.asarray(designs, float)
        if self.estimator == "sigma":
            out = jax.tree_util.tree_map(np.asarray, self.ev(d, self.points[None]))
            return [unc.estimate_from(out, self.points, self.weights, self.n,
                                      method="sigma")]  # fmt: skip
        first = jax.tree_util.tree_map(np.asarray, self.ev(d, self.points[None, : self.screen]))
        if self.screen == self.n_floors:
            return [self._sample(first, self.points)]
        ok = np.asarray(self.obj.feasible(first, self.n)).all(axis=1)
        rows = np.flatnonzero(ok)
        ests = []
        if len(rows):
            pad = np.concatenate([rows, np.repeat(rows[:1], len(d) - len(rows))])
            rest = jax.tree_util.tree_map(
                np.asarray, self.ev(d[pad], self.points[None, self.screen :])
            )
        for i in range(len(d)):
            o, pts = _row_of(first, i), self.points[: self.screen]
            if ok[i]:
                j = int(np.flatnonzero(rows == i)[0])
                o = jax.tree_util.tree_map(_join, o, _row_of(rest, j))
                pts = self.points
            ests.append(self._sample(o, pts))
        return ests

    def _sample(self, out, pts):
        return self.unc.estimate_from(out, pts, None, self.n, confidence=self.confidence)

    def __call__(self, designs):
        from mjx_gait import objective as obj

        ests = self.estimate(designs)
        rows = []
        for e in ests:
            m, s = e.mean, e.std
            c = obj.robust_constraints(m, s, np.full(len(m.y_d), self.n), self.n, self.k)
            band = sum(np.maximum(np.asarray(g), 0) for g in (c.g1, c.g2, c.g3))
            short = np.maximum(self.target - e.feasible_lower, 0)
            f = -m.y_d + self.gamma * band + self.weight * short
            finite = np.isfinite(f) & np.all([np.isfinite(v) for v in (*m, *s)], axis=0)
            value = np.where(finite, f, np.inf)
            ok = (
                finite & (np.asarray(c.g1) <= 0) & (np.asarray(c.g2) <= 0) & (np.asarray(c.g3) <= 0)
            )
            ok &= e.feasible_lower >= self.target
            rows.append((value, ok, e))
        value = np.concatenate([r[0] for r in rows])
        ok = np.concatenate([r[1] for r in rows])
        fields = {}
        for k in self.unc.OUTPUTS:
            fields[k] = np.concatenate([getattr(r[2].mean, k) for r in rows])
            fields[f"sigma_{k}"] = np.concatenate([getattr(r[2].std, k) for r in rows])
        fields["n_s"] = np.concatenate([r[2].n_s.min(axis=1) for r in rows])
        for k in ("feasible_fraction", "feasible_lower", "standing_fraction"):
            fields[k] = np.concatenate([getattr(r[2], k) for r in rows])
        fields["floors"] = np.concatenate([np.full(len(r[0]), r[2].n) for r in rows])
        return search.Evaluation(value, ok, fields)


def stage_objective(evaluate, cfg: dict):
    """The robust stage's objective for ``cfg["estimator"]``: ``SampledObjective`` for
    "sample" and "sigma", ``robust_objective`` (FOSM, Eq. 36, with ``cfg["weights"]``) for
    "fosm"."""
    if cfg["estimator"] == "fosm":
        return robust_objective(evaluate, cfg["mean"], cfg["sigma"], cfg["weights"], cfg["gamma"])
    return SampledObjective(evaluate, cfg)


def estimator_record(cfg: dict) -> dict:
    """What results.json records of the robust stage's estimator: its name, P, and the
    seed of every floor set it used (one per ``renew_every`` iterations)."""
    est = cfg["estimator"]
    rec = {"estimator": est}
    if est == "sample":
        n = cfg["robust_iterations"]
        stages = 1 if cfg["renew_every"] <= 0 else max(1, -(-n // cfg["renew_every"]))
        rec.update(floors=cfg["floors"], screen=cfg["screen"], renew_every=cfg["renew_every"],
                   floor_seeds=[floor_seed(OPTIMIZER_STREAM, cfg["seed"], i)
                                for i in range(stages)],
                   target=cfg["target"], confidence=cfg["confidence"],
                   chance_weight=cfg["chance_weight"])  # fmt: skip
    elif est == "sigma":
        rec.update(floors=2 * len(cfg["mean"]) + 1 if cfg["sigma_rule"] == "ut"
                   else 3 ** len(cfg["mean"]), sigma_rule=cfg["sigma_rule"],
                   target=cfg["target"], chance_weight=cfg["chance_weight"])  # fmt: skip
    else:
        rec["weights"] = cfg["weights"]
    return rec


def _row_of(tree, i: int):
    """Row ``i`` of every (B, ...) leaf, kept as a batch of one."""
    import jax

    return jax.tree_util.tree_map(lambda x: x[i : i + 1], tree)


def _join(a, b):
    return np.concatenate([a, b], axis=1)


def robust_config(cfg: dict) -> dict:
    """The SA schedule of the robust stage (``robust_*`` entries of ``cfg``)."""
    keys = ("t_start", "t_end", "step_start", "step_end", "explore_fraction")
    return dict(cfg, **{k: cfg[f"robust_{k}"] for k in keys})


# ---------------------------------------------------------------- validation


def validate(designs: dict, evaluate, cfg: dict, mc_evaluate=None) -> dict:
    """FOSM and Monte Carlo of each named design (common samples) → JSON-ready dict.

    FOSM runs on ``evaluate`` (MJX: ``jax.jacfwd``); the Monte Carlo on
    ``mc_evaluate`` if given (e.g. ``make_evaluator(engine="c")``), else on ``evaluate``."""
    import jax

    from mjx_gait import uncertainty as unc

    names = list(designs)
    x = np.stack([np.asarray(designs[k], float) for k in names])
    # one design at a time: the same compiled shape as the robust SA's proposals
    parts = [unc.values_and_jacobians(x[i : i + 1], cfg["mean"], evaluator=evaluate) for i in
             range(len(x))]  # fmt: skip
    out = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *[p[0] for p in parts])
    jac = np.concatenate([p[1] for p in parts])
    fo = unc.fosm_from(out, jac, cfg["mean"], cfg["sigma"], evaluate.n_output_steps)
    # fresh floors: the validation stream, which no optimizer stage draws from
    fseed = floor_seed(VALIDATION_STREAM, cfg["mc_seed"])
    mc = unc.monte_carlo(
        x, cfg["mc_samples"], cfg["mean"], cfg["sigma"], fseed,
        evaluator=mc_evaluate or evaluate,
    )  # fmt: skip
    out = {"samples": int(cfg["mc_samples"]), "seed": int(cfg["mc_seed"]), "floor_seed": fseed,
           "designs": {}}  # fmt: skip
    notes = []
    for i, name in enumerate(names):
        rows = {}
        for k in unc.OUTPUTS:
            s_f, s_m = float(getattr(fo.std, k)[i]), float(getattr(mc.std, k)[i])
            ratio = s_m / s_f if np.isfinite(s_f) and s_f > 0 else None
            rows[k] = {
                "unit": unc.UNITS[k],
                "fosm_mean": _num(getattr(fo.mean, k)[i]),
                "fosm_std": _num(s_f),
                "mc_mean": _num(getattr(mc.mean, k)[i]),
                "mc_std": _num(s_m),
                "mc_over_fosm_std": None if ratio is None else round(ratio, 4),
            }
            if ratio is None:
                notes.append(f"{name}: FOSM σ of {k} is undefined (nominal rollout falls)")
            elif ratio > 2 or ratio < 0.5:
                notes.append(
                    f"{name}: MC and FOSM σ of {k} differ by more than 2x "
                    f"(MC {s_m:.3g} vs FOSM {s_f:.3g} {unc.UNITS[k]}, ratio {ratio:.2f})"
                )
        k_ok = int(round(float(mc.feasible_fraction[i]) * len(mc.samples)))
        lo = unc.wilson_lower(k_ok, len(mc.samples), 0.975)
        hi = 1.0 - unc.wilson_lower(len(mc.samples) - k_ok, len(mc.samples), 0.975)
        out["designs"][name] = {
            "outputs": rows,
            "fosm_n_s": int(fo.n_s[i]),
            "feasible_fraction": round(float(mc.feasible_fraction[i]), 4),
            "feasible_interval_95": [round(float(lo), 4), round(float(hi), 4)],  # Wilson
            "survived_fraction": round(float(mc.survived_fraction[i]), 4),
            "mc_3sigma_x_d": round(3 * float(mc.std.x_d[i]), 4),
            "mc_3sigma_r_d": round(3 * float(mc.std.r_d[i]), 4),
        }
    out["notes"] = notes
    if "deterministic" in out["designs"] and "robust" in out["designs"]:
        a, b = out["designs"]["deterministic"], out["designs"]["robust"]
        out["robust_vs_deterministic"] = {
            "feasible_fraction_not_lower": b["feasible_fraction"] >= a["feasible_fraction"],
            "mc_3sigma_x_d_not_higher": b["mc_3sigma_x_d"] <= a["mc_3sigma_x_d"],
            "mc_3sigma_r_d_not_higher": b["mc_3sigma_r_d"] <= a["mc_3sigma_r_d"],
        }
    return out


def _num(v):
    v = float(v)
    return round(v, 4) if np.isfinite(v) else None


# ---------------------------------------------------------------- tables


def _csv(header, rows) -> str:
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    for r in rows:
        buf.write(",".join("" if v is None else str(v) for v in r) + "\n")
    return buf.getvalue()


def tables(doc: dict) -> dict:
    """The CSV tables of a results document: name → text."""
    out = {}
    det = doc["deterministic"]["history"]
    out["tab3.csv"] = _csv(
        ["iteration", "y_d_mm", "x_d_mm", "r_d_deg", "z_h_mm", "n_s"],
        [[r["iteration"], r["y_d"], r["x_d"], r["r_d"], r["z_h"], r["n_s"]] for r in det],
    )
    rob = (doc.get("robust") or {}).get("history", [])
    out["tab5.csv"] = _csv(
        ["iteration", "mu_y_d_mm", "sigma_y_d_mm"],
        [[r["iteration"], r["y_d"], r["sigma_y_d"]] for r in rob],
    )
    out["tab6.csv"] = _csv(
        ["iteration", "mu_x_d_mm", "3sigma_x_d_mm", "mu_r_d_deg", "3sigma_r_d_deg"],
        [
            [r["iteration"], r["x_d"], _times3(r["sigma_x_d"]), r["r_d"], _times3(r["sigma_r_d"])]
            for r in rob
        ],
    )
    rows = []
    for name, d in doc["validation"]["designs"].items():
        for k, v in d["outputs"].items():
            rows.append(
                [name, k, v["unit"], v["fosm_mean"], v["fosm_std"], v["mc_mean"], v["mc_std"],
                 v["mc_over_fosm_std"], d["feasible_fraction"]]
            )  # fmt: skip
    out["validation.csv"] = _csv(
        ["design", "output", "unit", "fosm_mean", "fosm_std", "mc_mean", "mc_std",
         "mc_over_fosm_std", "mc_feasible_fraction"],
        rows,
    )  # fmt: skip
    return out


def _times3(v):
    return None if v is None else round(3 * v, 4)


def format_robust_history(history: list) -> str:
    lines = [
        "Robust feasible results (Tab. 5 and Tab. 6)",
        f"{'Run':>5} {'mu_Yd':>8} {'sig_Yd':>7} {'mu_Xd':>8} {'3sig_Xd':>8} {'mu_Rd':>7} "
        f"{'3sig_Rd':>8}",
    ]
    for r in history:
        lines.append(
            f"{r['iteration']:5d} {r['y_d']:8.1f} {r['sigma_y_d']:7.2f} {r['x_d']:8.1f} "
            f"{3 * r['sigma_x_d']:8.2f} {r['r_d']:7.2f} {3 * r['sigma_r_d']:8.2f}"
        )
    if not history:
        lines.append("  (no robust feasible design found)")
    return "\n".join(lines)


def format_validation(v: dict) -> str:
    lines = [
        f"Monte Carlo validation ({v['samples']} fresh common floors, seed {v['seed']}) vs FOSM",
        f"{'design':14s} {'out':4s} {'unit':4s} {'FOSM mu':>9} {'FOSM sig':>9} {'MC mu':>9} "
        f"{'MC sig':>9} {'MC/FOSM':>8}",
    ]
    for name, d in v["designs"].items():
        for k, r in d["outputs"].items():
            ratio = r["mc_over_fosm_std"]
            lines.append(
                f"{name:14s} {k:4s} {r['unit']:4s} {_f(r['fosm_mean'])} {_f(r['fosm_std'])} "
                f"{_f(r['mc_mean'])} {_f(r['mc_std'])} "
                f"{'-' if ratio is None else f'{ratio:.2f}':>8}"
            )
        lines.append(
            f"{name:14s} MC feasible fraction {d['feasible_fraction']:.3f} "
            f"{_interval(d.get('feasible_interval_95'))}"
            f"(standing {d['survived_fraction']:.3f}); MC 3sig X_d {d['mc_3sigma_x_d']:.2f} mm, "
            f"3sig R_d {d['mc_3sigma_r_d']:.2f} deg"
        )
    for n in v["notes"]:
        lines.append(f"NOTE: {n}")
    cmp = v.get("robust_vs_deterministic")
    if cmp:
        lines.append(
            "robust vs deterministic optimum: "
            + ", ".join(f"{k.replace('_', ' ')}: {'yes' if ok else 'NO'}" for k, ok in cmp.items())
        )
    return "\n".join(lines)


def _interval(iv) -> str:
    """``[lo, hi] `` of a 95 % interval; empty for documents written before it was recorded."""
    return "" if not iv else f"[{iv[0]:.3f}, {iv[1]:.3f}] "


def _f(v):
    return f"{'-':>9}" if v is None else f"{v:9.3f}"


def pipeline(
    evaluate, start, cfg: dict, *, progress: bool = True, checkpoint_every: int = 25,
    saver=None, resume=None, echo=None, mc_evaluate=None,
) -> tuple[dict, dict]:  # fmt: skip
    """Deterministic SA, robust SA if it found a feasible design, then validation
    (paper Fig. 1) with ``evaluate``; returns (the results document, wall times [s]).

    ``cfg``: a full config (``config(...)``); ``start``: (4, 5) design [deg].
    ``saver(stage, det_doc)`` returns the ``checkpoint`` callable of ``search.run``
    for a stage; ``resume``: (checkpoint meta, snapshot) to continue; ``echo``: a
    callable given each stage's table as it comes (e.g. ``print``; None: silent).
    ``progress``: as ``search.run``'s.  ``mc_evaluate``: the evaluator of the Monte Carlo
    validation (default ``evaluate``; ``make_evaluator(engine="c")`` for C MuJoCo).
    The command writes the files; notebooks call this directly.
    """
    echo = echo or (lambda text: None)
    from mjx_gait.objective import deterministic_objective

    t0 = time.perf_counter()
    walls = {}
    meta0, snap0 = resume if resume else (None, None)
    det = meta0.get("deterministic") if meta0 else None

    def checkpoint(stage, det_doc=None):
        return None if saver is None else saver(stage, det_doc)

    common = dict(method=cfg["method"], progress=progress, checkpoint_every=checkpoint_every)
    if det is None:
        det = search.run(
            deterministic_objective(evaluate, cfg["mean"], cfg["gamma"]), start,
            iterations=cfg["iterations"], seed=cfg["seed"], config=cfg,
            label="deterministic " + cfg["method"].upper(),
            checkpoint=checkpoint("deterministic"), resume=snap0, **common,
        )  # fmt: skip
        snap0 = None
    walls["deterministic_s"] = round(time.perf_counter() - t0, 2)
    echo(search.format_history(det["history"]))
    rob = None
    if det["best"]["feasible"]:
        t1 = time.perf_counter()
        rob_obj = stage_objective(evaluate, cfg)
        rob = search.run(
            rob_obj, np.asarray(det["best"]["design"]),
            iterations=cfg["robust_iterations"], seed=cfg["seed"] + 1,
            config=robust_config(cfg), label="robust " + cfg["robust_method"].upper(),
            checkpoint=checkpoint("robust", det), resume=snap0,
            **dict(common, method=cfg["robust_method"]),
        )  # fmt: skip
        rob.update(estimator_record(cfg))
        walls["robust_s"] = round(time.perf_counter() - t1, 2)
        echo(format_robust_history(rob["history"]))
    else:
        echo("deterministic SA found no feasible design: robust stage skipped (paper Fig. 1)")
    doc = {
        "schema_version": res.SCHEMA_VERSION,
        "kind": "robust",
        "config": cfg,
        "seed": cfg["seed"],
        "versions": res.versions(),
        "start": {"design": res.design_list(start)},
        "deterministic": det,
        "robust": rob,
    }
    t2 = time.perf_counter()
    designs = validated_designs(doc)
    doc["validation"] = validate(designs, evaluate, cfg, mc_evaluate)
    walls["validation_s"] = round(time.perf_counter() - t2, 2)
    walls["wall_s"] = round(time.perf_counter() - t0, 2)
    return doc, walls


def validated_designs(doc: dict) -> dict:
    """The designs the validation compares: the deterministic best, and the robust best
    where the robust stage found a feasible one (name -> (4, 5) list [deg])."""
    designs = {"deterministic": doc["deterministic"]["best"]["design"]}
    rob = doc.get("robust")
    if rob is not None and rob["best"]["feasible"]:
        designs["robust"] = rob["best"]["design"]
    return designs


def final_best(doc: dict) -> dict:
    """The design a pipeline run delivers: the robust best if it is feasible, else
    the deterministic best (its ``best`` entry: design, outcome, feasible, ...)."""
    rob = doc.get("robust")
    if rob and rob["best"]["feasible"]:
        return rob["best"]
    return doc["deterministic"]["best"]


def config(quick: bool = False, *, complete: bool = True, **overrides) -> dict:
    """A full robust-run config: the CLI defaults (``--quick``'s budget if ``quick``)
    with ``overrides`` (iterations=, robust_iterations=, mc_samples=, start=, seed=,
    mean=, sigma=, weights=, method=, estimator=, floors=, target=, ...);
    ``complete=False`` leaves iteration counts that are None to ``complete_config``."""
    cfg = dict(search.DEFAULTS, **DEFAULTS)
    if quick:
        cfg.update(QUICK)
    unknown = set(overrides) - set(cfg) - {"quick"}
    if unknown:
        raise ValueError(f"unknown robust config entries: {', '.join(sorted(unknown))}")
    cfg.update(overrides, quick=bool(quick))
    if "mean" in overrides:
        cfg["friction"], cfg["restitution"] = (float(v) for v in cfg["mean"])
    else:
        cfg["mean"] = [cfg["friction"], cfg["restitution"]]
    return complete_config(cfg) if complete else cfg


def complete_config(cfg: dict) -> dict:
    """``cfg`` with the iteration counts that are None filled in (the deterministic stage's
    by its method, the robust stage's by ``ROBUST_ITERATIONS[estimator]``), checked
    (``ValueError`` with a one-line message)."""
    cfg = search.resolve_iterations(cfg)
    if cfg.get("robust_iterations") is None:
        check_estimator(dict(cfg, robust_iterations=1))
        cfg["robust_iterations"] = ROBUST_ITERATIONS[cfg["estimator"]]
    if cfg.get("robust_step_start") is None or cfg.get("robust_step_end") is None:
        check_estimator(cfg)
        a, b = ROBUST_STEPS[cfg["estimator"]]
        cfg["robust_step_start"] = (
            a if cfg.get("robust_step_start") is None else cfg["robust_step_start"]
        )
        cfg["robust_step_end"] = b if cfg.get("robust_step_end") is None else cfg["robust_step_end"]
    check_estimator(cfg)
    return cfg


def check_estimator(cfg: dict) -> None:
    """One-line errors for estimator settings that cannot run."""
    if cfg["estimator"] not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got "
                         f"{cfg['estimator']!r}")  # fmt: skip
    if not 0 < float(cfg["target"]) < 1:
        raise ValueError(f"target must be in (0, 1), got {cfg['target']}")
    if not 0.5 <= float(cfg["confidence"]) < 1:
        raise ValueError(f"confidence must be in [0.5, 1), got {cfg['confidence']}")
    if cfg["sigma_rule"] not in ("ut", "gh"):
        raise ValueError(f"sigma_rule must be 'ut' or 'gh', got {cfg['sigma_rule']!r}")
    if cfg["estimator"] == "sample":
        if int(cfg["floors"]) < 2 or int(cfg["screen"]) < 1:
            raise ValueError(f"need floors >= 2 and screen >= 1, got floors {cfg['floors']}, "
                             f"screen {cfg['screen']}")  # fmt: skip


def summary(doc: dict, walls: dict) -> str:
    d = doc["deterministic"]["best"]
    o = d["outcome"]
    lines = [
        "Summary",
        f"  deterministic optimum: Y_d {o['y_d']:.1f} mm, X_d {o['x_d']:.1f} mm, "
        f"R_d {o['r_d']:.2f} deg, Z_h {o['z_h']:.1f} mm, N_s {o['n_s']}, "
        f"{'feasible' if d['feasible'] else 'NOT feasible'} "
        f"(first feasible at iteration {doc['deterministic']['first_feasible_iteration']})",
    ]
    rob = doc.get("robust")
    if rob:
        b = rob["best"]
        r = b["outcome"]
        lines.append(
            f"  robust optimum: mu_Yd {r['y_d']:.1f} mm (sigma {_s(r['sigma_y_d'])}), "
            f"mu_Xd {r['x_d']:.1f} mm (3 sigma {_s(r['sigma_x_d'], 3)}), "
            f"mu_Rd {r['r_d']:.2f} deg (3 sigma {_s(r['sigma_r_d'], 3)}), "
            f"{'feasible' if b['feasible'] else 'NOT feasible'}"
        )
    lines.append("  wall time: " + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in walls.items()))
    return "\n".join(lines)


def _s(v, k=1):
    return "inf" if v is None else f"{k * v:.2f}"
