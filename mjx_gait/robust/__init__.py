"""The package's main job as a function: deterministic SA, then robust SA, then
Monte Carlo validation (paper Fig. 1; docs/annealing.md, docs/robust.md).

``pipeline(evaluate, start, config(...))`` runs the three stages and returns the
results document; the command ``python -m mjx_gait.robust`` (``mjx_gait.cli.robust``)
calls it and writes the files.  The stages:

1. The deterministic search from ``paper-initial`` on F = −Y_d + γP at the nominal
   floor (μ_1, μ_2) = (0.1, 0.1): by default ``restarts`` (16 SA chains in one batch
   for 103 iterations, the MJX wall time of the paper's 500 single-proposal SA
   iterations; ``method="sa"`` for the paper's; docs/annealing.md).
2. If it found a feasible design: robust SA (1200 iterations) from its best on
   F = −f + γP, f = μ_Yd − σ²_Yd (Eq. 28 with the variance penalised; preset
   ``paper-eq28`` adds it as printed), the 3σ constraints of docs/robust.md and h_1 at
   the nominal floor.  σ from FOSM: ``jax.jacfwd`` through every rollout.
3. Monte Carlo validation of both final designs with common samples
   u ~ N((0.1, 0.1), diag(0.01², 0.01²)): FOSM and MC μ/σ side by side for all
   four outputs, and the share of samples that meet every constraint.

The command writes ``DIR/results.json`` (sections ``deterministic``, ``robust``,
``validation``), ``DIR/run.json`` (wall times) and the tables as CSV
(``tab3.csv``, ``tab5.csv``, ``tab6.csv``, ``validation.csv``), each atomically,
then the paper's figures as PNG (``fig05_com.png`` ... ``fig17_knee_ankle.png``,
``fosm_vs_mc.png``; see ``mjx_gait.plots``; ``--no-figures`` skips them) and, with
``--video``, ``walk.mp4`` of the robust optimum (``mjx_gait.video``).
``--quick`` runs a short budget from the bundled ``mjx-sa0`` design (the
deterministic optimum of the default run) so that every stage runs in minutes.
Both SA stages checkpoint to ``DIR/checkpoint.npz``; ``--resume DIR`` continues.
"""

from __future__ import annotations

import io
import time

import numpy as np

from mjx_gait import results as res
from mjx_gait import search

DEFAULTS = {
    # deterministic stage: search.DEFAULTS' method (restarts, K = 16) for
    # search.default_iterations(method) iterations (103; 500 for --method sa, the paper's)
    "iterations": None,
    "robust_method": "sa",  # the robust stage: the paper's one-proposal SA (docs/robust.md)
    "robust_iterations": 1200,  # robust SA (paper §4.2)
    "mc_samples": 256,
    "mc_seed": 2024,  # seed of the Monte Carlo floor samples (common to both designs)
    "mean": [0.1, 0.1],  # U = (friction, restitution), nominal (--friction, --restitution)
    "sigma": [0.01, 0.01],  # σ_u (docs/model.md)
    "weights": "default",  # or "paper-eq28"
    "start": "paper-initial",
    # robust SA starts from a feasible optimum: a local search, not a new exploration
    "robust_t_start": 10.0,  # [objective units]
    "robust_t_end": 0.1,
    "robust_step_start": 0.1,  # fraction of each bound's width
    "robust_step_end": 0.01,
    "robust_explore_fraction": 0.0,
}
QUICK = {"iterations": 10, "robust_iterations": 10, "mc_samples": 16, "start": "mjx-sa0"}


# ---------------------------------------------------------------- objective


