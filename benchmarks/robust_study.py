"""The robust stage's settings under an error model, compared at an equal budget of
proposal-samples, with each run's wall time beside it (issue 25, item 3): the search method
and its width K, and the number of samples P per proposal.

    python benchmarks/robust_study.py --start RUN_DIR [--start RUN_DIR ...]
        [--config NAME=METHOD:K:P[:KEY=VALUE,...] ...] [--proposals 100]
        [--uncertainty hobby] [--target 0.9] [--bands none] [--chance-weight 1000]
        [--start-pick best|incumbents] [--seeds 1,2,3] [--samples 256]
        [--out runs/robust-study] [--json]

Every run starts from the deterministic optimum of a robust run folder (``deterministic.best``
of its ``results.json``, so the study needs no deterministic stage) and runs only the robust
stage (``search.run`` on ``robust.stage_objective``, the sample estimator) in C MuJoCo, with
the robust seed of that folder's run, or each of ``--seeds`` in turn (``--start-pick
incumbents``: from the deterministic incumbent that ``robust.robust_start`` picks, at the cost
of up to 8 further proposals).  A
config ``NAME=METHOD:K:P`` is a search method
(``sa``: one proposal an iteration; a batch method: K proposals an iteration) on P samples
per proposal, with optional robust-config entries (``move_prob=0.25``, ``chance_weight=1000``,
...); its iterations are ``--proposals`` × 32 / (K × P), so every config is handed
the same number of proposal-samples, and its wall time is measured and printed beside the
result (a screened proposal costs fewer rollouts, so walls differ somewhat; compare
them).  The best design of each run (``best``, robust-feasible or not, and the last
robust-feasible design in its history when the best is not) is then simulated on
``--samples`` pseudo-random samples of the error model from the tuning stream
(``robust.TUNING_STREAM``): a stream that neither the optimizer nor the pipeline's
validation draws from, so the choice made from this table is never validated on its own
samples.  Prints a Markdown table and writes ``study.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from mjx_gait.robust.defaults import ROBUST_STARTS  # noqa: E402  (numpy only: no JAX)

DEFAULT_CONFIGS = ("sa-P32=sa:1:32", "restarts-K4-P32=restarts:4:32", "sa-P64=sa:1:64")
MC_SEED = 2026  #: mc seed of the study's samples, in the tuning stream


def _parse_config(spec: str):
    """NAME=METHOD:K:P[:KEY=VALUE,...]: the further entries override the robust config
    (e.g. ``move_prob=0.25``, ``chance_weight=1000``, ``robust_step_end=0.01``).  A malformed
    one is a ValueError: one line and exit 2 (``_entry.run``)."""
    name, _, rest = spec.partition("=")
    parts = rest.split(":")
    if not name or len(parts) not in (3, 4):
        raise ValueError(f"--config must be NAME=METHOD:K:P[:KEY=VALUE,...], got {spec!r}")
    extra = {}
    for item in filter(None, (parts[3] if len(parts) == 4 else "").split(",")):
        key, _, value = item.partition("=")
        try:  # a whole number stays one (screen=32, reselect=8), the record says 32, not 32.0
            extra[key] = int(value)
        except ValueError:
            try:
                extra[key] = float(value)
            except ValueError:
                raise ValueError(f"{key}={value!r} in --config is not a number") from None
    try:
        k, n_floors = int(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"--config {spec!r}: K and P must be whole numbers") from None
    return name, parts[0], k, n_floors, extra


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--start",
        action="append",
        required=True,
        help="a robust run folder whose deterministic best is the start",
    )
    p.add_argument(
        "--config", action="append", default=None, help="NAME=METHOD:K:P[:KEY=VALUE,...]"
    )
    p.add_argument(
        "--proposals",
        type=int,
        default=100,
        help="budget: proposals of 32 samples each (equal for every config)",
    )
    p.add_argument("--uncertainty", default="hobby")
    p.add_argument("--target", type=float, default=0.9)
    p.add_argument("--confidence", type=float, default=0.9)
    p.add_argument("--bands", default="none")
    p.add_argument("--chance-weight", type=float, default=1000.0)
    p.add_argument("--samples", type=int, default=256)
    p.add_argument(
        "--start-pick",
        choices=ROBUST_STARTS,
        default="best",
        help="the robust stage's start: best (the deterministic best) or incumbents "
        "(robust.robust_start: the deterministic incumbent of least robust F)",
    )
    p.add_argument(
        "--seeds",
        default=None,
        help="comma-separated robust seeds, each run from every start with every "
        "config (default: each start folder's own seed)",
    )
    p.add_argument("--out", default="runs/robust-study")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    configs = [_parse_config(s) for s in (args.config or DEFAULT_CONFIGS)]
    try:
        seeds = None if args.seeds is None else [int(v) for v in args.seeds.split(",")]
    except ValueError:
        raise ValueError(f"--seeds must be integers separated by commas, got "
                         f"{args.seeds!r}") from None  # fmt: skip

    import numpy as np

    from mjx_gait import errormodel as em
    from mjx_gait import results as res
    from mjx_gait import robust, search
    from mjx_gait import uncertainty as unc
    from mjx_gait.evaluator import make_evaluator
    from mjx_gait.robust.objectives import stage_objective
    from mjx_gait.robust.stages import robust_start

    def study_config(seed, method, k, n_floors, extra):
        """The robust config of one study run: ``robust.config`` of the study's settings,
        ``extra`` (a --config's KEY=VALUE entries) winning."""
        settings = dict(
            seed=seed, uncertainty=args.uncertainty, robust_method=method, replicas=k,
            floors=n_floors, screen=min(8, n_floors),
            robust_iterations=max(1, round(args.proposals * 32 / (k * n_floors))),
            target=args.target, confidence=args.confidence, bands=args.bands,
            chance_weight=args.chance_weight, engine="c",
            # the study's baseline, not ROBOT_DEFAULTS': no speed floor, the count
            min_y_d=0.0, chance_softness=0.0,
        )  # fmt: skip
        return robust.config(**{**settings, **extra})

    for name, method, k, n_floors, extra in configs:  # every config checked before any run
        try:
            study_config(0, method, k, n_floors, extra)
        except (ValueError, TypeError) as exc:  # one line, exit 2 (_entry.run)
            raise ValueError(f"--config {name}: {exc}") from None

    model = em.load(args.uncertainty)
    ev = make_evaluator(engine="c", params=model.parameters())
    samples = model.random(args.samples, robust.floor_seed(robust.TUNING_STREAM, MC_SEED))
    rows = []
    for run in args.start:
        doc = res.load_results(os.path.join(run, "results.json"))
        for seed, (name, method, k, n_floors, extra) in (
            (sd, c) for sd in (seeds or [int(doc["config"]["seed"])]) for c in configs
        ):
            cfg = study_config(seed, method, k, n_floors, extra)
            iterations = cfg["robust_iterations"]
            t0 = time.perf_counter()
            objective = stage_objective(ev, cfg)
            first, picked = robust_start(objective, doc["deterministic"], args.start_pick)
            rob = search.run(
                objective, first, method=method, iterations=iterations,
                seed=seed + 1, config=robust.robust_config(cfg), progress=False,
            )  # fmt: skip
            wall = time.perf_counter() - t0
            found = robust.history_designs(rob)
            picks = {"best": (rob["best"]["design"], bool(rob["best"]["feasible"]))}
            if found and not rob["best"]["feasible"]:
                picks["last robust-feasible"] = (found[-1]["design"], True)
            for pick, (design, own) in picks.items():
                est = unc.sample_estimate(np.asarray(design, float)[None], samples,
                                          evaluator=ev, chunk=256)  # fmt: skip
                kf = int(round(float(est.feasible_fraction[0]) * args.samples))
                lo, hi = unc.exact_interval(kf, args.samples, 0.95)
                rows.append({
                    "start": run, "seed": seed, "config": name, "method": method, "K": k,
                    "P": n_floors, "iterations": iterations, "wall_s": round(wall, 1),
                    "overrides": extra,
                    "start_pick": args.start_pick, "start_iteration": picked["iteration"],
                    "pick": pick, "robust_feasible_own": own,
                    "design": np.asarray(design, float).round(6).tolist(),
                    "feasible_fraction": kf / args.samples, "interval_95": [float(lo), float(hi)],
                    "standing_fraction": float(est.standing_fraction[0]),
                    "mean_y_d": float(est.mean.y_d[0]),
                })  # fmt: skip
                r = rows[-1]
                print(
                    f"| {os.path.basename(run.rstrip('/'))} | {seed} | {name} | {iterations} | "
                    f"{r['wall_s']:.0f} s | {pick} | {'yes' if own else 'no'} | "
                    f"{r['feasible_fraction']:.3f} [{lo:.3f}, {hi:.3f}] | "
                    f"{r['standing_fraction']:.3f} | {r['mean_y_d']:.1f} mm |",
                    flush=True,
                )
    ev.close()
    out = {"kind": "robust-study", "error_model": model.to_dict(), "samples": args.samples,
           "stream": robust.TUNING_STREAM, "mc_seed": MC_SEED, "proposals": args.proposals,
           "target": args.target, "confidence": args.confidence, "bands": args.bands,
           "chance_weight": args.chance_weight, "rows": rows}  # fmt: skip
    os.makedirs(args.out, exist_ok=True)
    res.write_json_atomic(os.path.join(args.out, "study.json"), out)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
