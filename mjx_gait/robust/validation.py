"""The validation of the final designs (docs/robust.md "The pipeline"): FOSM (Eq. 36,
MJX ``jax.jacfwd``) beside a Monte Carlo on fresh floors of ``VALIDATION_STREAM``, a
stream from which no optimizer stage, study or tuning run ever draws.
"""

from __future__ import annotations

import numpy as np

from mjx_gait.robust.defaults import VALIDATION_STREAM, error_model, floor_seed


def validate(designs: dict, evaluate, cfg: dict, mc_evaluate=None, *,
             stream: int = VALIDATION_STREAM) -> dict:  # fmt: skip
    """FOSM and Monte Carlo of each named design (common samples) → JSON-ready dict.

    FOSM runs on ``evaluate`` (it must give Jacobians: MJX), linearised at the error model's
    mean with its σ (Eq. 36 over every column); the Monte Carlo on ``mc_evaluate`` if given
    (e.g. ``make_evaluator(engine="c")``), else on ``evaluate``.  The ``cfg["mc_samples"]``
    samples are independent draws of the run's error model (``ErrorModel.random``; for
    ``paper``, the floors of ``uncertainty.sample_parameters``) from ``stream`` with seed
    ``cfg["mc_seed"]`` (the pipeline's validation stream; studies and tuning pass
    ``TUNING_STREAM``).  Beside them, on fresh samples of their own (``held_out``): the
    wider held-out model (every σ × ``cfg["held_out_scale"]``; 0: none) and, when the
    model has more than the floor, the floor alone (``floor_only``, the paper's
    comparison).  ``engine`` records the engine of each part; ``feasible_interval_95`` is
    the exact (Clopper–Pearson) 95 % interval."""
    from mjx_gait import uncertainty as unc

    model = error_model(cfg)
    names = list(designs)
    x = np.stack([np.asarray(designs[k], float) for k in names])
    mc_ev = mc_evaluate or evaluate
    # one design at a time: the same compiled shape as the robust SA's proposals
    out, jac = unc.values_and_jacobians_each(x, model.mean, evaluator=evaluate)
    fo = unc.fosm_from(out, jac, model.mean, model.std, evaluate.n_output_steps)
    fseed = floor_seed(stream, cfg["mc_seed"])
    mc = unc.sample_estimate(x, model.random(cfg["mc_samples"], fseed), evaluator=mc_ev,
                             chunk=unc.MC_CHUNK, method="monte-carlo")  # fmt: skip
    n_mc = int(np.asarray(mc.values.y_d).shape[1])  # samples per design
    result = {"samples": int(cfg["mc_samples"]), "seed": int(cfg["mc_seed"]),
              "floor_seed": fseed, "error_model": model.name,
              "engine": {"fosm": evaluate.engine, "monte_carlo": mc_ev.engine},
              "designs": {}}  # fmt: skip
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
        result["designs"][name] = {"outputs": rows, "fosm_n_s": int(fo.n_s[i]),
                                   **_mc_summary(mc, i, n_mc)}  # fmt: skip
    held = {}
    scale = float(cfg.get("held_out_scale", 0) or 0)
    others = []
    if scale > 0:
        others.append(("wider", model.widened(scale)))
    if not model.floor_only:
        others.append(("floor_only", model.floor_alone()))
    for j, (key, m) in enumerate(others, start=1):
        seed = floor_seed(stream, cfg["mc_seed"], j)
        est = unc.sample_estimate(x, m.random(cfg["mc_samples"], seed), evaluator=mc_ev,
                                  chunk=unc.MC_CHUNK, method="monte-carlo")  # fmt: skip
        held[key] = {"error_model": m.name, "samples": int(cfg["mc_samples"]), "floor_seed": seed,
                     "designs": {name: _mc_summary(est, i, n_mc)
                                 for i, name in enumerate(names)}}  # fmt: skip
    result["held_out"] = held
    result["notes"] = notes
    if "deterministic" in result["designs"] and "robust" in result["designs"]:
        a, b = result["designs"]["deterministic"], result["designs"]["robust"]
        result["robust_vs_deterministic"] = {
            "feasible_fraction_not_lower": b["feasible_fraction"] >= a["feasible_fraction"],
            "mc_3sigma_x_d_not_higher": b["mc_3sigma_x_d"] <= a["mc_3sigma_x_d"],
            "mc_3sigma_r_d_not_higher": b["mc_3sigma_r_d"] <= a["mc_3sigma_r_d"],
        }
    return result


def _mc_summary(mc, i: int, n: int) -> dict:
    """Design ``i`` of a Monte Carlo ``Estimate`` on ``n`` samples: feasible fraction and
    count with its exact 95 % interval, standing fraction, mean Y_d, 3σ of X_d and R_d."""
    from mjx_gait import uncertainty as unc

    k_ok = int(round(float(mc.feasible_fraction[i]) * n))
    lo, hi = unc.exact_interval(k_ok, n, 0.95)
    return {
        "feasible_fraction": round(float(mc.feasible_fraction[i]), 4),
        "feasible_count": k_ok,  # of n: the fraction above is rounded, this is exact
        "feasible_interval_95": [round(float(lo), 4), round(float(hi), 4)],  # exact
        "standing_fraction": round(float(np.asarray(mc.standing_fraction)[i]), 4),
        "mc_mean_y_d": _num(mc.mean.y_d[i]),
        "mc_3sigma_x_d": round(3 * float(mc.std.x_d[i]), 4),
        "mc_3sigma_r_d": round(3 * float(mc.std.r_d[i]), 4),
    }


def _num(v):
    v = float(v)
    return round(v, 4) if np.isfinite(v) else None
