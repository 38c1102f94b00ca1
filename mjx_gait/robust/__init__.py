"""The package's main job as a function: the deterministic search, then the robust search
on sampled floors with a chance constraint, then a Monte Carlo validation on fresh floors
(paper Fig. 1; docs/annealing.md, docs/robust.md).

``pipeline(evaluate, start, config(...))`` runs the three stages and returns the results
document; the command ``python -m mjx_gait.robust`` (``mjx_gait.cli.robust``) calls it and
writes the files.  The stages, with the defaults:

1. The deterministic search from ``paper-initial`` on F = −Y_d + γP at the nominal floor
   (μ_1, μ_2) = (0.1, 0.1): ``restarts`` (16 SA chains in one batch for 103 iterations;
   ``method="sa"`` for the paper's 500 single-proposal iterations; docs/annealing.md); if it
   ends with no walker, up to ``extra_rounds`` (2) more rounds (``search.run_until_feasible``).
2. If it found a feasible design: the robust SA from its best (200 iterations, T 10 → 0.1,
   moves 0.1 → 0.005 of the bound widths), with the ``sample`` estimator: each proposal on
   P = 32 quasi-random floors u ~ N((0.1, 0.1), diag(0.01², 0.01²)), the 8 most extreme
   first, renewed every 25 iterations; F = −μ_Yd + γ Σ max(g_j, 0) + w_c max(0, 0.95 − L)
   with the paper's 3σ bands g_j from the same samples and L the exact (Clopper–Pearson)
   80 % lower bound of P(feasible) (robust-feasible: every g_j ≤ 0 and L ≥ 0.95, i.e. all
   32 floors feasible).  ``estimator="sigma"``: sigma points (400 iterations);
   ``estimator="fosm"``: the paper's Eq. 28 with FOSM σ (Eq. 36, ``jax.jacfwd``; 1200).
   The portfolio (``portfolio``, on for sample and sigma): the same stage twice more from the
   deterministic incumbents without the bands, at the chance weight 100 (``FAST_MEMBER``) and
   1000 (``FIRM_MEMBER``), and ``choose_member`` keeps the fastest robust-feasible best whose
   exact 80 % lower bound on 512 samples of ``SELECTION_STREAM`` is ≥ 0.95 (docs/robust.md
   "The portfolio").  Where it ends with no robust-feasible design, ``deliver`` runs its best
   by F and the deterministic best on 256 samples of ``DELIVERY_STREAM`` and the run
   delivers the one feasible on more of them (docs/robust.md "The delivered design").
3. The validation of both final designs on 1024 fresh floors of ``VALIDATION_STREAM``
   (common to both designs): FOSM and Monte Carlo μ/σ of every output side by side and the
   share of floors that meet every constraint, with its exact 95 % interval.

The deterministic stage, a sample or sigma robust stage and the Monte Carlo run on the value
evaluator (MJX, or C MuJoCo with ``--engine c``); FOSM always runs in MJX.

The modules: ``defaults`` (DEFAULTS, QUICK, ``config``, the seed streams), ``objectives``
(the robust stage's F), ``validation`` (``validate``), ``report`` (tables and printed
reports), ``stages`` (``pipeline``).  Every public name is re-exported here.
"""

from mjx_gait.results import validated_designs
from mjx_gait.robust.defaults import (
    BANDS,
    DEFAULTS,
    DELIVERY_STREAM,
    ESTIMATORS,
    FAST_MEMBER,
    FIRM_MEMBER,
    MIN_Y_D_WEIGHT,
    OPTIMIZER_STREAM,
    PORTFOLIO,
    QUICK,
    RESELECT_STREAM,
    ROBOT_DEFAULTS,
    ROBUST_ITERATIONS,
    ROBUST_STARTS,
    ROBUST_STEPS,
    SELECTION_STREAM,
    SIGMA_RULES,
    TUNING_STREAM,
    VALIDATION_STREAM,
    apply_robot_defaults,
    attach_error_model,
    check_estimator,
    complete_config,
    config,
    error_model,
    floor_given,
    floor_seed,
    robot_defaults,
    robust_config,
)
from mjx_gait.robust.objectives import (
    SampledObjective,
    chance_lower,
    estimator_record,
    robust_objective,
    screen_rejects,
    stage_objective,
)
from mjx_gait.robust.report import (
    format_robust_history,
    format_validation,
    stage_engines,
    summary,
    tables,
    target_verdict,
    trim_hint,
)
from mjx_gait.robust.stages import (
    N_INCUMBENTS,
    choose_member,
    deliver,
    describe_delivery,
    describe_reselection,
    history_designs,
    pipeline,
    portfolio_members,
    reselect,
    robust_start,
)
from mjx_gait.robust.validation import validate

__all__ = [
    "BANDS",
    "DEFAULTS",
    "DELIVERY_STREAM",
    "ESTIMATORS",
    "SIGMA_RULES",
    "FAST_MEMBER",
    "FIRM_MEMBER",
    "MIN_Y_D_WEIGHT",
    "OPTIMIZER_STREAM",
    "PORTFOLIO",
    "QUICK",
    "N_INCUMBENTS",
    "RESELECT_STREAM",
    "ROBOT_DEFAULTS",
    "ROBUST_ITERATIONS",
    "ROBUST_STARTS",
    "ROBUST_STEPS",
    "SELECTION_STREAM",
    "TUNING_STREAM",
    "VALIDATION_STREAM",
    "SampledObjective",
    "apply_robot_defaults",
    "attach_error_model",
    "chance_lower",
    "check_estimator",
    "choose_member",
    "complete_config",
    "config",
    "deliver",
    "describe_delivery",
    "describe_reselection",
    "error_model",
    "estimator_record",
    "floor_given",
    "floor_seed",
    "format_robust_history",
    "format_validation",
    "history_designs",
    "pipeline",
    "portfolio_members",
    "reselect",
    "robot_defaults",
    "robust_config",
    "robust_objective",
    "robust_start",
    "screen_rejects",
    "stage_engines",
    "stage_objective",
    "summary",
    "tables",
    "target_verdict",
    "trim_hint",
    "validate",
    "validated_designs",
]
