"""How often each search method finds a walker: a many-seed study at equal MJX wall time.

    python benchmarks/search.py [--methods sa:1 chains:8 restarts:8 pt:8 cmaes:8]
        [--seeds 0 1 ... 19] [--budget-s S] [--mjx-cost 1=0.75,8=2.4] [--workers 2]
        [--out runs/search-study] [--reuse] [--json]

Every run starts from ``paper-initial`` on the nominal floor (friction 0.1,
restitution 0.1) with the search defaults (``search.DEFAULTS``), and succeeds
when it ends with a feasible walker with Y_d > 50 mm.

**Equal wall time, as a user of MJX pays for it.**  A batched MJX call of K
rollouts costs far less than K single rollouts on CPU, so methods are given the
same *MJX wall time*, not the same number of rollouts:

1. the MJX evaluator's time per call t(K) [s] is measured at the start, in a
   fresh process, for every batch width K the methods use (full 4.8 s rollouts,
   float32, all host devices; a batch of half hold-phase proposals around
   ``paper-initial`` — mostly fallers — and half blends of ``mjx-sa0``), or
   given with ``--mjx-cost``;
2. the budget is ``--budget-s`` (default: 500 × t(1), the evaluation time of
   today's single-chain SA over 500 iterations);
3. a method with K proposals per iteration runs ⌊budget / t(K)⌋ iterations.

The searches themselves run on the C engine (``make_evaluator(engine="c")``,
one thread per worker process, ``--workers`` processes, fallers stopped after
a 0.6 s probe: ``early_stop=True``, bit for bit the same values), which agrees with
MJX within 2 mm / 0.5 deg on the 16 designs x 4 floors of tests/test_engine_c.py
(chaotic gaits can drift further)
and is several times faster per rollout here; the C wall time of each run is
reported too.  Confirm the chosen default on MJX itself with ``python -m
mjx_gait.sa --seed S``.

Prints a line per run and a Markdown table per method: seeds that succeed,
median and worst best Y_d, median iteration and MJX-equivalent wall time of the
first feasible design; ``--json`` ends with one JSON line of every run.
``--reuse`` keeps runs already in ``--out`` with the same configuration.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

SUCCESS_Y_MM = 50.0  #: a run succeeds with a feasible walker beyond this Y_d [mm]

COST_SNIPPET = r"""
import json, sys, time
from mjx_gait import runtime
runtime.configure()
import jax, numpy as np
import mjx_gait as mg
ev = mg.make_evaluator()
rng = np.random.default_rng(0)
P = mg.PRESETS
out = {}
for k in [int(a) for a in sys.argv[1:]]:
    n_fall = max(1, k // 2)
    width = 0.5 * (mg.UPPER - mg.LOWER) * mg.FREE
    fall = P["paper-initial"] + width * rng.standard_normal((n_fall, 4, 5))
    walk = [P["mjx-sa0"] * (0.6 + 0.4 * rng.random()) for _ in range(k - n_fall)]
    d = np.clip(np.concatenate([fall, np.reshape(walk, (-1, 4, 5))]), mg.LOWER, mg.UPPER)
    jax.block_until_ready(ev(d, [0.1, 0.1]))  # compile
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(ev(d, [0.1, 0.1]))
        best = min(best, time.perf_counter() - t)
    out[k] = best
print(json.dumps(out))
"""


def measure_mjx_cost(ks) -> dict[int, float]:
    """t(K) [s per evaluator call] of the MJX evaluator, measured in a new process."""
    import subprocess

    r = subprocess.run([sys.executable, "-c", COST_SNIPPET, *map(str, ks)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return {int(k): v for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items()}


_WORKER = {}


def _run(job: dict) -> dict:
    """One search on the C engine (in a worker process)."""
    import numpy as np

    import mjx_gait as mg
    from mjx_gait import objective, search

    if "f" not in _WORKER:
        ev = mg.make_evaluator(engine="c", nthread=1, early_stop=True)
        _WORKER["f"] = objective.deterministic_objective(ev, env=(0.1, 0.1))
    cfg = dict(job["config"], replicas=job["k"])
    t = time.perf_counter()
    out = search.run(_WORKER["f"], mg.PRESETS["paper-initial"], method=job["method"],
                     iterations=job["iterations"], seed=job["seed"], config=cfg)  # fmt: skip
    wall = time.perf_counter() - t
    b = out["best"]
    y = b["outcome"]["y_d"] if b["feasible"] else None
    return dict(
        job,
        feasible=bool(b["feasible"]),
        best_y_d=y,
        success=bool(b["feasible"] and y is not None and y > SUCCESS_Y_MM),
        first_feasible_iteration=out["first_feasible_iteration"],
        rollouts=out["rollouts"],
        c_wall_s=round(wall, 2),
        best_design=np.asarray(b["design"]).tolist(),
    )


def _label(method: str, k: int) -> str:
    return method if method == "sa" else f"{method} (K = {k})"


def summarise(rows: list, cost: dict, budget: float) -> str:
    lines = [
        f"budget: {budget:.0f} s of MJX evaluation per run (t(1) = {cost[1]:.3f} s per call)",
        "",
        "| method | iterations | seeds with a walker (Y_d > 50 mm) | median best Y_d [mm] | "
        "worst best Y_d [mm] | median first feasible iteration | median MJX wall to first "
        "feasible [s] | mean C wall per run [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    order = []
    for r in rows:
        if (r["method"], r["k"]) not in order:
            order.append((r["method"], r["k"]))
    for method, k in order:
        rs = [r for r in rows if r["method"] == method and r["k"] == k]
        ys = [r["best_y_d"] if r["best_y_d"] is not None else float("-inf") for r in rs]
        firsts = [r["first_feasible_iteration"] for r in rs]
        firsts = [f for f in firsts if f is not None]
        med_first = statistics.median(firsts) if firsts else None
        worst = min(ys)

        def fmt(v):
            return "—" if v is None or v == float("-inf") else f"{v:.1f}"

        lines.append(
            f"| {_label(method, k)} | {rs[0]['iterations']} | "
            f"{sum(r['success'] for r in rs)}/{len(rs)} "
            f"| {fmt(statistics.median(ys))} | {fmt(worst)} | "
            f"{'—' if med_first is None else f'{med_first:.0f}'} | "
            f"{'—' if med_first is None else f'{(med_first + 1) * cost[k]:.0f}'} | "
            f"{statistics.mean(r['c_wall_s'] for r in rs):.0f} |"
        )
    lines.append("")
    lines.append(
        "(— : no feasible design; worst best Y_d is — when some seed found none. "
        "The MJX wall to the first feasible design is (iteration + 1) × t(K).)"
    )
    return "\n".join(lines)


def parse_methods(entries) -> list[tuple[str, int]]:
    """``METHOD[:K]`` entries → (method, K) pairs; an unknown method, a K that is not a
    whole number ≥ 1, or ``sa`` with K ≠ 1 is a ValueError (one line, exit 2)."""
    from mjx_gait import search

    out = []
    for m in entries:
        name, _, k = m.partition(":")
        if name not in search.METHODS:
            raise ValueError(f"--methods: unknown method {name!r} in {m!r}; "
                             f"methods: {', '.join(search.METHODS)}")  # fmt: skip
        try:
            k = int(k or 1)
        except ValueError:
            raise ValueError(f"--methods: K of {m!r} is not a whole number") from None
        if k < 1 or (name == "sa" and k != 1):
            raise ValueError(f"--methods: {m!r}: K must be >= 1 (1 for sa)")
        out.append((name, k))
    return out


def parse_cost(text: str) -> dict[int, float]:
    """``K=seconds,...`` → {K: seconds per MJX call}; malformed text is a ValueError."""
    try:
        cost = {int(a): float(b) for a, b in (kv.split("=") for kv in text.split(","))}
    except ValueError:
        raise ValueError(f"--mjx-cost: expected K=seconds,..., got {text!r}") from None
    if any(v <= 0 for v in cost.values()):
        raise ValueError(f"--mjx-cost: seconds must be > 0, got {text!r}")
    return cost


def _json_object(text: str) -> dict:
    try:
        out = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"--config is not JSON: {e}") from None
    if not isinstance(out, dict):
        raise ValueError(f"--config must be a JSON object, got {text!r}")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", nargs="+",
                   default=["sa:1", "chains:8", "restarts:8", "pt:8", "cmaes:8"],
                   help="METHOD:K entries (K proposals per iteration; 1 for sa)")  # fmt: skip
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(20)))
    p.add_argument("--budget-s", type=float, default=None,
                   help="MJX evaluation seconds per run (default 500 x t(1))")  # fmt: skip
    p.add_argument(
        "--mjx-cost",
        default=None,
        help="K=seconds,... per MJX call instead of measuring (e.g. 1=0.75,8=2.4)",
    )
    p.add_argument("--config", default="{}", help="JSON overrides of search.DEFAULTS")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="runs/search-study")
    p.add_argument("--reuse", action="store_true")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)

    methods = parse_methods(args.methods)  # refused before the MJX cost is measured
    extra = _json_object(args.config)
    ks = sorted({1} | {k for _, k in methods})
    if args.mjx_cost:
        cost = parse_cost(args.mjx_cost)
        missing = [k for k in ks if k not in cost]
        if missing:
            p.error(f"--mjx-cost lacks K = {missing}")
        print(f"MJX cost per call (given): {cost}", flush=True)
    else:
        cost = measure_mjx_cost(ks)
        print("MJX cost per call (measured, full 4.8 s rollouts): "
              + ", ".join(f"t({k}) = {cost[k]:.3f} s ({k / cost[k]:.2f} rollouts/s)" for k in ks),
              flush=True)  # fmt: skip
    budget = args.budget_s if args.budget_s is not None else 500 * cost[1]

    os.makedirs(args.out, exist_ok=True)
    jobs, rows = [], []
    for name, k in methods:
        iters = max(1, int(round(budget / cost[k], 6)))  # round first: 262.5 / 0.525 is 499.99...
        for seed in args.seeds:
            job = dict(method=name, k=k, seed=seed, iterations=iters, config=extra)
            path = os.path.join(args.out, f"{name}-k{k}-seed{seed}.json")
            if args.reuse and os.path.exists(path):
                old = json.load(open(path))
                if all(old.get(f) == job[f] for f in job):
                    rows.append(old)
                    continue
            jobs.append((job, path))
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for (_job, path), r in zip(jobs, pool.imap(_run, [j for j, _ in jobs]), strict=True):
            tmp = path + ".tmp"
            with open(tmp, "w") as fh:
                json.dump(r, fh)
            os.replace(tmp, path)
            rows.append(r)
            y = "—" if r["best_y_d"] is None else f"{r['best_y_d']:.1f}"
            print(f"{_label(r['method'], r['k'])} seed {r['seed']}: {r['iterations']} it, "
                  f"success={r['success']} best Y_d={y} mm, first feasible it "
                  f"{r['first_feasible_iteration']}, C wall {r['c_wall_s']:.0f} s "
                  f"[{time.perf_counter() - t0:.0f} s]", flush=True)  # fmt: skip
    key = {m: i for i, m in enumerate(methods)}
    rows.sort(key=lambda r: (key.get((r["method"], r["k"]), 99), r["seed"]))
    print()
    print(summarise(rows, cost, budget))
    if args.json:
        print(json.dumps({"mjx_cost_s": cost, "budget_s": budget,
                          "runs": [{k: v for k, v in r.items() if k != "best_design"}
                                   for r in rows]}))  # fmt: skip
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
