"""The robust run's reports: the CSV tables of a results document (Tabs. 3, 5, 6 and
the validation), the printed tables (``format_robust_history``, ``format_validation``)
and the closing ``summary``.  JAX-free.
"""

from __future__ import annotations

import io

from mjx_gait import results as res
from mjx_gait.tables import ROBUST_COLUMNS, format_table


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
    """Tabs. 5 and 6: the robust stage's feasible-improvement rows (``tables.format_table``)."""
    return format_table("Robust feasible results (Tab. 5 and Tab. 6)", ROBUST_COLUMNS, history,
                        empty="(no robust feasible design found)")  # fmt: skip


def _standing(d: dict) -> float:
    """A validated design's standing fraction; results written before the estimators were
    one family called it ``survived_fraction`` (docs/robust-sample-seed1, docs/robust-seed0)."""
    return d["standing_fraction"] if "standing_fraction" in d else d["survived_fraction"]


def format_validation(v: dict) -> str:
    lines = [
        f"Monte Carlo validation ({v['samples']} fresh common samples of "
        f"{v.get('error_model', 'the floor')}, seed {v['seed']}) vs FOSM; "
        "feasible fraction with its exact 95 % interval",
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
            f"{_interval(d.get('feasible_interval_95'))}"
            f"(standing {_standing(d):.3f}); MC 3sig X_d {d['mc_3sigma_x_d']:.2f} mm, "
            f"3sig R_d {d['mc_3sigma_r_d']:.2f} deg"
        )
    for key, h in (v.get("held_out") or {}).items():
        lines.append(f"held out ({key.replace('_', ' ')}: {h['error_model']}, {h['samples']} fresh "
                     "samples):")  # fmt: skip
        for name, d in h["designs"].items():
            lines.append(
                f"  {name:14s} feasible {d['feasible_fraction']:.3f} "
                f"{_interval(d['feasible_interval_95'])}(standing {d['standing_fraction']:.3f}); "
                f"mean Y_d {_f(d['mc_mean_y_d']).strip()} mm, 3sig X_d {d['mc_3sigma_x_d']:.2f} "
                f"mm, 3sig R_d {d['mc_3sigma_r_d']:.2f} deg"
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


def _interval(iv) -> str:
    """``[lo, hi] `` of a 95 % interval; empty for documents written before it was recorded."""
    return "" if not iv else f"[{iv[0]:.3f}, {iv[1]:.3f}] "


def _f(v):
    return f"{'-':>9}" if v is None else f"{v:9.3f}"


def describe_member(member: dict) -> str:
    """A portfolio member (``robust.portfolio_members``) in words, e.g. ``best, 3sigma bands,
    w_c 100`` (records written before members carried their chance weight: without it)."""
    bands = "no bands" if member["bands"] == "none" else f"{member['bands']} bands"
    weight = f", w_c {member['chance_weight']:g}" if "chance_weight" in member else ""
    return f"{member['robust_start']}, {bands}{weight}"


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
        port = rob.get("portfolio")
        if port:
            m = port["members"][port["chosen"]]
            lines.append(
                f"  kept from robust stage {port['chosen'] + 1} of "
                f"{len(port['members'])} ({describe_member(m)}; the portfolio)"
            )
        if not b["feasible"]:
            lines.append("  delivered design: " + res.delivered(doc["deterministic"], rob)[1])
    engines = stage_engines(doc)
    if engines:
        lines.append("  engines: " + ", ".join(f"{k} {v}" for k, v in engines.items()))
    lines.append("  wall time: " + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in walls.items()))
    return "\n".join(lines)


def delivered_validation(doc: dict) -> tuple[str, dict] | None:
    """The validation's figures of the design the run delivers (``res.final_best``): (its
    name among ``res.validated_designs``: "robust", "robust_best" or "deterministic"; that
    entry), or None where the run has no robust stage or no validation."""
    designs = (doc.get("validation") or {}).get("designs") or {}
    if not doc.get("robust") or not designs:
        return None
    design = res.final_best(doc)["design"]
    # the robust entry first: where both are the same design, its name says what was kept
    for name, d in reversed(res.validated_designs(doc).items()):
        if d == design and name in designs:
            return name, designs[name]
    return None


