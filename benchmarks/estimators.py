"""Which robust estimator gives a gait that fresh floors confirm: FOSM, sigma points and
samples, from the same deterministic optimum, at the same MJX wall time.

    python benchmarks/estimators.py [--start FILE|RUN_DIR] [--seed 0] [--budget-s 600]
        [--estimators fosm sigma sample] [--cost fosm=1.5,sigma=1.2,sample=6.9]
        [--engine c|jax] [--floors 1024] [--out runs/estimator-study] [--json]

Every estimator runs the robust stage of ``python -m mjx_gait.robust`` (``search.run``,
the paper's SA, ``robust.robust_config``) from the deterministic best in ``--start``
(a results.json of ``python -m mjx_gait.robust`` or ``.sa``; default the committed
``docs/robust-sample-seed0/results.json``), with the pipeline's settings for that estimator
(``robust.config(estimator=...)``; FOSM with the ``default`` weights).

**Equal wall time, as a user of MJX pays for it.**  Each estimator's MJX time per
robust iteration c_e [s] is measured first, in this process (3 objective calls after a
warm-up, full 4.8 s rollouts, float32, all host devices; for ``sample`` a call runs all
P floors, the most a screened call costs), or given with ``--cost``; an estimator then
runs ⌊budget / c_e⌋ iterations.  FOSM runs on MJX (it needs ``jax.jacfwd``); the value-only
estimators run on ``--engine`` (default ``c``: C MuJoCo, several times faster per rollout
on CPU, agreeing with MJX within the tests' 2 mm / 0.5 deg), so the study finishes sooner
than its budget suggests; their MJX-equivalent wall time is what the table compares.

Every best design is then validated on the same ``--floors`` fresh floors (1024 by default)
from the studies' and tuning's stream (``robust.TUNING_STREAM``), which no estimator ever
sees, in C MuJoCo: feasible fraction with its exact (Clopper–Pearson) 95 % interval, mean
Y_d, 3σ of X_d and R_d.  The pipeline's own validation stream (``robust.VALIDATION_STREAM``)
is left unseen by this and every other choice of settings.  Prints a line per estimator
and a Markdown table; ``--json`` ends with one JSON line; each run's document goes to
``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

ESTIMATORS = ("fosm", "sigma", "sample")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    start = os.path.join(os.path.dirname(HERE), "docs", "robust-sample-seed0", "results.json")
    p.add_argument("--start", default=start)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--budget-s", type=float, default=600.0)
    p.add_argument("--estimators", nargs="+", choices=ESTIMATORS, default=list(ESTIMATORS))
    p.add_argument("--cost", default="", help="e=seconds,... MJX time per robust iteration")
    p.add_argument("--engine", choices=("c", "jax"), default="c")
    p.add_argument("--floors", type=int, default=1024, help="validation floors")
    p.add_argument("--out", default="runs/estimator-study")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    try:
        args.cost = {k: float(v) for k, v in (x.split("=") for x in args.cost.split(",") if x)}
    except ValueError:
        p.error(f"--cost must be estimator=seconds,..., got {args.cost!r}")
    if args.budget_s <= 0 or args.floors < 16:
        p.error("--budget-s must be > 0 and --floors >= 16")
    return args


def deterministic_best(path: str):
    """The deterministic best design [deg] of a results file of ``.robust`` or ``.sa``, or of
    the ``results.json`` in a run folder."""
    import numpy as np

    from mjx_gait import results as res

    if os.path.isdir(path):
        path = os.path.join(path, "results.json")
    doc = res.load_results(path)  # unreadable: a ValueError, one line (_entry.run)
    best = (doc.get("deterministic") or doc)["best"]
    if not best.get("feasible"):
        raise SystemExit(f"{path}: its deterministic best is not feasible: nothing to make robust")
    design = res.check_design(np.asarray(best["design"], float), where=path)
    return design, f"{path}: deterministic best (Y_d {best['outcome']['y_d']:.1f} mm)"


def measure_cost(estimator: str, cfg: dict, start, mjx) -> float:
    """MJX seconds per robust iteration of ``estimator`` (median of 3 calls after a warm-up)."""
    import numpy as np

    from mjx_gait import robust

    c = dict(cfg, screen=cfg["floors"])  # every floor: the most a sample call costs
    f = robust.stage_objective(mjx, c)
    if hasattr(f, "renew"):
        f.renew(0)
    x = np.asarray(start)[None]
    f(x)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        f(x)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    args = parse_args(argv)
    from mjx_gait import runtime

    runtime.configure()
    import numpy as np

    from mjx_gait import results as res
    from mjx_gait import robust, search
    from mjx_gait import uncertainty as unc
    from mjx_gait.evaluator import make_evaluator

    start, source = deterministic_best(args.start)
    mjx = make_evaluator()
    values = make_evaluator(engine="c", early_stop=True) if args.engine == "c" else mjx
    os.makedirs(args.out, exist_ok=True)
    runs = []
    for est in args.estimators:
        cfg = robust.config(estimator=est, seed=args.seed)
        cost = args.cost.get(est) or measure_cost(est, cfg, start, mjx)
        iterations = max(1, int(args.budget_s // cost))
        cfg = robust.complete_config(dict(cfg, robust_iterations=iterations))
        ev = mjx if est == "fosm" else values
        t0 = time.perf_counter()
        rob = search.run(robust.stage_objective(ev, cfg), start, method="sa",
                         iterations=iterations, seed=args.seed + 1,
                         config=robust.robust_config(cfg))  # fmt: skip
        wall = time.perf_counter() - t0
        runs.append({"estimator": est, "mjx_cost_s": round(cost, 3), "iterations": iterations,
                     "wall_s": round(wall, 1), "engine": "jax" if est == "fosm" else args.engine,
                     "best": rob["best"], **robust.estimator_record(cfg)})  # fmt: skip
        print(
            f"{est}: {iterations} iterations (c = {cost:.2f} s MJX), {wall:.0f} s here, "
            f"in-loop feasible {rob['best']['feasible']}",
            flush=True,
        )
    designs = np.stack([np.asarray(r["best"]["design"]) for r in runs] + [np.asarray(start)])
    c_ev = values if args.engine == "c" else make_evaluator(engine="c", early_stop=True)
    # a study is a choice of settings: it validates on the tuning stream, never on the
    # pipeline's validation stream
    seed = robust.floor_seed(robust.TUNING_STREAM, 2024)
    mc = unc.monte_carlo(designs, args.floors, [0.1, 0.1], [0.01, 0.01], seed, evaluator=c_ev)
    n = int(mc.values.y_d.shape[1])  # floors per design
    names = [r["estimator"] for r in runs] + ["deterministic start"]
    rows = []
    for i, name in enumerate(names):
        k = int(round(mc.feasible_fraction[i] * n))
        lo, hi = (float(v) for v in unc.exact_interval(k, n, 0.95))
        row = {"design": name, "feasible": round(float(mc.feasible_fraction[i]), 4),
               "interval_95": [round(lo, 4), round(hi, 4)],
               "standing": round(float(mc.standing_fraction[i]), 4),
               "mean_y_d_mm": round(float(mc.mean.y_d[i]), 1),
               "three_sigma_x_d_mm": round(3 * float(mc.std.x_d[i]), 2),
               "three_sigma_r_d_deg": round(3 * float(mc.std.r_d[i]), 2),
               "mean_r_d_deg": round(float(mc.mean.r_d[i]), 2)}  # fmt: skip
        if i < len(runs):
            row.update(
                iterations=runs[i]["iterations"],
                mjx_wall_s=round(runs[i]["iterations"] * runs[i]["mjx_cost_s"], 0),
            )
            runs[i]["validation"] = row
        rows.append(row)
    doc = {"kind": "estimator-study", "start": source, "seed": args.seed,
           "budget_s": args.budget_s, "validation_floors": n, "validation_seed": seed,
           "validation_stream": "tuning",
           "versions": res.versions(), "runs": runs, "table": rows}  # fmt: skip
    res.write_json_atomic(os.path.join(args.out, f"seed{args.seed}.json"), doc)
    print(f"\nFrom {source}; budget {args.budget_s:.0f} s of MJX time each; validation on {n} "
          "fresh floors (C MuJoCo)\n")  # fmt: skip
    print("| design | iterations | MJX wall | feasible [95 % interval] | standing | mean Y_d | "
          "3σ X_d | 3σ R_d |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        it = r.get("iterations", "—")
        wall = f"{r['mjx_wall_s']:.0f} s" if "mjx_wall_s" in r else "—"
        print(
            f"| {r['design']} | {it} | {wall} | {r['feasible']:.3f} "
            f"[{r['interval_95'][0]:.3f}, {r['interval_95'][1]:.3f}] | {r['standing']:.3f} | "
            f"{r['mean_y_d_mm']:.1f} mm | {r['three_sigma_x_d_mm']:.1f} mm | "
            f"{r['three_sigma_r_d_deg']:.2f}° |"
        )
    if args.json:
        print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
