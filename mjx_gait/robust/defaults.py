"""The robust run's configuration: ``DEFAULTS``, ``--quick``'s ``QUICK``, the per-estimator
iteration counts and move sizes, the floor seed streams, and ``config`` /
``complete_config`` / ``check_estimator`` (docs/robust.md).  JAX-free.
"""

from __future__ import annotations

import numpy as np

from mjx_gait import search
from mjx_gait.objective import K_SIGMA
from mjx_gait.settings import RUN_DEFAULTS

SIGMA_RULES = ("ut", "gh", "cd")  #: sigma_points' rules (docs/robust.md "Estimators")
ESTIMATORS = ("sample", "sigma", "fosm")  #: the robust stage's estimators (docs/robust.md)
BANDS = ("3sigma", "none")  #: the robust stage's 3σ bands: the paper's, or none
#: where the robust stage starts (``robust.robust_start``): the deterministic best (the
#: paper's Fig. 1), or the deterministic incumbent of least robust F
ROBUST_STARTS = ("best", "incumbents")
#: the portfolio's second robust stage (``robust.portfolio_members``): from the incumbents,
#: the chance constraint alone (docs/robust.md "The portfolio")
FAST_MEMBER = {"robust_start": "incumbents", "bands": "none"}
#: the portfolio's third: FAST_MEMBER with ten times the default chance weight [mm per unit
#: of probability], so that a proposal one floor short of the 32 (L 0.909 against the target 0.95:
#: 41 mm of penalty, not 4) no longer outscores the slower designs that hold on every floor
FIRM_MEMBER = {"robust_start": "incumbents", "bands": "none", "chance_weight": 1000.0}
#: the members that follow the first, in order (``robust.portfolio_members``)
PORTFOLIO = (FAST_MEMBER, FIRM_MEMBER)

