"""``python -m mjx_gait.robust``: the package's main job — the deterministic search, the
robust search on sampled floors with a chance constraint, and the Monte Carlo validation
(paper Fig. 1; ``mjx_gait.robust.pipeline``).

    python -m mjx_gait.robust [--quick] [--method restarts|sa|pt|chains|cmaes]
                              [--replicas 16] [--seed 0] [--start paper-initial|FILE]
                              [--out runs/robust] [--iterations 103]
                              [--estimator sample|sigma|fosm] [--robust-iterations 200]
                              [--floors 32] [--target 0.95] [--confidence 0.8]
                              [--mc-samples 1024] [--weights default|paper-eq28]
                              [--sigma 0.01,0.01] [--friction 0.1] [--restitution 0.1]
                              [--xml FILE] [--engine jax|c] [--extra-rounds 2]
                              [--extra-start start|fresh] [--checkpoint-every 25]
                              [--resume DIR] [--no-progress] [--no-figures] [--video]

The defaults: ``restarts`` (K = 16, 103 iterations) from ``paper-initial``; then, if it
found a feasible design (else up to ``--extra-rounds`` further rounds of it, stopping at
the first that finds one; ``results.json`` records them under ``deterministic.extension``),
200 iterations of the robust SA with the ``sample`` estimator
(32 floors per proposal; robust-feasible: the paper's 3σ bands and the exact 80 % lower
bound of P(feasible) ≥ 0.95, i.e. all 32 floors feasible); then both final designs on 1024
fresh floors.  ``--robust-iterations`` defaults by estimator: 200 (sample), 400 (sigma),
1200 (fosm).  ``--engine c`` runs the deterministic stage, a sample or sigma robust stage
and the Monte Carlo in C MuJoCo (float64); FOSM (``--estimator fosm``, the validation's
FOSM column) always runs in MJX; ``results.json`` records each stage's engine.  Under an
error model with the robot's own errors (``--uncertainty hobby``) the sample estimator's run
takes ``robust.ROBOT_DEFAULTS`` instead, the settings of the study under ``hobby`` (440
robust iterations, target 0.9, no bands, C MuJoCo, ...; docs/cli.md "Robot errors"); an
option given wins.

Writes ``DIR/results.json`` (sections ``deterministic``, ``robust``,
``validation``), ``DIR/run.json`` (wall times, evaluator layout) and the tables
as CSV (``tab3.csv``, ``tab5.csv``, ``tab6.csv``, ``validation.csv``), each
atomically, then the paper's figures as PNG (``--no-figures`` skips them) and,
with ``--video``, ``walk.mp4`` of the final design.  ``--quick`` runs every stage on a
tiny budget (10 + 10 iterations, 16 validation floors) from the bundled ``mjx-sa0``
design, with 8 floors per proposal at target 0.8 and 80 % confidence, so that a
robust-feasible design is reachable (8 of 8 floors give L = 0.818).
Both SA stages checkpoint to ``DIR/checkpoint.npz``; ``--resume DIR`` alone
continues with the options stored there.
"""

from __future__ import annotations

import os
import sys

from mjx_gait import robust, search
from mjx_gait.cli import (
    CONFIG_OPTIONS,
    EXTENSION_OPTIONS,
    ArgParser,
    add_extension_args,
    add_run_args,
    describe,
    extension_line,
    fail,
    finish,
    given_options,
    interrupted_message,
    nonnegative_float,
    nonnegative_int,
    nonnegative_pair,
    positive_float,
    positive_int,
    prepare,
    resolve,
    start_evaluator,
    write_extras,
)

