"""``python -m mjx_gait.sa``: deterministic gait optimisation (paper §3.4–3.5, §4.1).

    python -m mjx_gait.sa [--iterations 500] [--seed 0]
                          [--method sa|pt|chains|restarts|cmaes]
                          [--replicas 8] [--start paper-initial|FILE] [--out DIR]
                          [--friction 0.1] [--restitution 0.1] [--xml FILE]
                          [--extra-rounds 2] [--extra-start start|fresh]
                          [--checkpoint-every 25] [--resume DIR]
                          [--no-figures] [--video]

Runs simulated annealing (``--method sa``, one proposal per iteration as in the
paper) or a batch method, K proposals per iteration in one batched evaluator
call (``--method pt``: parallel tempering with K replicas; ``chains``: K
independent SA chains; ``restarts``: K chains restarted on stagnation;
``cmaes``: CMA-ES with population K) on F = −Y_d + γP (Eq. 16) at the
nominal floor, records the Tab. 3 history (every iteration at which a new best
feasible design appears), writes ``DIR/results.json`` and ``DIR/run.json`` and
prints the table, then Figs. 5–9 as PNG (``--no-figures`` skips them) and, with
``--video``, ``walk.mp4``.

A run that ends with no feasible design goes on (``search.run_until_feasible``,
docs/annealing.md "When a run finds no walker"): up to ``--extra-rounds`` (default 2)
further rounds of the same method and iteration count, each from the start design with a
new seed (``--extra-start fresh``: from a uniform draw over the bounds), stopping after
the first round that finds a walker; it says so as it goes, and ``results.json`` records
the extension (``"extension"``: rounds, iterations, rollouts, found).  At most
``(1 + extra rounds) × iterations`` iterations in all; ``--extra-rounds 0`` ends empty.

The run state is checkpointed to ``DIR/checkpoint.npz`` every N iterations and
on Ctrl-C; ``--resume DIR`` alone continues it with the options stored there
and ends with exactly the result of an uninterrupted run.  ``--engine c`` evaluates
in C MuJoCo (float64, ``make_evaluator(engine="c")``) instead of MJX.
"""

from __future__ import annotations

import os
import sys
import time

from mjx_gait import search
from mjx_gait.checkpoint import save_snapshot, snapshot_from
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
    prepare,
    resolve,
    start_evaluator,
    write_extras,
)
from mjx_gait.settings import RUN_DEFAULTS
from mjx_gait.tables import format_design, format_history

PROG = "python -m mjx_gait.sa"
KIND = "sa"
#: the sa command's config: the search algorithm's settings and the command settings
DEFAULTS = {**search.ALGORITHM_DEFAULTS, **RUN_DEFAULTS}
#: the config options of sa: the shared ones and the extension's budget
OPTIONS = CONFIG_OPTIONS + EXTENSION_OPTIONS


def parse_args(argv):
    p = ArgParser(prog=PROG, description=describe(__doc__))
    p.add_argument("--out", default=None, help="output folder (default runs/sa)")
    add_run_args(p)
    add_extension_args(p)
    args = p.parse_args(argv)
    if args.method == "pt" and args.replicas is not None and args.replicas < 2:
        p.error("--replicas must be >= 2 for --method pt")
    return args


def main(argv=None) -> int:
    from mjx_gait import checkpoint as ckpt
    from mjx_gait import results as res

    args = parse_args(argv)
    out_dir = args.out or args.resume or "runs/sa"
    try:
        cfg, stored = resolve(DEFAULTS, given_options(args, OPTIONS), args, KIND, PROG)
        start, source, model = prepare(cfg, out_dir)
    except ValueError as exc:
        return fail(PROG, exc)
    t0 = time.perf_counter()
    meta0 = stored[0] if stored else None
    try:
        evaluate, layout = start_evaluator(model, meta0, cfg["engine"])
    except ValueError as exc:
        return fail(PROG, exc)
    from mjx_gait.objective import deterministic_objective

    floor = (cfg["friction"], cfg["restitution"])
    objective = deterministic_objective(evaluate, floor, cfg["gamma"])
    ckpt_path = os.path.join(out_dir, ckpt.FILENAME)
    resume = snapshot_from(*stored) if stored else None
    meta = {"config": cfg, "kind": KIND, "layout": layout}
    at = ""
    if resume:
        rnd = (resume.get("extension") or {}).get("round")
        at = f"; resuming at iteration {resume['iteration']}" + (
            f" of extra round {rnd}" if rnd else "")  # fmt: skip
    print(f"start: {source}{at}")
    try:
        out = search.run_until_feasible(
            objective, start, method=cfg["method"], iterations=cfg["iterations"],
            seed=cfg["seed"], config=cfg, progress=not args.no_progress,
            label=cfg["method"].upper(),
            checkpoint=lambda snap: save_snapshot(ckpt_path, snap, meta),
            checkpoint_every=args.checkpoint_every, resume=resume,
            announce=lambda text: print(f"{PROG}: {text}", flush=True),
        )  # fmt: skip
    except KeyboardInterrupt:
        print(interrupted_message(PROG, out_dir), file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    doc = {
        "schema_version": res.SCHEMA_VERSION,
        "kind": KIND,
        "config": cfg,
        "seed": cfg["seed"],
        "versions": res.versions(),
        "start": {"design": res.design_list(start), "source": source},
        **out,
    }
    finish(out_dir, doc, {
        "wall_s": round(wall, 2), **layout,
        "resumed_from_iteration": resume["iteration"] if resume else None,
    })  # fmt: skip
    print(format_history(out["history"]))
    b = out["best"]
    print(format_design(b["design"], "Best design (Tab. 4 layout) [deg]"))
    o = b["outcome"]
    print(
        f"best: Y_d {o['y_d']:.1f} mm, X_d {o['x_d']:.1f} mm, R_d {o['r_d']:.1f} deg, "
        f"Z_h {o['z_h']:.1f} mm, N_s {o['n_s']}, {'feasible' if b['feasible'] else 'NOT feasible'}"
        f" (iteration {b['iteration']}); first feasible at {out['first_feasible_iteration']}; "
        f"{out['rollouts']} rollouts in {wall:.0f} s"
    )
    if out["extension"]["rounds"]:
        print(extension_line(out["extension"]))
    print(f"wrote {os.path.join(out_dir, 'results.json')}")
    write_extras(args, doc, out_dir, model, b, floor, PROG, cfg["engine"])
    return 0