def robust_objective(evaluate, mean, sigma, weights="default", gamma: float = 1.0):
    """The robust F of designs (N, 4, 5) through FOSM (values and ``jax.jacfwd``
    Jacobians in one evaluator call) → ``search.Evaluation`` with μ and σ recorded."""
    from mjx_gait import objective as obj
    from mjx_gait import uncertainty as unc

    w = obj.ROBUST_PRESETS[weights] if isinstance(weights, str) else weights
    mean = np.asarray(mean, float)
    sigma = np.asarray(sigma, float)
    n = evaluate.n_output_steps

    def f(designs):
        out, jac = unc.values_and_jacobians(np.asarray(designs), mean, evaluator=evaluate)
        fo = unc.fosm_from(out, jac, mean, sigma, n)
        value = np.asarray(obj.robust_objective(fo.mean, fo.std, fo.n_s, w, gamma, n))
        ok = np.asarray(obj.robust_feasible(fo.mean, fo.std, fo.n_s, n, w.k_sigma))
        fields = {k: getattr(fo.mean, k) for k in unc.OUTPUTS}
        fields["n_s"] = fo.n_s
        fields.update({f"sigma_{k}": getattr(fo.std, k) for k in unc.OUTPUTS})
        return search.Evaluation(value, ok, fields)

    return f


def robust_config(cfg: dict) -> dict:
    """The SA schedule of the robust stage (``robust_*`` entries of ``cfg``)."""
    keys = ("t_start", "t_end", "step_start", "step_end", "explore_fraction")
    return dict(cfg, **{k: cfg[f"robust_{k}"] for k in keys})


# ---------------------------------------------------------------- validation


def validate(designs: dict, evaluate, cfg: dict, mc_evaluate=None) -> dict:
    """FOSM and Monte Carlo of each named design (common samples) → JSON-ready dict.

    FOSM runs on ``evaluate`` (MJX: ``jax.jacfwd``); the Monte Carlo on
    ``mc_evaluate`` if given (e.g. ``make_evaluator(engine="c")``), else on ``evaluate``."""
    import jax

    from mjx_gait import uncertainty as unc

    names = list(designs)
    x = np.stack([np.asarray(designs[k], float) for k in names])
    # one design at a time: the same compiled shape as the robust SA's proposals
    parts = [unc.values_and_jacobians(x[i : i + 1], cfg["mean"], evaluator=evaluate) for i in
             range(len(x))]  # fmt: skip
    out = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *[p[0] for p in parts])
    jac = np.concatenate([p[1] for p in parts])
    fo = unc.fosm_from(out, jac, cfg["mean"], cfg["sigma"], evaluate.n_output_steps)
    mc = unc.monte_carlo(
        x, cfg["mc_samples"], cfg["mean"], cfg["sigma"], cfg["mc_seed"],
        evaluator=mc_evaluate or evaluate,
    )  # fmt: skip
    out = {"samples": int(cfg["mc_samples"]), "seed": int(cfg["mc_seed"]), "designs": {}}
    notes = []
    for i, name in enumerate(names):
        rows = {}
        for k in unc.OUTPUTS:
            s_f, s_m = float(getattr(fo.std, k)[i]), float(getattr(mc.std, k)[i])
            ratio = s_m / s_f if np.isfinite(s_f) and s_f > 0 else None
            rows[k] = {
                "unit": unc.UNITS[k],
                "fosm_mean": _num(getattr(fo.mean, k)[i]),
                "fosm_std": _num(s_f),
                "mc_mean": _num(getattr(mc.mean, k)[i]),
                "mc_std": _num(s_m),
                "mc_over_fosm_std": None if ratio is None else round(ratio, 4),
            }
            if ratio is None:
                notes.append(f"{name}: FOSM σ of {k} is undefined (nominal rollout falls)")
            elif ratio > 2 or ratio < 0.5:
                notes.append(
                    f"{name}: MC and FOSM σ of {k} differ by more than 2x "
                    f"(MC {s_m:.3g} vs FOSM {s_f:.3g} {unc.UNITS[k]}, ratio {ratio:.2f})"
                )
        out["designs"][name] = {
            "outputs": rows,
            "fosm_n_s": int(fo.n_s[i]),
            "feasible_fraction": round(float(mc.feasible_fraction[i]), 4),
            "survived_fraction": round(float(mc.survived_fraction[i]), 4),
            "mc_3sigma_x_d": round(3 * float(mc.std.x_d[i]), 4),
            "mc_3sigma_r_d": round(3 * float(mc.std.r_d[i]), 4),
        }
    out["notes"] = notes
    if "deterministic" in out["designs"] and "robust" in out["designs"]:
        a, b = out["designs"]["deterministic"], out["designs"]["robust"]
        out["robust_vs_deterministic"] = {
            "feasible_fraction_not_lower": b["feasible_fraction"] >= a["feasible_fraction"],
            "mc_3sigma_x_d_not_higher": b["mc_3sigma_x_d"] <= a["mc_3sigma_x_d"],
            "mc_3sigma_r_d_not_higher": b["mc_3sigma_r_d"] <= a["mc_3sigma_r_d"],
        }
    return out