PROG = "python -m mjx_gait.robust"
KIND = "robust"
ROBUST_OPTIONS = CONFIG_OPTIONS + EXTENSION_OPTIONS + (
    "robust_iterations", "mc_samples", "weights", "sigma", "estimator", "floors", "target",
    "confidence", "uncertainty", "held_out_scale", "bands", "chance_weight", "robust_method",
    "robust_start", "band_sigmas", "portfolio", "selection_samples", "min_y_d", "screen",
    "chance_softness", "robust_t_start", "robust_step_start", "reselect", "reselect_samples",
    "sigma_rule",
)  # fmt: skip


def probability(text: str) -> float:
    """argparse type: a number strictly between 0 and 1."""
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text}")
    return v


def robot_options() -> str:
    """``robust.ROBOT_DEFAULTS`` as command-line options (``--bands none --target 0.9 ...``)."""
    out = []
    for k, v in robust.ROBOT_DEFAULTS.items():
        name = k.replace("_", "-")
        if isinstance(v, bool):
            out.append(f"--{name}" if v else f"--no-{name}")
        else:
            out.append(f"--{name} {v:g}" if isinstance(v, float) else f"--{name} {v}")
    return " ".join(out)


def parse_args(argv):
    import argparse

    p = ArgParser(prog=PROG, description=describe(__doc__))
    p.add_argument(
        "--quick", action="store_true",
        help="every stage on a tiny budget from mjx-sa0 (minutes), with "
        f"{robust.QUICK['floors']} floors per proposal at --target {robust.QUICK['target']} "
        f"and --confidence {robust.QUICK['confidence']}: a robust-feasible design is reachable",
    )  # fmt: skip
    p.add_argument("--out", default=None, help="output folder (default runs/robust)")
    p.add_argument(
        "--mc-samples", type=positive_int, default=None,
        help=f"Monte Carlo floors of the validation (default {robust.DEFAULTS['mc_samples']})",
    )  # fmt: skip
    p.add_argument(
        "--robust-iterations", type=positive_int, default=None,
        help="robust SA iterations (default by --estimator: "
        + ", ".join(f"{n} for {e}" for e, n in robust.ROBUST_ITERATIONS.items()) + ")",
    )  # fmt: skip
    p.add_argument(
        "--robust-t-start", type=positive_float, default=None, metavar="T",
        help="the robust SA's first temperature [objective units, mm] (default "
        f"{robust.DEFAULTS['robust_t_start']:g}; it cools to "
        f"{robust.DEFAULTS['robust_t_end']:g})",
    )  # fmt: skip
    p.add_argument(
        "--robust-step-start", type=positive_float, default=None, metavar="S",
        help="the robust SA's first move size, a fraction of each bound's width (default by "
        "--estimator: " + ", ".join(f"{v[0]:g} for {e}" for e, v in robust.ROBUST_STEPS.items())
        + "); a smaller one keeps a continued run (--start a robust design) near its start",
    )  # fmt: skip
    p.add_argument(
        "--weights", choices=("default", "paper-eq28"), default=None,
        help="Eq. 28 weights — default: penalise sigma^2 of Y_d; paper-eq28: add it as printed",
    )  # fmt: skip
    p.add_argument(
        "--estimator", choices=("sample", "sigma", "fosm"), default=None,
        help="the robust stage's spread estimator: sample (P floors per proposal, chance "
        "constraint; default), sigma (sigma points) or fosm (the paper's Eq. 36)",
    )  # fmt: skip
    p.add_argument(
        "--sigma-rule", choices=robust.SIGMA_RULES, default=None,
        help="the points of --estimator sigma: ut (the unscented transform, 2n + 1 points), gh "
        "(the 3^n Gauss-Hermite grid) or cd (2n + 1 points at one sigma along each axis, "
        "and a Gaussian chance from their central differences; docs/robust.md) (default "
        f"{robust.DEFAULTS['sigma_rule']})",
    )  # fmt: skip
    p.add_argument(
        "--floors", type=positive_int, default=None,
        help=f"P, floors per proposal of --estimator sample (default {robust.DEFAULTS['floors']})",
    )  # fmt: skip
    p.add_argument(
        "--screen", type=positive_int, default=None,
        help="of the --floors, the most extreme that a proposal runs first; it runs the rest "
        "unless the failures there already miss --target (default "
        f"{robust.DEFAULTS['screen']}; --screen equal to --floors: no screen)",
    )  # fmt: skip
    p.add_argument(
        "--target", type=probability, default=None,
        help="chance constraint: lower bound of P(feasible) >= this (default "
        f"{robust.DEFAULTS['target']})",
    )  # fmt: skip
    p.add_argument(
        "--confidence", type=probability, default=None,
        help="one-sided confidence of that bound, exact (Clopper-Pearson), in [0.5, 1) "
        f"(default {robust.DEFAULTS['confidence']}: with 32 floors only 32/32 reaches 0.95)",
    )  # fmt: skip
    p.add_argument(
        "--sigma", type=nonnegative_pair, default=None,
        help="sigma of friction,restitution (>= 0 each, default 0.01,0.01)",
    )  # fmt: skip
    p.add_argument(
        "--uncertainty", default=None, metavar="paper|hobby|FILE",
        help="the error model the robust stage and the validation sample: paper (the floor "
        "only; default), hobby (the floor plus per-servo centring offset, stiffness and torque, "
        "torso mass and latency) or a .toml/.json file (docs/real-robot.md); its floor is "
        "--friction/--restitution/--sigma when given, else the model's own. With the robot's "
        "errors (hobby) and --estimator sample the defaults are the study's "
        f"(robust.ROBOT_DEFAULTS; docs/cli.md): {robot_options()}; an option given wins",
    )  # fmt: skip
    p.add_argument(
        "--robust-method", choices=search.METHODS, default=None,
        help="the robust stage's search: sa (the paper's one-proposal SA; default) or one of "
        "--method's batch methods, with --replicas proposals an iteration (each on --floors "
        "samples)",
    )  # fmt: skip
    p.add_argument(
        "--robust-start", choices=robust.ROBUST_STARTS, default=None,
        help="where the robust stage starts: best (the deterministic best, the paper's Fig. "
        f"1; default) or incumbents (of the deterministic stage's last {robust.N_INCUMBENTS} "
        "incumbents, the one of least robust F on the first floor set)",
    )  # fmt: skip
    p.add_argument(
        "--portfolio", action=argparse.BooleanOptionalAction, default=None,
        help="after the robust stage set by --robust-start and --bands, run two more from "
        "the incumbents with no bands (chance weight --chance-weight, then 1000) and keep the "
        "fastest robust-feasible design whose exact lower bound on --selection-samples "
        "samples of their own is >= --target (default: on for --estimator sample and sigma, "
        "off for fosm; docs/robust.md)",
    )  # fmt: skip
    p.add_argument(
        "--selection-samples", type=positive_int, default=None,
        help="samples of the error model that choose between the portfolio's designs (default "
        f"{robust.DEFAULTS['selection_samples']})",
    )  # fmt: skip
    p.add_argument(
        "--reselect", type=nonnegative_int, default=None, metavar="N",
        help="a final selection for the sample robust stage: its last N candidates (its best "
        "by F at the end of each floor set, and at the end) run on --reselect-samples fresh "
        "samples of a stream of their own, and it keeps the one of least F there, "
        "robust-feasible first (default 0: off, the in-loop best; docs/robust.md)",
    )  # fmt: skip
    p.add_argument(
        "--reselect-samples", type=positive_int, default=None, metavar="M",
        help="samples of the error model of --reselect's final selection (default "
        f"{robust.DEFAULTS['reselect_samples']})",
    )  # fmt: skip
    p.add_argument(
        "--bands", choices=robust.BANDS, default=None,
        help="the robust stage's constraints beside the chance constraint: 3sigma (the "
        "paper's 3-sigma bands of X_d, R_d, Z_h; default) or none (the chance constraint "
        "alone; sample and sigma estimators)",
    )  # fmt: skip
    p.add_argument(
        "--band-sigmas", type=positive_float, default=None,
        help="k of the sample and sigma estimators' bands, |mu| + k sigma "
        f"(default {robust.DEFAULTS['band_sigmas']:g}, the paper's; FOSM keeps 3)",
    )  # fmt: skip
    p.add_argument(
        "--chance-weight", type=nonnegative_float, default=None,
        help="penalty of the chance constraint's shortfall [mm per unit of probability] "
        f"(default {robust.DEFAULTS['chance_weight']:g}; the portfolio's third robust stage "
        f"keeps {robust.FIRM_MEMBER['chance_weight']:g})",
    )  # fmt: skip
    p.add_argument(
        "--min-y-d", type=nonnegative_float, default=None, metavar="MM",
        help="a speed floor for the sample and sigma robust stages [mm]: robust-feasible also "
        f"needs mean Y_d >= MM, and F adds {robust.MIN_Y_D_WEIGHT:g} per mm short "
        "(default 0: none)",
    )  # fmt: skip
    p.add_argument(
        "--chance-softness", type=nonnegative_float, default=None, metavar="TAU",
        help="a soft chance in the sample and sigma robust stages' F: each sample counts "
        "sigmoid(margin / TAU), the margin in units of each constraint's limit (30 mm, 5 deg, "
        "and the standing robot's 15.9 mm of height), so F sees a sample near its limits "
        "before it fails; robust-feasible still counts (default 0: the count itself)",
    )  # fmt: skip
    p.add_argument(
        "--held-out-scale", type=nonnegative_float, default=None,
        help="the validation's held-out error model: every sigma x this, on fresh samples "
        f"(default {robust.DEFAULTS['held_out_scale']}; 0: none)",
    )  # fmt: skip
    add_run_args(
        p,
        "engine of the value-only work (the deterministic stage, a sample or sigma robust "
        "stage, the validation's Monte Carlo): jax (MJX, the default) or c (C MuJoCo, "
        "float64); FOSM (--estimator fosm, the validation's FOSM column) always runs in "
        "MJX; results.json records each stage's engine",
    )  # fmt: skip
    add_extension_args(p)
    args = p.parse_args(argv)
    if args.method == "pt" and args.replicas is not None and args.replicas < 2:
        p.error("--replicas must be >= 2 for --method pt")
    return args


