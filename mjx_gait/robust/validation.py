"""The validation of the final designs (docs/robust.md "The pipeline"): FOSM (Eq. 36,
MJX ``jax.jacfwd``) beside a Monte Carlo on fresh floors of ``VALIDATION_STREAM``, a
stream from which no optimizer stage, study or tuning run ever draws.
"""

from __future__ import annotations

import numpy as np

from mjx_gait.robust.defaults import VALIDATION_STREAM, floor_seed


def validate(designs: dict, evaluate, cfg: dict, mc_evaluate=None, *,
             stream: int = VALIDATION_STREAM) -> dict:  # fmt: skip
    """FOSM and Monte Carlo of each named design (common samples) → JSON-ready dict.

    FOSM runs on ``evaluate`` (it must give Jacobians: MJX); the Monte Carlo on
    ``mc_evaluate`` if given (e.g. ``make_evaluator(engine="c")``), else on ``evaluate``.
    The ``cfg["mc_samples"]`` floors come from ``stream`` with seed ``cfg["mc_seed"]``
    (the pipeline's validation stream; studies and tuning pass ``TUNING_STREAM``).
    ``engine`` records the engine of each part; ``feasible_interval_95`` is the exact
    (Clopper–Pearson) 95 % interval."""
    from mjx_gait import uncertainty as unc

    names = list(designs)
    x = np.stack([np.asarray(designs[k], float) for k in names])
    mc_ev = mc_evaluate or evaluate
    # one design at a time: the same compiled shape as the robust SA's proposals
    out, jac = unc.values_and_jacobians_each(x, cfg["mean"], evaluator=evaluate)
    fo = unc.fosm_from(out, jac, cfg["mean"], cfg["sigma"], evaluate.n_output_steps)
    fseed = floor_seed(stream, cfg["mc_seed"])
    mc = unc.monte_carlo(
        x, cfg["mc_samples"], cfg["mean"], cfg["sigma"], fseed, evaluator=mc_ev,
    )  # fmt: skip
    standing = np.asarray(mc.standing_fraction)
    n_mc = int(np.asarray(mc.values.y_d).shape[1])  # floors per design
    result = {"samples": int(cfg["mc_samples"]), "seed": int(cfg["mc_seed"]),
              "floor_seed": fseed, "engine": {"fosm": evaluate.engine,
                                              "monte_carlo": mc_ev.engine},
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
        k_ok = int(round(float(mc.feasible_fraction[i]) * n_mc))
        lo, hi = unc.exact_interval(k_ok, n_mc, 0.95)
        result["designs"][name] = {
            "outputs": rows,
            "fosm_n_s": int(fo.n_s[i]),
            "feasible_fraction": round(float(mc.feasible_fraction[i]), 4),
            "feasible_interval_95": [round(float(lo), 4), round(float(hi), 4)],  # exact
            "standing_fraction": round(float(standing[i]), 4),
            "mc_3sigma_x_d": round(3 * float(mc.std.x_d[i]), 4),
            "mc_3sigma_r_d": round(3 * float(mc.std.r_d[i]), 4),
        }
    result["notes"] = notes
    if "deterministic" in result["designs"] and "robust" in result["designs"]:
        a, b = result["designs"]["deterministic"], result["designs"]["robust"]
        result["robust_vs_deterministic"] = {
            "feasible_fraction_not_lower": b["feasible_fraction"] >= a["feasible_fraction"],
            "mc_3sigma_x_d_not_higher": b["mc_3sigma_x_d"] <= a["mc_3sigma_x_d"],
            "mc_3sigma_r_d_not_higher": b["mc_3sigma_r_d"] <= a["mc_3sigma_r_d"],
        }
    return result


def _num(v):
    v = float(v)
    return round(v, 4) if np.isfinite(v) else None