def target_verdict(doc: dict) -> tuple[bool, str] | None:
    """Whether the delivered design meets the run's chance target on the validation's fresh
    samples, the judge the optimizer never saw: (met, the sentence that says so), or None
    (no robust stage, no validation, or FOSM, which has no chance target).

    Met means the one-sided exact (Clopper–Pearson) lower bound of its feasible fraction at
    the run's ``confidence`` reaches ``target``, and its mean Y_d reaches the speed floor
    (``min_y_d``, where one was set).  This can differ from the robust stage's own verdict
    (``robust.best.feasible``) both ways: the stage judges on its last P samples."""
    cfg = doc["config"]
    got = delivered_validation(doc)
    if (got is None or cfg.get("estimator") == "fosm" or cfg.get("confidence") is None
            or "feasible_fraction" not in got[1]):  # fmt: skip
        return None
    from mjx_gait import uncertainty as unc  # scipy's beta; JAX is loaded by then

    name, v = got
    n = int(doc["validation"]["samples"])
    # the exact count; results files before it store only the fraction, to 4 decimals,
    # from which the count is exact below n = 10000 (an error of at most 0.00005 × n < 0.5)
    k = int(v.get("feasible_count", round(v["feasible_fraction"] * n)))
    conf, target = float(cfg["confidence"]), float(cfg["target"])
    lower = float(unc.exact_lower(k, n, conf))
    floor = float(cfg.get("min_y_d") or 0.0)
    mean = v.get("mc_mean_y_d")  # [mm]; results files before it have none (and no floor)
    fast = floor <= 0.0 if mean is None else mean >= floor
    met = lower >= target and fast
    what = {"robust": "the robust optimum", "robust_best": "the robust best",
            "deterministic": "the deterministic best"}[name]  # fmt: skip
    speed = "" if mean is None else f", mean Y_d {mean:.1f} mm"
    if floor:
        speed += f" (speed floor {floor:g} mm{'' if fast else ': short'})"
    figures = (
        f"the delivered design ({what}) is feasible on {k} of the validation's {n} fresh "
        f"samples (lower bound {lower:.3f} at confidence {conf:g}){speed}"
    )
    stage = bool(doc["robust"]["best"].get("feasible"))
    own = "robust-feasible on the robust stage's own samples"
    if met:
        tail = "" if stage else f", though it was not {own}"
        return True, f"the target {target:g} is met on fresh samples: {figures}{tail}"
    tail = f", though it was {own}" if stage else ""
    return False, f"the target {target:g} is not met on fresh samples: {figures}{tail}"


def trim_hint(doc: dict, results_path: str) -> str | None:
    """Where the delivered design misses the run's chance target on the validation's fresh
    samples (``target_verdict``; without a validation, where the robust stage ended with no
    robust-feasible design), the one line that says how to get the plain answer of which
    error must be trimmed to what for that target: the ``sensitivity`` command's tolerance
    on the run's delivered design (docs/real-robot.md "Which error must be trimmed to
    what"); None otherwise (the target met, no robust stage, or FOSM, which has no chance
    target)."""
    rob, cfg = doc.get("robust"), doc["config"]
    if not rob or cfg.get("estimator") == "fosm":
        return None
    verdict = target_verdict(doc)
    if (verdict[0] if verdict else rob["best"]["feasible"]) is True:
        return None
    return (
        f"which error must be trimmed to what for the target {cfg['target']:g}: "
        f"python -m mjx_gait.sensitivity --design {results_path} --uncertainty "
        f"{_model_arg(cfg, results_path)} --parts tolerance --target {cfg['target']:g}"
    )


def _model_arg(cfg: dict, results_path: str) -> str:
    """The ``--uncertainty`` that gives the sensitivity command the run's own error model:
    its preset or file name where the recorded model is that one as it stands, else the
    results file (the model it records: a floor the command's --friction/--restitution/
    --sigma changed, or a model file changed or gone since)."""
    from mjx_gait import errormodel as em

    name = cfg.get("uncertainty") or "paper"
    try:
        run = em.load(cfg["error_model"]) if cfg.get("error_model") else None
        same = run is not None and em.load(name).to_dict() == run.to_dict()
    except ValueError:  # the model file is gone or broken now
        same = False
    return name if same else results_path


def stage_engines(doc: dict) -> dict:
    """The engine each stage of a results document ran in ("jax": MJX, "c": C MuJoCo), as
    recorded (stage -> engine; empty for documents written before it was recorded)."""
    out = {}
    for stage in ("deterministic", "robust"):
        sec = doc.get(stage) or {}
        if "engine" in sec:
            out[stage] = sec["engine"]
    for part, engine in ((doc.get("validation") or {}).get("engine") or {}).items():
        out[f"validation {part.replace('_', ' ')}"] = engine
    return out


def _s(v, k=1):
    return "inf" if v is None else f"{k * v:.2f}"
