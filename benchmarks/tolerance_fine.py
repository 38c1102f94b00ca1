"""A finer tolerance search than ``python -m mjx_gait.sensitivity``'s (2 rounds) for a few
groups of one design: the same common samples and grid, more rounds, so the first rounds
reproduce the command's brackets and the later ones narrow them.

    python benchmarks/tolerance_fine.py DESIGN OUT.json [--groups offset,all] [--target 0.9]
        [--rounds 4] [--uncertainty hobby]

C MuJoCo; each factor alone (the others at zero), ``all`` = every error at once
(``gsa.ALL``); each tolerance found is checked by a direct Monte Carlo on 256 fresh samples.
Used for docs/real-robot.md's table "for 0.90" (the offsets and ``all``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("design", help="a preset or a results file (its final best)")
    p.add_argument("out", help="JSON file to write")
    p.add_argument("--groups", default="offset,all", help="factors, columns or 'all'")
    p.add_argument("--target", type=float, default=0.9)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--uncertainty", default="hobby")
    args = p.parse_args(argv)

    from mjx_gait import errormodel as em
    from mjx_gait import gsa, runtime
    from mjx_gait import results as res

    runtime.configure()
    from mjx_gait.evaluator import make_evaluator

    model = em.load(args.uncertainty)
    design, source = res.read_design_from(args.design)
    evaluate = make_evaluator(engine="c", params=model.parameters())
    t0 = time.perf_counter()
    # the command's tolerance part (its n, seed, s_max, points and checks) with more rounds:
    # its two rounds are the first two here
    doc = gsa.analyse(evaluate, design, model, parts=("tolerance",), target=args.target,
                      rounds=args.rounds, tolerance_groups=args.groups.split(","),
                      echo=print)  # fmt: skip
    doc.update(design=source, wall_s=round(time.perf_counter() - t0, 1))
    res.write_json_atomic(args.out, doc)
    print(gsa.format_report(doc))
    print(f"{doc['rollouts']} rollouts in {doc['wall_s']:.0f} s; wrote {args.out}")
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
