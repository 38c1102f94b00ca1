"""The delivery check (docs/robust.md "The delivered design") on finished robust runs: for
each ``results.json`` whose robust best is not robust-feasible, ``robust.deliver`` runs that
best and the deterministic best on the run's own error model and delivery samples, in C
MuJoCo, and prints which of the two the run would now deliver.

    python benchmarks/delivery_check.py RUN_DIR [RUN_DIR ...] [--samples 256]

A run made before the check (no ``robust.delivery``) delivered the deterministic best.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="delivery_check.py", description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="robust run folders (each with results.json)")
    p.add_argument("--samples", type=int, default=256, help="delivery samples (default 256)")
    args = p.parse_args(argv)
    if args.samples < 1:
        p.error(f"--samples must be >= 1, got {args.samples}")
    from mjx_gait import results as res
    from mjx_gait import robust
    from mjx_gait.evaluator import make_evaluator

    for run in args.runs:
        doc = res.load_results(os.path.join(run, "results.json"))  # unreadable: _entry.run
        if doc.get("robust") is None:
            print(f"{run}: nothing to check (no robust stage)")
            continue
        cfg = dict(doc["config"], delivery_samples=args.samples)
        model = robust.error_model(cfg)
        ev = make_evaluator(engine="c", params=model.parameters())
        t0 = time.perf_counter()
        try:
            rec = robust.deliver(doc["deterministic"], doc["robust"], ev, cfg)
        finally:
            ev.close()
        if rec is None:
            print(
                f"{run}: nothing to check (robust best robust-feasible, or the deterministic "
                "design)"
            )
            continue
        print(f"{run} ({time.perf_counter() - t0:.0f} s):")
        print(robust.describe_delivery(rec))
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
