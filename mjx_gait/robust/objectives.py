"""The robust stage's objectives (docs/robust.md): the sampled chance-constrained F
(``SampledObjective``, the default, and sigma points), the paper's FOSM F
(``robust_objective``, Eqs. 28 and 36), ``stage_objective`` that picks one by
``cfg["estimator"]``, and what results.json records of it (``estimator_record``).
"""

from __future__ import annotations

import numpy as np

from mjx_gait import search
from mjx_gait.robust.defaults import (
    MIN_Y_D_WEIGHT,
    OPTIMIZER_STREAM,
    band_sigmas,
    error_model,
    floor_seed,
)


def robust_objective(evaluate, mean, sigma, weights="default", gamma: float = 1.0):
    """The robust F of designs (N, 4, 5) through FOSM (values and ``jax.jacfwd``
    Jacobians in one evaluator call; ``evaluate`` must give Jacobians: MJX) →
    ``search.Evaluation`` with μ and σ recorded."""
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


def chance_lower(k, n, confidence: float):
    """L, the chance constraint's lower bound of P(feasible) from k feasible floors of n:
    the one-sided exact (Clopper–Pearson) bound at ``confidence``, whose coverage is at
    least ``confidence`` for every true probability (``uncertainty.exact_lower``)."""
    from mjx_gait import uncertainty as unc

    return unc.exact_lower(k, n, confidence)


def screen_rejects(failures, n_floors: int, target: float, confidence: float) -> np.ndarray:
    """True where ``failures`` infeasible floors already seen (on the screen) make
    L ≥ ``target`` unreachable on all ``n_floors``, even if every other floor is feasible:
    ``chance_lower(n_floors − failures, n_floors) < target``.  Derived from (P, target,
    confidence), so it rejects exactly the proposals that cannot be robust-feasible."""
    k_max = int(n_floors) - np.asarray(failures, int)
    return np.asarray(chance_lower(k_max, int(n_floors), confidence) < float(target))