def _num(v):
    v = float(v)
    return round(v, 4) if np.isfinite(v) else None


# ---------------------------------------------------------------- tables


def _csv(header, rows) -> str:
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    for r in rows:
        buf.write(",".join("" if v is None else str(v) for v in r) + "\n")
    return buf.getvalue()


def tables(doc: dict) -> dict:
    """The CSV tables of a results document: name → text."""
    out = {}
    det = doc["deterministic"]["history"]
    out["tab3.csv"] = _csv(
        ["iteration", "y_d_mm", "x_d_mm", "r_d_deg", "z_h_mm", "n_s"],
        [[r["iteration"], r["y_d"], r["x_d"], r["r_d"], r["z_h"], r["n_s"]] for r in det],
    )
    rob = (doc.get("robust") or {}).get("history", [])
    out["tab5.csv"] = _csv(
        ["iteration", "mu_y_d_mm", "sigma_y_d_mm"],
        [[r["iteration"], r["y_d"], r["sigma_y_d"]] for r in rob],
    )
    out["tab6.csv"] = _csv(
        ["iteration", "mu_x_d_mm", "3sigma_x_d_mm", "mu_r_d_deg", "3sigma_r_d_deg"],
        [
            [r["iteration"], r["x_d"], _times3(r["sigma_x_d"]), r["r_d"], _times3(r["sigma_r_d"])]
            for r in rob
        ],
    )
    rows = []
    for name, d in doc["validation"]["designs"].items():
        for k, v in d["outputs"].items():
            rows.append(
                [name, k, v["unit"], v["fosm_mean"], v["fosm_std"], v["mc_mean"], v["mc_std"],
                 v["mc_over_fosm_std"], d["feasible_fraction"]]
            )  # fmt: skip
    out["validation.csv"] = _csv(
        ["design", "output", "unit", "fosm_mean", "fosm_std", "mc_mean", "mc_std",
         "mc_over_fosm_std", "mc_feasible_fraction"],
        rows,
    )  # fmt: skip
    return out


def _times3(v):
    return None if v is None else round(3 * v, 4)


def format_robust_history(history: list) -> str:
    lines = [
        "Robust feasible results (Tab. 5 and Tab. 6)",
        f"{'Run':>5} {'mu_Yd':>8} {'sig_Yd':>7} {'mu_Xd':>8} {'3sig_Xd':>8} {'mu_Rd':>7} "
        f"{'3sig_Rd':>8}",
    ]
    for r in history:
        lines.append(
            f"{r['iteration']:5d} {r['y_d']:8.1f} {r['sigma_y_d']:7.2f} {r['x_d']:8.1f} "
            f"{3 * r['sigma_x_d']:8.2f} {r['r_d']:7.2f} {3 * r['sigma_r_d']:8.2f}"
        )
    if not history:
        lines.append("  (no robust feasible design found)")
    return "\n".join(lines)


