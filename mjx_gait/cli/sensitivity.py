"""``python -m mjx_gait.sensitivity``: which error of the robot and its floor matters for a
design, and how far each must be trimmed (docs/real-robot.md).

    python -m mjx_gait.sensitivity --design D [--uncertainty hobby|paper|FILE]
                                   [--out runs/sensitivity] [--engine c|jax]
                                   [--sobol-samples 128] [--morris-trajectories 16]
                                   [--tolerance-samples 256] [--target 0.95]
                                   [--tolerance-groups offset,all]
                                   [--others zero|nominal] [--check-samples 256]
                                   [--collapse-samples 256] [--parts collapse,sobol,...]
                                   [--seed 0] [--no-figures] [--no-progress]

For the design (a preset or a results file: its final best), on samples of the error model
(default ``hobby``): the collapse table (feasible fraction on fresh samples of the whole model,
of the floor alone and of each factor alone), Sobol first-order and total indices of Y_d, X_d,
R_d and feasibility per factor (SALib, Saltelli sampling), a Morris screen per column (which
servo), and the tolerance per factor: the largest σ (as a scale of the model's own) at which
the design stays feasible on ≥ --target of --tolerance-samples common samples, the other
factors at zero (``--others zero``, the default: each factor alone, which a robot with several
untrimmed errors must meet for each) or at their own spread (``nominal``), and the same for
every error at once (the row ``all``: the whole model × s), or only the groups of
--tolerance-groups (e.g. ``offset,all``: a fraction of the cost); each tolerance found is checked
by a direct Monte Carlo on --check-samples fresh samples at that σ.  Writes
``DIR/sensitivity.json``, ``DIR/tolerance.csv`` and ``DIR/sensitivity.png`` (the indices as
bars), each atomically.  ``--engine c`` (the default: values only, 2-3x faster than MJX on a
CPU) or ``jax``.
"""

from __future__ import annotations

import os
import sys

from mjx_gait.cli import ArgParser, describe, fail, load_design, positive_int
from mjx_gait.gsa import PARTS

PROG = "python -m mjx_gait.sensitivity"


def parts_list(text: str) -> tuple:
    """argparse type: some of ``PARTS``, comma-separated."""
    import argparse

    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in PARTS]
    if bad or not parts:
        raise argparse.ArgumentTypeError(f"must be some of {','.join(PARTS)}, got {text!r}")
    return parts