def given_config(args) -> dict:
    """The config entries the command line sets (``--quick`` sets its budget)."""
    given = given_options(args, ROBUST_OPTIONS)
    if args.quick:
        given = {**robust.QUICK, "quick": True, **given}
    return given


def run_config(args):
    """The run's complete config and the checkpoint it continues (None for a fresh run).

    A fresh run: ``robust.config``'s defaults, then ``robust.ROBOT_DEFAULTS`` where the error
    model has the robot's own errors (``--uncertainty hobby``: the study's settings), each
    option given on the command line winning over both; a resumed run: the config stored in
    its checkpoint, which already holds them.  The error model is attached (a resumed run
    has it already).  Bad input raises a one-line ``ValueError``."""
    from mjx_gait import floor as floor_lib

    given = given_config(args)
    cfg, stored = resolve(robust.config(complete=False), given, args, KIND, PROG)
    if not stored:
        robust.apply_robot_defaults(cfg, given)
    cfg["mean"] = [cfg["friction"], cfg["restitution"]]  # U's mean is the nominal floor
    floor_lib.check_floor(cfg["friction"], cfg["restitution"])  # its own message first
    robust.attach_error_model(cfg, floor_given=robust.floor_given(cfg, given))
    return robust.complete_config(cfg), stored


def main(argv=None) -> int:
    from mjx_gait import checkpoint as ckpt
    from mjx_gait import results as res

    args = parse_args(argv)
    out_dir = args.out or args.resume or "runs/robust"
    try:
        cfg, stored = run_config(args)
        start, source, model = prepare(cfg, out_dir)
        params = robust.error_model(cfg).parameters(model)
    except ValueError as exc:
        return fail(PROG, exc)
    meta0 = stored[0] if stored else None
    try:
        evaluate, layout = start_evaluator(model, meta0, cfg["engine"], params=params)
    except ValueError as exc:
        return fail(PROG, exc)
    mjx = []  # the MJX evaluator of FOSM under --engine c, built when the pipeline needs it

    def fosm_evaluator():
        if not mjx:
            from mjx_gait.evaluator import make_evaluator

            mjx.append(make_evaluator(model, params=params))
        return mjx[0]

    ckpt_path = os.path.join(out_dir, ckpt.FILENAME)
    resume = (meta0, search.snapshot_from(*stored)) if stored else None

    def saver(stage, det_doc=None, members_done=None):
        meta = {"config": cfg, "kind": KIND, "stage": stage, "deterministic": det_doc,
                "layout": layout, "robust_members": members_done or []}  # fmt: skip
        return lambda snap: search.save_snapshot(ckpt_path, snap, meta)

    print(f"start: {source}" + (f"; resuming the {meta0['stage']} stage" if meta0 else ""))
    try:
        doc, walls = robust.pipeline(
            evaluate, start, cfg, progress=not args.no_progress,
            checkpoint_every=args.checkpoint_every, saver=saver, resume=resume, echo=print,
            fosm_evaluate=fosm_evaluator if cfg["engine"] == "c" else None,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(interrupted_message(PROG, out_dir), file=sys.stderr)
        return 130
    doc["start"]["source"] = source
    for name, text in robust.tables(doc).items():
        res.write_text_atomic(os.path.join(out_dir, name), text)
    finish(out_dir, doc, {**walls, **layout, "resumed_stage": meta0["stage"] if meta0 else None})
    if doc["deterministic"]["extension"]["rounds"]:
        print(extension_line(doc["deterministic"]["extension"]))
    print(robust.format_validation(doc["validation"]))
    print(robust.summary(doc, walls))
    print(f"wrote {os.path.join(out_dir, 'results.json')} and the CSV tables")
    verdict = robust.target_verdict(doc)
    if verdict:
        print(verdict[1])
    hint = robust.trim_hint(doc, os.path.join(out_dir, "results.json"))
    if hint:
        print(hint)
    write_extras(args, doc, out_dir, model, res.final_best(doc), cfg["mean"], PROG, cfg["engine"])
    if not args.no_figures and robust.error_model(cfg).floor_only:
        # the samples on the run's engine; FOSM's band from MJX where it was built
        report_sweeps(doc, out_dir, evaluate, cfg, jacobians=mjx[0] if mjx else None)
    elif not args.no_figures:
        print(
            "sweep figures are drawn for floor-only error models; for this one, "
            "python -m mjx_gait.sensitivity --design " + os.path.join(out_dir, "results.json")
        )
    return 0


def report_sweeps(doc: dict, out_dir: str, evaluate, cfg: dict, jacobians=None) -> list:
    """``study.write_sweep_figures`` of the validated designs (sweep_friction.png,
    sweep_restitution.png, sweeps.json): the samples on ``evaluate``, FOSM's band on
    ``jacobians`` (the MJX evaluator of ``--engine c``) if given; one line on success or
    failure, never raises."""
    from mjx_gait import study

    designs = robust.validated_designs(doc)
    try:
        written = study.write_sweep_figures(designs, out_dir, cfg["mean"], cfg["sigma"],
                                            evaluator=evaluate, jacobians=jacobians)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - a figure never stops a run
        text = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
        print(f"{PROG}: warning: sweep figures not written: {text}", file=sys.stderr)
        return []
    print(f"wrote {', '.join(os.path.basename(p) for p in written)} in {out_dir}")
    return written