def format_validation(v: dict) -> str:
    lines = [
        f"Monte Carlo validation ({v['samples']} common floor samples, seed {v['seed']}) vs FOSM",
        f"{'design':14s} {'out':4s} {'unit':4s} {'FOSM mu':>9} {'FOSM sig':>9} {'MC mu':>9} "
        f"{'MC sig':>9} {'MC/FOSM':>8}",
    ]
    for name, d in v["designs"].items():
        for k, r in d["outputs"].items():
            ratio = r["mc_over_fosm_std"]
            lines.append(
                f"{name:14s} {k:4s} {r['unit']:4s} {_f(r['fosm_mean'])} {_f(r['fosm_std'])} "
                f"{_f(r['mc_mean'])} {_f(r['mc_std'])} "
                f"{'-' if ratio is None else f'{ratio:.2f}':>8}"
            )
        lines.append(
            f"{name:14s} MC feasible fraction {d['feasible_fraction']:.3f} "
            f"(standing {d['survived_fraction']:.3f}); MC 3sig X_d {d['mc_3sigma_x_d']:.2f} mm, "
            f"3sig R_d {d['mc_3sigma_r_d']:.2f} deg"
        )
    for n in v["notes"]:
        lines.append(f"NOTE: {n}")
    cmp = v.get("robust_vs_deterministic")
    if cmp:
        lines.append(
            "robust vs deterministic optimum: "
            + ", ".join(f"{k.replace('_', ' ')}: {'yes' if ok else 'NO'}" for k, ok in cmp.items())
        )
    return "\n".join(lines)


def _f(v):
    return f"{'-':>9}" if v is None else f"{v:9.3f}"


def pipeline(
    evaluate, start, cfg: dict, *, progress: bool = True, checkpoint_every: int = 25,
    saver=None, resume=None, echo=None, mc_evaluate=None,
) -> tuple[dict, dict]:  # fmt: skip
    """Deterministic SA, robust SA if it found a feasible design, then validation
    (paper Fig. 1) with ``evaluate``; returns (the results document, wall times [s]).

    ``cfg``: a full config (``config(...)``); ``start``: (4, 5) design [deg].
    ``saver(stage, det_doc)`` returns the ``checkpoint`` callable of ``search.run``
    for a stage; ``resume``: (checkpoint meta, snapshot) to continue; ``echo``: a
    callable given each stage's table as it comes (e.g. ``print``; None: silent).
    ``progress``: as ``search.run``'s.  ``mc_evaluate``: the evaluator of the Monte Carlo
    validation (default ``evaluate``; ``make_evaluator(engine="c")`` for C MuJoCo).
    The command writes the files; notebooks call this directly.
    """
    echo = echo or (lambda text: None)
    from mjx_gait.objective import deterministic_objective

    t0 = time.perf_counter()
    walls = {}
    meta0, snap0 = resume if resume else (None, None)
    det = meta0.get("deterministic") if meta0 else None

    def checkpoint(stage, det_doc=None):
        return None if saver is None else saver(stage, det_doc)

    common = dict(method=cfg["method"], progress=progress, checkpoint_every=checkpoint_every)
    if det is None:
        det = search.run(
            deterministic_objective(evaluate, cfg["mean"], cfg["gamma"]), start,
            iterations=cfg["iterations"], seed=cfg["seed"], config=cfg,
            label="deterministic " + cfg["method"].upper(),
            checkpoint=checkpoint("deterministic"), resume=snap0, **common,
        )  # fmt: skip
        snap0 = None
    walls["deterministic_s"] = round(time.perf_counter() - t0, 2)
    echo(search.format_history(det["history"]))
    rob = None
    if det["best"]["feasible"]:
        t1 = time.perf_counter()
        rob_obj = robust_objective(
            evaluate, cfg["mean"], cfg["sigma"], cfg["weights"], cfg["gamma"]
        )
        rob = search.run(
            rob_obj, np.asarray(det["best"]["design"]),
            iterations=cfg["robust_iterations"], seed=cfg["seed"] + 1,
            config=robust_config(cfg), label="robust " + cfg["robust_method"].upper(),
            checkpoint=checkpoint("robust", det), resume=snap0,
            **dict(common, method=cfg["robust_method"]),
        )  # fmt: skip
        walls["robust_s"] = round(time.perf_counter() - t1, 2)
        echo(format_robust_history(rob["history"]))
    else:
        echo("deterministic SA found no feasible design: robust stage skipped (paper Fig. 1)")
    doc = {
        "schema_version": res.SCHEMA_VERSION,
        "kind": "robust",
        "config": cfg,
        "seed": cfg["seed"],
        "versions": res.versions(),
        "start": {"design": res.design_list(start)},
        "deterministic": det,
        "robust": rob,
    }
    designs = {"deterministic": det["best"]["design"]}
    if rob is not None and rob["best"]["feasible"]:
        designs["robust"] = rob["best"]["design"]
    t2 = time.perf_counter()
    doc["validation"] = validate(designs, evaluate, cfg, mc_evaluate)
    walls["validation_s"] = round(time.perf_counter() - t2, 2)
    walls["wall_s"] = round(time.perf_counter() - t0, 2)
    return doc, walls