class SampledObjective:
    """The robust F of designs (N, 4, 5) by a sampled or sigma-point estimator
    (docs/robust.md "Estimators"): every design on the same floors in one evaluator call.
    The evaluator gives values only (MJX or C MuJoCo alike).

    F = −μ_Yd + γ Σ_j max(g_j, 0) + w_c · max(0, target − L), where the g_j are the
    paper's bands from the same samples (left out with ``bands="none"``: the chance
    constraint alone) (|μ_Xd| + 3σ_Xd ≤ 30 mm, |μ_Rd| + 3σ_Rd ≤ 5°,
    μ_Zh − 3σ_Zh ≥ 200 mm), L the one-sided exact lower confidence bound of P(feasible)
    at ``confidence`` (``chance_lower``; falls and infeasible floors count) and w_c =
    ``chance_weight`` [mm per unit of probability].  A design is robust-feasible when
    every g_j ≤ 0 and L ≥ target on all the floors of the set.  With a speed floor
    ``min_y_d`` > 0 [mm], F adds ``MIN_Y_D_WEIGHT`` · max(0, min_y_d − μ_Yd) and
    robust-feasible also needs μ_Yd ≥ min_y_d (docs/robust.md "A speed floor").
    With a ``chance_softness`` τ > 0 (docs/robust.md "A soft chance"), L in F is the same
    bound of a soft count k_τ = Σ_i sigmoid(m_i / τ) instead of the count of feasible
    samples, m_i the sample's normalised margin (``objective.margin``; a fall counts 0): F
    then sees a sample move towards or away from its limits before it crosses one.
    Robust-feasible and the recorded ``feasible_lower`` still use the count (τ → 0 gives it).

    ``estimator="sample"``: P = ``floors`` quasi-random samples of the run's error model
    (``ErrorModel.sample``; for ``paper``, the floors of ``qmc_floors``),
    renewed every ``renew_every`` iterations (``stage_of`` / ``renew``, called by
    ``search.run``, which then re-scores its current and best designs on the new set).
    A design is first run on the ``screen`` most extreme floors of the set (largest
    normalised distance from the mean); it runs on the rest unless the failures seen
    there already make L ≥ target unreachable (``screen_rejects``), in which case it is
    scored on the screen's floors only (its F carries the shortfall penalty) and is not
    robust-feasible.
    ``estimator="sigma"``: the fixed ``sigma_points`` (``sigma_rule`` "ut": 2n + 1, "gh": 3ⁿ);
    L is the weighted feasible fraction (the points are not a random sample).  ``"cd"``
    (docs/robust.md "A central-difference chance"): the 2n + 1 points mean ± σ_j e_j, and L
    the Gaussian chance of ``uncertainty.central_from`` (smooth already: the config
    refuses a ``chance_softness`` with it).
    """

    def __init__(self, evaluate, cfg: dict):
        from mjx_gait import objective as obj
        from mjx_gait import uncertainty as unc

        self.ev, self.unc, self.obj = evaluate, unc, obj
        self.estimator = cfg["estimator"]
        self.model = error_model(cfg)  # the samples' distribution (docs/real-robot.md)
        self.model.check_evaluator(evaluate)
        self.mean, self.sigma = self.model.mean, self.model.std
        # the bands' margin k [standard deviations]: the paper's 3 unless the config says
        self.gamma, self.k = float(cfg["gamma"]), band_sigmas(cfg)
        self.target, self.weight = float(cfg["target"]), float(cfg["chance_weight"])
        self.min_y_d = float(cfg.get("min_y_d", 0.0))  # [mm]; a config from before it: none
        self.softness = float(cfg.get("chance_softness", 0.0))  # τ; 0: the count itself
        self.confidence = float(cfg["confidence"])
        self.bands = cfg.get("bands", "3sigma") == "3sigma"
        self.seed, self.every = int(cfg["seed"]), int(cfg["renew_every"])
        self.n_floors = int(cfg["floors"])
        self.screen = min(int(cfg["screen"]), self.n_floors)  # 0 < screen: checked in config
        self.n = evaluate.n_output_steps
        self.stage, self.weights = None, None
        self.rule = cfg.get("sigma_rule", "ut") if self.estimator == "sigma" else None
        if self.estimator == "sigma":
            self.points, self.weights = unc.sigma_points(self.mean, self.sigma, cfg["sigma_rule"])
            self.n_floors = len(self.points)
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
        # quasi-random in every dimension of the error model (for "paper", the points of
        # uncertainty.qmc_floors)
        pts = self.model.sample(self.n_floors, seed)
        # the most extreme samples first (largest Mahalanobis distance from the mean): they
        # screen a proposal, since a gait that fails anywhere mostly fails at the tails (the
        # V of the heading); a proposal that is not rejected runs on all P, so its estimate
        # is unbiased
        self.points = pts[np.argsort(-self.model.distance(pts), kind="stable")]
        self.stage = stage

    # -- F
    def estimate(self, designs):
        """The ``Estimate`` of designs (N, 4, 5) on the current floors (screened), with
        ``feasible_lower`` = L; a list of estimates of one or more designs each."""
        import jax

        unc = self.unc
        d = np.asarray(designs, float)
        if self.estimator == "sigma":
            out = jax.tree_util.tree_map(np.asarray, self.ev(d, self.points[None]))
            if self.rule == "cd":
                return [unc.central_from(out, self.points, self.n)]
            return [unc.estimate_from(out, self.points, self.weights, self.n,
                                      method="sigma")]  # fmt: skip
        first = jax.tree_util.tree_map(np.asarray, self.ev(d, self.points[None, : self.screen]))
        if self.screen == self.n_floors:
            return [self._sample(first, self.points)]
        fails = (~np.asarray(self.obj.feasible(first, self.n), bool)).sum(axis=1)
        go_on = ~screen_rejects(fails, self.n_floors, self.target, self.confidence)
        rows = np.flatnonzero(go_on)
        ests = []
        if len(rows):
            pad = np.concatenate([rows, np.repeat(rows[:1], len(d) - len(rows))])
            rest = jax.tree_util.tree_map(
                np.asarray, self.ev(d[pad], self.points[None, self.screen :])
            )
        for i in range(len(d)):
            o, pts = _row_of(first, i), self.points[: self.screen]
            if go_on[i]:
                j = int(np.flatnonzero(rows == i)[0])
                o = jax.tree_util.tree_map(_join, o, _row_of(rest, j))
                pts = self.points
            ests.append(self._sample(o, pts))
        return ests

    def _sample(self, out, pts):
        e = self.unc.estimate_from(out, pts, None, self.n, confidence=self.confidence)
        k = np.rint(np.asarray(e.feasible_fraction) * e.n)
        return e._replace(feasible_lower=np.asarray(chance_lower(k, e.n, self.confidence), float))

    def soft_lower(self, e):
        """The soft L of F from an ``Estimate`` (docs/robust.md "A soft chance"): the exact
        bound of k_τ = Σ_i sigmoid(m_i / τ) of its n samples, or for sigma points the
        quadrature-weighted mean of the sigmoids; ``e.feasible_lower`` itself at τ = 0."""
        if not self.softness:
            return e.feasible_lower
        from scipy.special import expit

        from mjx_gait.outcome import Outcome

        out = Outcome(*e.values, n_s=e.n_s)
        with np.errstate(invalid="ignore"):  # a fall: m = −inf, sigmoid 0
            s = expit(np.asarray(self.obj.margin(out, self.n), float) / self.softness)
        if self.estimator == "sigma":
            return s @ e.weights
        return np.asarray(chance_lower(s.sum(axis=1), e.n, self.confidence), float)

    def __call__(self, designs):
        return self.score(self.estimate(designs))

    def score(self, ests):
        """F of the ``Estimate``s of ``estimate`` (or of any estimates on this objective's
        P samples: the final selection's, ``robust.reselect``) → ``search.Evaluation``."""
        from mjx_gait import objective as obj

        rows = []
        for e in ests:
            m, s = e.mean, e.std
            c = obj.robust_constraints(m, s, np.full(len(m.y_d), self.n), self.n, self.k)
            gs = (c.g1, c.g2, c.g3) if self.bands else ()  # bands "none": the chance alone
            band = sum((np.maximum(np.asarray(g), 0) for g in gs), np.zeros(len(m.y_d)))
            short = np.maximum(self.target - self.soft_lower(e), 0)
            slow = np.maximum(self.min_y_d - np.asarray(m.y_d), 0) if self.min_y_d > 0 else 0
            f = -m.y_d + self.gamma * band + self.weight * short + MIN_Y_D_WEIGHT * slow
            finite = np.isfinite(f) & np.all([np.isfinite(v) for v in (*m, *s)], axis=0)
            value = np.where(finite, f, np.inf)
            ok = finite & np.all([np.asarray(g) <= 0 for g in gs] or [True], axis=0)
            # robust-feasible only on the whole set: a proposal rejected on the screen never is
            ok &= (e.feasible_lower >= self.target) & (e.n == self.n_floors)
            if self.min_y_d > 0:
                ok &= np.asarray(m.y_d) >= self.min_y_d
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
    "sample" and "sigma" (values only: either engine), ``robust_objective`` (FOSM, Eq. 36,
    with ``cfg["weights"]``; ``evaluate`` must give Jacobians) for "fosm"."""
    if cfg["estimator"] == "fosm":
        model = error_model(cfg)
        model.check_evaluator(evaluate)
        return robust_objective(evaluate, model.mean, model.std, cfg["weights"], cfg["gamma"])
    return SampledObjective(evaluate, cfg)


def estimator_record(cfg: dict) -> dict:
    """What results.json records of the robust stage's estimator: its name, P, the seed of
    every floor set it used (one per ``renew_every`` iterations), and its constraints (the
    bands and their k [standard deviations])."""
    est = cfg["estimator"]
    rec = {"estimator": est}
    if est == "sample":
        n = cfg["robust_iterations"]
        stages = 1 if cfg["renew_every"] <= 0 else max(1, -(-n // cfg["renew_every"]))
        rec.update(floors=cfg["floors"], screen=cfg["screen"], renew_every=cfg["renew_every"],
                   floor_seeds=[floor_seed(OPTIMIZER_STREAM, cfg["seed"], i)
                                for i in range(stages)],
                   target=cfg["target"], confidence=cfg["confidence"], bound="exact",
                   chance_weight=cfg["chance_weight"],
                   bands=cfg.get("bands", "3sigma"),
                   band_sigmas=band_sigmas(cfg))  # fmt: skip
    elif est == "sigma":
        d = error_model(cfg).D
        rec.update(floors=3**d if cfg["sigma_rule"] == "gh" else 2 * d + 1,
                   sigma_rule=cfg["sigma_rule"],
                   target=cfg["target"], chance_weight=cfg["chance_weight"],
                   bands=cfg.get("bands", "3sigma"),
                   band_sigmas=band_sigmas(cfg))  # fmt: skip
    else:
        rec["weights"] = cfg["weights"]
    if float(cfg.get("min_y_d", 0.0)) > 0:  # the speed floor [mm], only where one was set
        rec.update(min_y_d=float(cfg["min_y_d"]), min_y_d_weight=MIN_Y_D_WEIGHT)
    if float(cfg.get("chance_softness", 0.0)) > 0:  # a soft chance in F, only where set
        rec["chance_softness"] = float(cfg["chance_softness"])
    return rec


def _row_of(tree, i: int):
    """Row ``i`` of every (B, ...) leaf, kept as a batch of one."""
    import jax

    return jax.tree_util.tree_map(lambda x: x[i : i + 1], tree)


def _join(a, b):
    return np.concatenate([a, b], axis=1)
