"""The Y_d-versus-reliability front under an error model: the robust best of each run
(``python -m mjx_gait.robust --uncertainty hobby --target T ...``), robust-feasible or not,
validated on fresh samples that no run saw, beside the floor-robust design it started from.

    python benchmarks/front.py RUN_DIR [RUN_DIR ...] [--design NAME=FILE ...]
        [--uncertainty hobby] [--samples 1024] [--out runs/front] [--json]
        [--add-to FRONT_JSON]

For every run folder: its ``results.json``'s robust best (``robust.best``, whatever its
feasibility on the run's own samples) and its target.  Each design is then simulated in C
MuJoCo on ``--samples`` independent samples of the error model (``ErrorModel.random``) and of
its floor alone, drawn from the pipeline's validation stream (``robust.VALIDATION_STREAM``,
mc seed 2025: the runs' own validation used 2024) — a stream no optimizer stage, study or
tuning draws from.  Prints a Markdown table (feasible fraction with its exact 95 % interval,
standing fraction, mean Y_d, 3σ of X_d and R_d) and writes it as ``front.md``, with
``front.json`` and ``front.png`` (mean Y_d against the feasible fraction, with the intervals),
into ``--out``.

``--add-to FRONT_JSON``: a front measured before (its ``front.json``) whose rows are kept as
they are and drawn with the new ones; only the new designs are simulated.  Its error model,
sample count and mc seed must be the run's (the same samples), else it is refused.  With no
new design it simulates nothing and only redraws the table, ``front.json`` and the figure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

MC_SEED = 2025  #: mc seed of the front's validation samples (the runs' own: 2024)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", help="robust run folders (each with results.json)")
    p.add_argument(
        "--design",
        action="append",
        default=[],
        help="NAME=FILE: a further design (a preset or results file's final best)",
    )
    p.add_argument("--uncertainty", default="hobby")
    p.add_argument("--samples", type=int, default=1024)
    p.add_argument("--out", default="runs/front")
    p.add_argument("--json", action="store_true")
    p.add_argument("--add-to", default=None, help="front.json of earlier rows to keep")
    args = p.parse_args(argv)

    import numpy as np

    from mjx_gait import errormodel as em
    from mjx_gait import results as res
    from mjx_gait import robust
    from mjx_gait import uncertainty as unc
    from mjx_gait.evaluator import make_evaluator

    model = em.load(args.uncertainty)
    floor = model.floor_alone()
    designs = {}
    for spec in args.design:
        name, _, path = spec.partition("=")
        designs[name] = {"design": res.read_design_from(path)[0].tolist(), "target": None,
                         "source": path}  # fmt: skip
    for run in args.runs:
        doc = res.load_results(os.path.join(run, "results.json"))
        rob = doc.get("robust") or {}
        if not rob:
            print(f"{run}: no robust stage, skipped", file=sys.stderr)
            continue
        b = rob["best"]
        name = os.path.basename(run.rstrip("/"))
        designs[name] = {
            "design": b["design"], "target": rob.get("target"), "source": run,
            "robust_feasible": bool(b["feasible"]), "iteration": b["iteration"],
            "own": {k: b["outcome"].get(k) for k in ("y_d", "feasible_fraction", "floors")},
        }  # fmt: skip
        rows = robust.history_designs(rob)
        if rows and not b["feasible"]:  # robust-feasible once, dropped at a renewal later
            r = rows[-1]
            designs[f"{name}, it. {r['iteration']}"] = {
                "design": r["design"], "target": rob.get("target"), "source": run,
                "robust_feasible": True, "iteration": r["iteration"],
                "own": {k: r.get(k) for k in ("y_d", "feasible_fraction", "floors")},
            }  # fmt: skip
    seed = robust.floor_seed(robust.VALIDATION_STREAM, MC_SEED)
    out, kept = {}, {}
    if args.add_to:
        with open(args.add_to) as fh:
            old = json.load(fh)
        same = (old.get("error_model") == model.to_dict(), old.get("samples") == args.samples,
                old.get("mc_seed") == MC_SEED, old.get("floor_seed") == seed)  # fmt: skip
        if not all(same):
            print(f"front.py: {args.add_to} was measured on other samples (error model, "
                  "--samples or mc seed differ)", file=sys.stderr)  # fmt: skip
            return 2
        kept = {k: v for k, v in old["designs"].items() if k not in designs}
        out = {k: old["validation"][k] for k in kept}
    if not designs and not kept:
        print("front.py: no design to simulate", file=sys.stderr)
        return 2
    # with --add-to and no new design: the table, front.json and the figure are redrawn only
    x = np.stack([np.asarray(d["design"], float) for d in designs.values()]) if designs else None
    ev = make_evaluator(engine="c", params=model.parameters()) if designs else None
    parts = (("hobby", model, seed), ("floor_only", floor, seed + 1)) if designs else ()
    for key, m, s in parts:
        est = unc.sample_estimate(x, m.random(args.samples, s), evaluator=ev, chunk=256)
        for i, name in enumerate(designs):
            k = int(round(float(est.feasible_fraction[i]) * args.samples))
            lo, hi = unc.exact_interval(k, args.samples, 0.95)
            out.setdefault(name, {})[key] = {
                "feasible_fraction": k / args.samples, "interval_95": [float(lo), float(hi)],
                "standing_fraction": float(est.standing_fraction[i]),
                "mean_y_d": float(est.mean.y_d[i]), "3sigma_x_d": float(3 * est.std.x_d[i]),
                "3sigma_r_d": float(3 * est.std.r_d[i]),
            }  # fmt: skip
    if ev is not None:
        ev.close()
    designs = {**kept, **designs}
    table = [
        f"| design | target | robust-feasible on its own samples | {model.name}: feasible [95 %] "
        "| standing | mean Y_d | 3σ X_d | 3σ R_d | floor only: feasible | mean Y_d |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, d in designs.items():
        h, f = out[name]["hobby"], out[name]["floor_only"]
        own = d.get("own")
        own_text = "—" if own is None else (
            f"{'yes' if d['robust_feasible'] else 'no'} ({own['feasible_fraction']:.2f} of "
            f"{own['floors']}, it. {d['iteration']})")  # fmt: skip
        table.append(
            f"| {name} | {d['target'] or '—'} | {own_text} | {h['feasible_fraction']:.3f} "
            f"[{h['interval_95'][0]:.3f}, {h['interval_95'][1]:.3f}] | "
            f"{h['standing_fraction']:.3f} | {h['mean_y_d']:.1f} mm | {h['3sigma_x_d']:.1f} mm | "
            f"{h['3sigma_r_d']:.1f}° | {f['feasible_fraction']:.3f} | {f['mean_y_d']:.1f} mm |"
        )
    doc = {"kind": "front", "error_model": model.to_dict(), "samples": args.samples,
           "mc_seed": MC_SEED, "floor_seed": seed, "designs": designs,
           "validation": out}  # fmt: skip
    print("\n".join(table))
    os.makedirs(args.out, exist_ok=True)
    res.write_json_atomic(os.path.join(args.out, "front.json"), doc)
    res.write_text_atomic(os.path.join(args.out, "front.md"), "\n".join(table) + "\n")
    _figure(out, designs, model.name, os.path.join(args.out, "front.png"))
    if args.json:
        print(json.dumps(doc))
    return 0


def _figure(out, designs, name, path):
    import matplotlib
    from matplotlib.figure import Figure

    from mjx_gait import plots

    n = len(designs)
    ncol = 1 if n <= 18 else 2  # the legend beside the axes, every entry readable
    fig = Figure(figsize=(7.5 + 2.6 * (ncol - 1), max(4.6, 0.6 + 0.16 * -(-n // ncol))),
                 layout="constrained")  # fmt: skip
    ax = fig.subplots()
    colors = matplotlib.colormaps["tab20"].colors  # one colour a design, up to 20
    for i, (label, d) in enumerate(designs.items()):
        h = out[label]["hobby"]
        lo, hi = h["interval_95"]
        fr = h["feasible_fraction"]
        # squares: designs given by --design (no target); circles, then triangles and
        # diamonds once the 20 colours repeat: the robust runs
        fmt = "o^D"[(i // len(colors)) % 3] if d["target"] else "s"
        ax.errorbar([fr], [h["mean_y_d"]], xerr=[[fr - lo], [hi - fr]],
                    fmt=fmt, capsize=3, color=colors[i % len(colors)],
                    label=f"{label} (target {d['target']})" if d["target"] else label)  # fmt: skip
    ax.axvline(0.9, color="0.6", ls=":", lw=1)
    ax.axhline(100.0, color="0.6", ls=":", lw=1)
    ax.set_xlabel(f"feasible fraction on fresh {name} samples (exact 95 % interval)")
    ax.set_ylabel("mean Y_d [mm]")
    ax.set_xlim(0, 1)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), ncol=ncol)
    ax.set_title(f"Y_d versus reliability under {name}")
    plots.save_figure(fig, path)


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