def final_best(doc: dict) -> dict:
    """The design a pipeline run delivers: the robust best if it is feasible, else
    the deterministic best (its ``best`` entry: design, outcome, feasible, ...)."""
    rob = doc.get("robust")
    if rob and rob["best"]["feasible"]:
        return rob["best"]
    return doc["deterministic"]["best"]


def config(quick: bool = False, **overrides) -> dict:
    """A full robust-run config: the CLI defaults (``--quick``'s budget if ``quick``)
    with ``overrides`` (iterations=, robust_iterations=, mc_samples=, start=, seed=,
    mean=, sigma=, weights=, method=, ...)."""
    cfg = dict(search.DEFAULTS, **DEFAULTS)
    if quick:
        cfg.update(QUICK)
    unknown = set(overrides) - set(cfg) - {"quick"}
    if unknown:
        raise ValueError(f"unknown robust config entries: {', '.join(sorted(unknown))}")
    cfg.update(overrides, quick=bool(quick))
    if "mean" in overrides:
        cfg["friction"], cfg["restitution"] = (float(v) for v in cfg["mean"])
    else:
        cfg["mean"] = [cfg["friction"], cfg["restitution"]]
    return search.resolve_iterations(cfg)


def summary(doc: dict, walls: dict) -> str:
    d = doc["deterministic"]["best"]
    o = d["outcome"]
    lines = [
        "Summary",
        f"  deterministic optimum: Y_d {o['y_d']:.1f} mm, X_d {o['x_d']:.1f} mm, "
        f"R_d {o['r_d']:.2f} deg, Z_h {o['z_h']:.1f} mm, N_s {o['n_s']}, "
        f"{'feasible' if d['feasible'] else 'NOT feasible'} "
        f"(first feasible at iteration {doc['deterministic']['first_feasible_iteration']})",
    ]
    rob = doc.get("robust")
    if rob:
        b = rob["best"]
        r = b["outcome"]
        lines.append(
            f"  robust optimum: mu_Yd {r['y_d']:.1f} mm (sigma {_s(r['sigma_y_d'])}), "
            f"mu_Xd {r['x_d']:.1f} mm (3 sigma {_s(r['sigma_x_d'], 3)}), "
            f"mu_Rd {r['r_d']:.2f} deg (3 sigma {_s(r['sigma_r_d'], 3)}), "
            f"{'feasible' if b['feasible'] else 'NOT feasible'}"
        )
    lines.append("  wall time: " + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in walls.items()))
    return "\n".join(lines)


def _s(v, k=1):
    return "inf" if v is None else f"{k * v:.2f}"
