"""SA against parallel tempering at an equal number of rollouts, over several seeds.

    python benchmarks/sa_vs_pt.py [--seeds 0 1 2] [--rollouts 500] [--replicas 8]
                                  [--out runs/bench] [--reuse]

Each run is the CLI a user runs (``python -m mjx_gait.sa``), from
``paper-initial`` on the nominal floor: SA for N iterations (one rollout each),
PT with K replicas for N // K iterations (K rollouts each, one batched call).
Prints one row per run and a summary table (success rate, best feasible Y_d,
wall time) in Markdown; ``--reuse`` keeps runs whose results.json already
exists with the same configuration.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from mjx_gait import search


def run_one(method, seed, iterations, replicas, out, reuse):
    path = os.path.join(out, "results.json")
    if reuse and os.path.exists(path):
        doc = json.load(open(path))
        want = dict(search.DEFAULTS, iterations=iterations, method=method, seed=seed)
        if method == "pt":
            want["replicas"] = replicas
        cfg = doc["config"]
        if all(cfg.get(k) == v for k, v in want.items() if k != "replicas" or method == "pt"):
            return doc, json.load(open(os.path.join(out, "run.json")))
    cmd = [sys.executable, "-m", "mjx_gait.sa", "--no-progress", "--method", method,
           "--seed", str(seed), "--iterations", str(iterations), "--replicas", str(replicas),
           "--out", out]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.load(open(path)), json.load(open(os.path.join(out, "run.json")))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--rollouts", type=int, default=500, help="rollout budget per run")
    p.add_argument("--replicas", type=int, default=8)
    p.add_argument("--out", default="runs/bench")
    p.add_argument("--reuse", action="store_true")
    args = p.parse_args(argv)
    rows = []
    for method in ("sa", "pt"):
        iters = args.rollouts if method == "sa" else args.rollouts // args.replicas
        for seed in args.seeds:
            out = os.path.join(args.out, f"{method}-seed{seed}")
            doc, info = run_one(method, seed, iters, args.replicas, out, args.reuse)
            b = doc["best"]
            rows.append({
                "method": method, "seed": seed, "rollouts": doc["rollouts"],
                "feasible": b["feasible"], "y_d": b["outcome"]["y_d"],
                "first": doc["first_feasible_iteration"], "wall_s": info["wall_s"],
            })  # fmt: skip
            r = rows[-1]
            print(
                f"{method} seed {seed}: feasible={r['feasible']} best Y_d={r['y_d']:.1f} mm "
                f"first feasible iteration={r['first']} rollouts={r['rollouts']} "
                f"wall={r['wall_s']:.0f} s",
                flush=True,
            )
    print()
    print("| method | rollouts/run | success | best feasible Y_d [mm] (per seed) | mean wall [s] |")
    print("|---|---|---|---|---|")
    for method in ("sa", "pt"):
        rs = [r for r in rows if r["method"] == method]
        ok = [r for r in rs if r["feasible"]]
        yd = ", ".join(f"{r['y_d']:.1f}" if r["feasible"] else "—" for r in rs)
        wall = sum(r["wall_s"] for r in rs) / len(rs)
        label = "SA" if method == "sa" else f"PT (K = {args.replicas})"
        print(f"| {label} | {rs[0]['rollouts']} | {len(ok)}/{len(rs)} | {yd} | {wall:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