DEFAULTS = {
    # deterministic stage: search.DEFAULTS' method (restarts, K = 16) for
    # search.default_iterations(method) iterations (103; 500 for --method sa, the paper's)
    "iterations": None,
    "robust_method": "sa",  # the robust stage: the paper's one-proposal SA (docs/robust.md)
    # its start: "best" (the deterministic best, the paper's Fig. 1) or "incumbents" (of the
    # deterministic stage's last 8 incumbents, the one of least robust F on the first floor
    # set; measured in docs/robust.md "Where the robust stage starts": not the default)
    "robust_start": "best",
    # the portfolio (docs/robust.md "The portfolio"): the robust stage set by robust_start and
    # bands, then FAST_MEMBER's and FIRM_MEMBER's, each from the same deterministic stage; the
    # run keeps the fastest of their robust-feasible bests whose fraction on selection_samples
    # samples of SELECTION_STREAM has an exact lower bound (at `confidence`) >= target.  None:
    # on for the sample and sigma estimators, off for fosm (the members after the first have
    # no bands, and FOSM needs them)
    "portfolio": None,
    "selection_samples": 512,
    # the final selection (docs/robust.md "A final selection"): the robust stage's last
    # `reselect` candidates (its best by F at the end of each floor set, and at the end) run on
    # reselect_samples quasi-random samples of RESELECT_STREAM, and the stage keeps the one of
    # least F there (counted chance: no softness), robust-feasible first.  0: off (the in-loop
    # best, as before); the sample estimator only
    "reselect": 0,
    "reselect_samples": 256,
    # the delivery check (docs/robust.md "The delivered design"): where the robust stage ends
    # with no robust-feasible design, its best by F and the deterministic best run on
    # delivery_samples samples of DELIVERY_STREAM, and the run delivers the one feasible on
    # more of them, then the faster (a tie: the deterministic one).  0: no check, the
    # deterministic one
    "delivery_samples": 256,
    # the robust stage's estimator (docs/robust.md "Estimators"): "sample" (P floors per
    # proposal, chance constraint), "sigma" (sigma points) or "fosm" (the paper's Eq. 36)
    "estimator": "sample",
    "robust_iterations": None,  # None: ROBUST_ITERATIONS[estimator]
    "floors": 32,  # P, floors per proposal of the sample estimator
    "screen": 8,  # ... of which a proposal runs the min(screen, floors) most extreme first,
    # the rest unless the failures seen there already make L >= target unreachable
    "renew_every": 25,  # [iterations] a fresh floor set every this many (0: never)
    "target": 0.95,  # chance constraint: lower bound L of P(feasible) >= target
    "confidence": 0.8,  # one-sided confidence of L, the exact (Clopper-Pearson) bound: with
    # P = 32 only 32/32 reaches 0.95 (L = 0.2^(1/32) = 0.951; 31/32 gives 0.909)
    "chance_weight": 100.0,  # [mm per unit of probability] penalty of a shortfall
    # a speed floor [mm]: robust-feasible also needs μ_Yd >= min_y_d, and F adds
    # MIN_Y_D_WEIGHT per mm short (0: none, the paper's objective); the search then buys
    # reliability at or above this speed instead of trading the speed away
    "min_y_d": 0.0,
    # a soft chance (docs/robust.md "A soft chance"): F's L counts each sample by
    # sigmoid(margin / chance_softness) instead of 0 or 1, the margin in units of each
    # constraint's limit; 0: the count (the default); robust-feasible always uses the count
    "chance_softness": 0.0,
    # the paper's 3σ bands (|μ_Xd| + 3σ_Xd ≤ 30 mm, |μ_Rd| + 3σ_Rd ≤ 5°, μ_Zh − 3σ_Zh ≥ 200 mm)
    # beside the chance constraint ("3sigma"), or the chance constraint alone ("none"; the
    # sampled estimators only: FOSM's constraints are the bands)
    "bands": "3sigma",
    "band_sigmas": K_SIGMA,  # k of the sampled estimators' bands (|μ| + kσ): the paper's 3
    "sigma_rule": "ut",  # sigma points: "ut" (2n + 1), "gh" (3^n) or "cd" (2n + 1 at ±1σ)
    "mc_samples": 1024,  # validation floors, from a stream no choice ever saw
    "mc_seed": 2024,  # seed of the validation floors (common to both designs)
    # the error model (mjx_gait.errormodel, docs/real-robot.md): a preset ("paper": the
    # floor only; "hobby": the floor plus servo, torso and latency errors) or a file; its
    # floor is --friction/--restitution/--sigma when given, else the model's own
    "uncertainty": "paper",
    "held_out_scale": 1.5,  # the validation's held-out model: every σ × this (0: none)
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
#: ``--quick``: every stage on a tiny budget.  Its chance constraint is reachable: 8 of 8
#: feasible floors give L = 0.2^(1/8) = 0.818 >= 0.8 at 80 % confidence (7 of 8: 0.67).
QUICK = {
    "iterations": 10,
    "robust_iterations": 10,
    "mc_samples": 16,
    "start": "mjx-sa0",
    "floors": 8,
    "screen": 4,
    "renew_every": 5,
    "target": 0.8,
    "confidence": 0.8,
    "selection_samples": 16,
    "delivery_samples": 16,
    "reselect_samples": 16,  # where a final selection runs (--reselect, ROBOT_DEFAULTS)
}
#: the robust stage's settings where the error model has the robot's own errors (any factor
#: beyond the floor's friction and restitution) and the estimator is "sample": those of the
#: study under ``hobby`` (docs/real-robot.md "The robust stage under hobby"), the most
#: reliable gaits at >= 100 mm it found in the 30-minute budget; they reproduce its
#: ``main-s0-440`` and ``main-s1-440`` runs.  An option given on the command line (or a
#: ``config`` override) wins; ``--quick``'s budget wins; a floor-only model ("paper") and the
#: sigma and fosm estimators keep DEFAULTS, the paper's settings.
ROBOT_DEFAULTS = {
    "bands": "none",  # the chance constraint alone: the 3σ bands cost speed for no reliability
    "target": 0.9,
    "chance_weight": 1000.0,  # [mm per unit of probability]
    "portfolio": False,  # one robust stage with the whole budget
    "min_y_d": 100.0,  # [mm] the speed floor: the search buys reliability at walking speed
    "screen": 32,  # every proposal on all P samples (the soft chance needs them all)
    "chance_softness": 0.1,
    "reselect": 8,  # the final selection among the last 8 floor sets' bests
    "robust_iterations": 440,  # [iterations] 31-32 min in C MuJoCo on the 2-core CPU
    # values only (the sample estimator needs no derivatives): C MuJoCo is 2-3x faster than
    # MJX on a CPU for these 32-rollout calls; on a GPU, --engine jax
    "engine": "c",
}


def robot_defaults(cfg: dict) -> dict:
    """``ROBOT_DEFAULTS`` where ``cfg``'s error model (its recorded ``error_model``, else
    ``uncertainty``) has the robot's own errors and its estimator is "sample"; else {}.
    A model that cannot be loaded gives {} (``attach_error_model`` then says why)."""
    from mjx_gait import errormodel as em

    if cfg.get("estimator", DEFAULTS["estimator"]) != "sample":
        return {}
    try:
        model = em.load(cfg.get("error_model") or cfg.get("uncertainty") or "paper")
    except ValueError:
        return {}
    return {} if model.floor_only else dict(ROBOT_DEFAULTS)


def apply_robot_defaults(cfg: dict, given) -> dict:
    """``cfg`` (changed in place) with ``robot_defaults(cfg)`` for every entry not in
    ``given`` (the options set explicitly, ``--quick``'s budget among them)."""
    for k, v in robot_defaults(cfg).items():
        if k not in given:
            cfg[k] = v
    return cfg


#: the speed floor's penalty [objective units per mm of μ_Yd below ``min_y_d``]: one mm short
#: costs as much as 0.1 of probability at the chance weight 1000, so the search stays above it
MIN_Y_D_WEIGHT = 100.0
#: robust iterations by estimator when none are given (the pipeline's 30-minute budget on
#: the 2-core CPU for sample; the paper's 1200 for fosm; docs/robust.md)
ROBUST_ITERATIONS = {"sample": 200, "sigma": 400, "fosm": 1200}
#: the robust stage's move size (start, end) [fraction of each bound's width] by estimator:
#: the sampled estimators end finer, since their feasible set (every floor feasible) is narrow;
#: they start as large as FOSM's, which finds a first such design quickly (docs/robust.md)
ROBUST_STEPS = {"sample": (0.1, 0.005), "sigma": (0.1, 0.005), "fosm": (0.1, 0.01)}

#: seed streams (numpy SeedSequence entropy) of the floors, never overlapping: the
#: optimizer's floor sets, the pipeline's validation (seen by no choice of settings or
#: designs) and the studies' and tuning's (benchmarks/estimators.py validates on it)
OPTIMIZER_STREAM, VALIDATION_STREAM, TUNING_STREAM = 16001, 16002, 16003
#: the portfolio's selection samples: a stream of their own, so that neither the optimizer's
#: floor sets nor the validation's samples choose between the portfolio's designs
SELECTION_STREAM = 16004
#: the final selection's samples (``robust.reselect``): a stream of their own, so that the
#: candidates are not compared on the floors that chose them, nor on the validation's
RESELECT_STREAM = 16005
#: the delivery check's samples (``robust.deliver``): a stream of their own, so that the two
#: designs are compared neither on the floors that chose them nor on the validation's
DELIVERY_STREAM = 16006


def floor_seed(stream: int, seed: int, index: int = 0) -> int:
    """A 32-bit seed for floor set ``index`` of run ``seed`` in ``stream``."""
    ss = np.random.SeedSequence([int(stream), int(seed), int(index)])
    return int(ss.generate_state(1)[0])


def config(quick: bool = False, *, complete: bool = True, **overrides) -> dict:
    """A full robust-run config: the CLI defaults (``--quick``'s budget if ``quick``)
    with ``overrides`` (iterations=, robust_iterations=, mc_samples=, start=, seed=,
    mean=, sigma=, weights=, method=, estimator=, floors=, target=, ...);
    ``complete=False`` leaves iteration counts that are None to ``complete_config``.  Under an
    error model with the robot's own errors and the sample estimator, ``ROBOT_DEFAULTS``
    replace every default that ``overrides`` and ``quick``'s budget leave unset (docs/cli.md
    "Robot errors")."""
    # the search algorithm's settings, the command settings, then the robust run's own
    cfg = {**search.ALGORITHM_DEFAULTS, **RUN_DEFAULTS, **DEFAULTS}
    if quick:
        cfg.update(QUICK)
    unknown = set(overrides) - set(cfg) - {"quick"}
    if unknown:
        raise ValueError(f"unknown robust config entries: {', '.join(sorted(unknown))}")
    cfg.update(overrides, quick=bool(quick))
    apply_robot_defaults(cfg, {*overrides, *(QUICK if quick else ())})
    if "mean" in overrides:
        cfg["friction"], cfg["restitution"] = (float(v) for v in cfg["mean"])
    else:
        cfg["mean"] = [cfg["friction"], cfg["restitution"]]
    if not complete:
        return cfg
    attach_error_model(cfg, floor_given=floor_given(cfg, overrides))
    return complete_config(cfg)


FLOOR_OPTIONS = ("mean", "sigma", "friction", "restitution")  #: set the error model's floor


def floor_given(cfg: dict, given) -> bool:
    """Whether the config's floor (``mean``/``sigma``) replaces the error model's: when one of
    ``FLOOR_OPTIONS`` is in ``given``, and always for ``paper`` (the floor is all it has)."""
    return bool(set(FLOOR_OPTIONS) & set(given)) or cfg.get("uncertainty", "paper") == "paper"


def attach_error_model(cfg: dict, *, floor_given: bool) -> dict:
    """``cfg`` (changed in place) with ``error_model``, the run's error model as data
    (``ErrorModel.to_dict``; results.json records it, a resumed run reads it back), loaded
    from ``cfg["uncertainty"]`` unless already there.  Its floor: the config's
    ``mean``/``sigma`` when ``floor_given`` (the command's --friction/--restitution/--sigma),
    else the model's own, which then sets ``mean``/``sigma``.  One-line ``ValueError`` for a
    bad model."""
    from mjx_gait import errormodel as em

    if cfg.get("error_model"):
        return cfg
    model = em.load(cfg.get("uncertainty") or "paper")
    if floor_given:
        model = model.with_floor(cfg["mean"], cfg["sigma"])
    else:
        mean, sigma = model.floor()
        cfg["mean"], cfg["sigma"] = [float(v) for v in mean], [float(v) for v in sigma]
        cfg["friction"], cfg["restitution"] = cfg["mean"]
    cfg["error_model"] = model.to_dict()
    return cfg


def error_model(cfg: dict):
    """The run's ``ErrorModel`` (``cfg["error_model"]``; a config written before error models
    were recorded: the paper's floor N(mean, σ²))."""
    from mjx_gait import errormodel as em

    doc = cfg.get("error_model")
    if not doc:
        return em.load("paper").with_floor(cfg["mean"], cfg["sigma"])
    return em.load(doc)


def band_sigmas(cfg: dict) -> float:
    """k [standard deviations] of the sampled estimators' bands |μ| + kσ: the config's, or
    the paper's 3 (``objective.K_SIGMA``) for a config from before the key existed."""
    return float(cfg.get("band_sigmas", K_SIGMA))


def complete_config(cfg: dict) -> dict:
    """``cfg`` with the iteration counts that are None filled in (the deterministic stage's
    by its method, the robust stage's by ``ROBUST_ITERATIONS[estimator]``), and the move
    sizes that are None by estimator (``ROBUST_STEPS``), checked
    (``ValueError`` with a one-line message)."""
    search.check_seed(cfg.get("seed", 0))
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
    if cfg.get("portfolio") is None:
        cfg["portfolio"] = cfg["estimator"] != "fosm"
    check_estimator(cfg)
    return cfg


def check_estimator(cfg: dict) -> None:
    """One-line errors for estimator settings that cannot run."""
    if cfg["estimator"] not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got "
                         f"{cfg['estimator']!r}")  # fmt: skip
    if not 0 < float(cfg["target"]) < 1:
        raise ValueError(f"target must be in (0, 1), got {cfg['target']}")
    if not float(cfg.get("held_out_scale", 0)) >= 0:
        raise ValueError(f"held_out_scale must be >= 0, got {cfg['held_out_scale']}")
    if not 0.5 <= float(cfg["confidence"]) < 1:
        raise ValueError(f"confidence must be in [0.5, 1), got {cfg['confidence']}")
    if cfg.get("robust_start", "best") not in ROBUST_STARTS:
        raise ValueError(f"robust_start must be one of {', '.join(ROBUST_STARTS)}, got "
                         f"{cfg['robust_start']!r}")  # fmt: skip
    if cfg.get("bands", "3sigma") not in BANDS:
        raise ValueError(f"bands must be one of {', '.join(BANDS)}, got {cfg['bands']!r}")
    if cfg.get("bands", "3sigma") == "none" and cfg["estimator"] == "fosm":
        raise ValueError("bands 'none' leaves FOSM no constraint (its constraints are the 3σ "
                         "bands): use --estimator sample or sigma")  # fmt: skip
    if cfg.get("portfolio") and cfg["estimator"] == "fosm":
        raise ValueError("the portfolio's later stages have no bands, which FOSM needs: use "
                         "--no-portfolio with --estimator fosm")  # fmt: skip
    if cfg.get("portfolio") and not int(cfg.get("selection_samples", 0)) >= 1:
        raise ValueError(f"selection_samples must be >= 1, got {cfg['selection_samples']}")
    delivery = float(cfg.get("delivery_samples", 0))
    if not (delivery >= 0 and delivery == int(delivery)):
        raise ValueError(f"delivery_samples must be a whole number >= 0, got "
                         f"{cfg['delivery_samples']}")  # fmt: skip
    reselect = float(cfg.get("reselect", 0))
    if not (reselect >= 0 and reselect == int(reselect)):
        raise ValueError(f"reselect must be a whole number >= 0, got {cfg['reselect']}")
    if reselect > 0:
        if cfg["estimator"] != "sample":
            raise ValueError("reselect applies to the sample estimator (its floor sets give "
                             "the candidates)")  # fmt: skip
        n, c, t = int(cfg["reselect_samples"]), float(cfg["confidence"]), float(cfg["target"])
        if n < 2 or (1.0 - c) ** (1.0 / n) < t:
            raise ValueError(f"reselect_samples {cfg['reselect_samples']} cannot show the target "
                             f"{t:g} at confidence {c:g}: use more")  # fmt: skip
    if not band_sigmas(cfg) > 0:
        raise ValueError(f"band_sigmas must be > 0, got {cfg['band_sigmas']}")
    if band_sigmas(cfg) != K_SIGMA and cfg["estimator"] == "fosm":
        raise ValueError("band_sigmas applies to the sample and sigma estimators; FOSM's "
                         "objective keeps the paper's 3σ bands")  # fmt: skip
    if not float(cfg["chance_weight"]) >= 0:
        raise ValueError(f"chance_weight must be >= 0, got {cfg['chance_weight']}")
    if not float(cfg.get("min_y_d", 0.0)) >= 0:
        raise ValueError(f"min_y_d must be >= 0 mm, got {cfg['min_y_d']}")
    if float(cfg.get("min_y_d", 0.0)) > 0 and cfg["estimator"] == "fosm":
        raise ValueError("min_y_d applies to the sample and sigma estimators; FOSM's "
                         "objective is the paper's Eq. 36")  # fmt: skip
    if not float(cfg.get("chance_softness", 0.0)) >= 0:
        raise ValueError(f"chance_softness must be >= 0, got {cfg['chance_softness']}")
    if float(cfg.get("chance_softness", 0.0)) > 0 and cfg["estimator"] == "fosm":
        raise ValueError("chance_softness applies to the sample and sigma estimators; FOSM "
                         "has no chance constraint")  # fmt: skip
    step = cfg.get("robust_step_start")
    if step is not None and not 0 < float(step) <= 1:
        raise ValueError(f"robust_step_start must be in (0, 1] (a fraction of each bound's "
                         f"width), got {step}")  # fmt: skip
    if not float(cfg.get("robust_t_start", 1.0)) > 0:
        raise ValueError(f"robust_t_start must be > 0, got {cfg['robust_t_start']}")
    if cfg["sigma_rule"] not in SIGMA_RULES:
        raise ValueError(f"sigma_rule must be one of {', '.join(SIGMA_RULES)}, got "
                         f"{cfg['sigma_rule']!r}")  # fmt: skip
    if (
        float(cfg.get("chance_softness", 0.0)) > 0
        and cfg["estimator"] == "sigma"
        and cfg["sigma_rule"] == "cd"
    ):
        raise ValueError("chance_softness does not apply to sigma_rule 'cd': its Gaussian "
                         "chance is smooth already")  # fmt: skip
    if cfg["estimator"] == "sample":
        p, c, t = int(cfg["floors"]), float(cfg["confidence"]), float(cfg["target"])
        if p < 2 or int(cfg["screen"]) < 1:
            raise ValueError(f"need floors >= 2 and screen >= 1, got floors {cfg['floors']}, "
                             f"screen {cfg['screen']}")  # fmt: skip
        best = (1.0 - c) ** (1.0 / p)  # the exact bound at p of p feasible floors
        if best < t:
            raise ValueError(
                f"target {t:g} is unreachable with {p} floors at confidence {c:g}: even "
                f"{p}/{p} feasible floors give a lower bound of {best:.3f}; lower --target "
                "or the confidence, or use more --floors"
            )


def robust_config(cfg: dict) -> dict:
    """The SA schedule of the robust stage (``robust_*`` entries of ``cfg``)."""
    keys = ("t_start", "t_end", "step_start", "step_end", "explore_fraction")
    return dict(cfg, **{k: cfg[f"robust_{k}"] for k in keys})
