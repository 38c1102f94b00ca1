"""How tolerant is each deterministic incumbent of a finished run under an error model: the
designs a robust stage could start from (``--robust-start incumbents`` picks among the last 8
of them), each on the same samples of the tuning stream, in C MuJoCo.

    python benchmarks/incumbents.py RUN_DIR [RUN_DIR ...] [--uncertainty hobby]
        [--samples 128] [--json]

Each incumbent of ``deterministic.history`` (the best feasible design at the nominal floor
when it was found) runs on ``--samples`` pseudo-random samples of the error model from
``robust.TUNING_STREAM`` at mc seed 2027 (neither the optimizer, the pipeline's validation nor
``robust_study.py``'s seed 2026 draws them).  Prints, per incumbent, its iteration, its Y_d at
the nominal floor [mm], the feasible fraction with its exact 95 % interval, and its mean Y_d
on the samples [mm].
"""

from __future__ import annotations

import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

MC_SEED = 2027  #: mc seed of the samples, in the tuning stream


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="incumbents.py", description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="robust run folders (each with results.json)")
    p.add_argument("--uncertainty", default="hobby", help="error model (default hobby)")
    p.add_argument("--samples", type=int, default=128, help="samples (default 128)")
    p.add_argument("--json", action="store_true", help="end with one JSON line")
    args = p.parse_args(argv)
    if args.samples < 1:
        p.error(f"--samples must be >= 1, got {args.samples}")
    from mjx_gait import runtime

    runtime.configure()
    import numpy as np

    from mjx_gait import errormodel as em
    from mjx_gait import results as res
    from mjx_gait import robust
    from mjx_gait import uncertainty as unc
    from mjx_gait.evaluator import make_evaluator

    model = em.load(args.uncertainty)  # an unknown model: ValueError, one line (_entry.run)
    docs = {run: res.load_results(os.path.join(run, "results.json")) for run in args.runs}
    samples = model.random(args.samples, robust.floor_seed(robust.TUNING_STREAM, MC_SEED))
    ev = make_evaluator(engine="c", params=model.parameters())
    print(f"{args.samples} samples of {model.name!r}, tuning stream, mc seed {MC_SEED}")
    print("| run | it. | Y_d nominal | feasible [exact 95 %] | mean Y_d |")
    print("|---|---|---|---|---|")
    rows = []
    try:
        for run, doc in docs.items():
            found = robust.history_designs(doc["deterministic"])
            if not found:
                print(f"| {run} | — | no incumbent | | |")
                continue
            x = np.stack([np.asarray(r["design"], float) for r in found])
            est = unc.sample_estimate(x, samples, evaluator=ev, chunk=256)
            for r, frac, y in zip(found, np.asarray(est.feasible_fraction),
                                  np.asarray(est.mean.y_d), strict=True):  # fmt: skip
                k = int(round(float(frac) * args.samples))
                lo, hi = unc.exact_interval(k, args.samples, 0.95)
                rows.append({"run": run, "iteration": int(r["iteration"]),
                             "y_d_nominal": float(r["y_d"]), "feasible_fraction": k / args.samples,
                             "interval_95": [float(lo), float(hi)],
                             "mean_y_d": float(y) if np.isfinite(y) else None})  # fmt: skip
                mean = "n/a" if not np.isfinite(y) else f"{float(y):.1f} mm"
                print(
                    f"| {os.path.basename(run.rstrip('/'))} | {r['iteration']} | "
                    f"{r['y_d']:.1f} mm | {k / args.samples:.3f} [{lo:.3f}, {hi:.3f}] | "
                    f"{mean} |",
                    flush=True,
                )
    finally:
        ev.close()
    if args.json:
        print(
            json.dumps(
                {
                    "kind": "incumbents",
                    "error_model": model.name,
                    "samples": args.samples,
                    "stream": robust.TUNING_STREAM,
                    "mc_seed": MC_SEED,
                    "rows": rows,
                }
            )
        )
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