def parse_args(argv):
    from mjx_gait.cli import nonnegative_int
    from mjx_gait.cli.robust import probability

    p = ArgParser(prog=PROG, description=describe(__doc__))
    p.add_argument(
        "--design",
        required=True,
        help="a preset name or a results/design JSON file (its final best)",
    )
    p.add_argument(
        "--uncertainty",
        default="hobby",
        metavar="paper|hobby|FILE",
        help="the error model (default hobby; docs/real-robot.md): a preset, a .toml/.json "
        "model file, or a robust run's results.json (the model that run recorded)",
    )
    p.add_argument("--out", default="runs/sensitivity", help="output folder")
    p.add_argument(
        "--engine",
        choices=("c", "jax"),
        default="c",
        help="c (C MuJoCo, the default: values only, faster on a CPU) or jax (MJX)",
    )
    p.add_argument(
        "--sobol-samples",
        type=positive_int,
        default=128,
        help="Sobol base samples N (a power of two; N x (factors + 2) rollouts)",
    )
    p.add_argument(
        "--morris-trajectories",
        type=positive_int,
        default=16,
        help="Morris trajectories r (r x (columns + 1) rollouts)",
    )
    p.add_argument(
        "--tolerance-samples",
        type=positive_int,
        default=256,
        help="common samples of the tolerance search",
    )
    p.add_argument(
        "--tolerance-rounds",
        type=positive_int,
        default=2,
        help="rounds of the tolerance search: the first tries 0, 0.5, 1, 2, 4 x sigma, each "
        "later one five even steps inside the bracket (default 2; each round narrows it 6x)",
    )
    p.add_argument(
        "--tolerance-groups",
        default=None,
        metavar="G,G,...",
        help="only these groups in the tolerance search, comma-separated: factors (offset), "
        "columns (offset[r_hip_roll]) or all (every error at once); default: every factor "
        "that varies, then all",
    )
    p.add_argument(
        "--target",
        type=probability,
        default=0.95,
        help="the feasible fraction a tolerance keeps (default 0.95)",
    )
    p.add_argument(
        "--others",
        choices=("zero", "nominal"),
        default="zero",
        help="the other factors during a factor's tolerance search: at zero (each factor "
        "alone, the default) or at their own spread (nominal)",
    )
    p.add_argument(
        "--check-samples",
        type=nonnegative_int,
        default=256,
        help="fresh samples of the direct Monte Carlo check of each tolerance (0: none)",
    )
    p.add_argument(
        "--collapse-samples",
        type=positive_int,
        default=256,
        help="fresh samples of the collapse table: the model, the floor alone and "
        "each factor alone",
    )
    p.add_argument(
        "--parts",
        default=",".join(PARTS),
        type=parts_list,
        help=f"what to compute, comma-separated (default {','.join(PARTS)})",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of every sample set")
    p.add_argument("--no-figures", action="store_true", help="skip sensitivity.png")
    p.add_argument("--no-progress", action="store_true", help="no line as each part starts")
    args = p.parse_args(argv)
    if args.tolerance_groups is not None:
        args.tolerance_groups = [g.strip() for g in args.tolerance_groups.split(",") if g.strip()]
        if not args.tolerance_groups:
            p.error("--tolerance-groups: give at least one factor, column or 'all'")
        if "tolerance" not in args.parts:
            p.error("--tolerance-groups applies to the tolerance part: add tolerance to --parts")
    if args.sobol_samples < 2 or args.sobol_samples & (args.sobol_samples - 1):
        p.error(f"--sobol-samples must be a power of two >= 2, got {args.sobol_samples}")
    if args.morris_trajectories < 2:
        p.error(f"--morris-trajectories must be >= 2, got {args.morris_trajectories}")
    return args


def main(argv=None) -> int:
    import time

    from mjx_gait import errormodel as em
    from mjx_gait import results as res

    args = parse_args(argv)
    try:
        model = em.load(args.uncertainty)
        design, source = load_design(args.design)
        if args.tolerance_groups is not None:  # a name the model lacks: one line, no rollout
            from mjx_gait.gsa import group_columns

            group_columns(model, args.tolerance_groups)
        os.makedirs(args.out, exist_ok=True)
    except (ValueError, OSError) as exc:
        return fail(PROG, exc)
    from mjx_gait import gsa, runtime

    runtime.configure()
    from mjx_gait.evaluator import make_evaluator

    evaluate = make_evaluator(engine=args.engine, params=model.parameters())
    print(f"design: {source}; error model {model.name} ({model.D} columns); engine {args.engine}")
    t0 = time.perf_counter()
    try:
        doc = gsa.analyse(
            evaluate, design, model, sobol_n=args.sobol_samples,
            morris_trajectories=args.morris_trajectories, tolerance_n=args.tolerance_samples,
            target=args.target, others=args.others, rounds=args.tolerance_rounds,
            check_n=args.check_samples, seed=args.seed,
            collapse_n=args.collapse_samples, parts=args.parts,
            tolerance_groups=args.tolerance_groups,
            echo=None if args.no_progress else print,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    doc = {"kind": "sensitivity", "schema_version": res.SCHEMA_VERSION, "design": design.tolist(),
           "source": source, "engine": args.engine, "wall_s": round(wall, 1),
           "versions": res.versions(), **doc}  # fmt: skip
    res.write_json_atomic(os.path.join(args.out, "sensitivity.json"), doc)
    if "tolerance" in doc:
        res.write_text_atomic(os.path.join(args.out, "tolerance.csv"), gsa.tolerance_csv(doc))
    print(gsa.format_report(doc))
    print(f"{doc['rollouts']} rollouts in {wall:.0f} s; wrote {args.out}/sensitivity.json"
          + (" and tolerance.csv" if "tolerance" in doc else ""))  # fmt: skip
    if not args.no_figures and "sobol" in doc:
        try:
            from mjx_gait import plots

            path = plots.save_figure(plots.sensitivity_figure(doc),
                                     os.path.join(args.out, "sensitivity.png"))  # fmt: skip
            print(f"wrote {path}")
        except Exception as exc:  # noqa: BLE001 - a figure never stops a run
            print(f"{PROG}: warning: figure not written: {exc}", file=sys.stderr)
    return 0
