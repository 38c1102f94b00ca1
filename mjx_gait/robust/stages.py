"""The pipeline (paper Fig. 1): the deterministic search, the robust search if that found a
feasible design, then the validation of both final designs (docs/robust.md "The pipeline").

The value-only work — the deterministic stage, a ``sample`` or ``sigma`` robust stage and
the validation's Monte Carlo — runs on the value evaluator, MJX or C MuJoCo; FOSM (the
``fosm`` robust stage, the validation's FOSM column) needs ``jax.jacfwd`` and runs in MJX on
an evaluator built only when it is needed.  ``results.json`` records each stage's engine.
"""

from __future__ import annotations

import time

import numpy as np

from mjx_gait import results as res
from mjx_gait import search
from mjx_gait.engine import Evaluator
from mjx_gait.robust.defaults import (
    DEFAULTS,
    DELIVERY_STREAM,
    PORTFOLIO,
    RESELECT_STREAM,
    ROBUST_STARTS,
    SELECTION_STREAM,
    error_model,
    floor_seed,
    robust_config,
)
from mjx_gait.robust.objectives import estimator_record, stage_objective
from mjx_gait.robust.report import describe_member, format_robust_history
from mjx_gait.robust.validation import validate


def pipeline(
    evaluate, start, cfg: dict, *, progress: bool = True, checkpoint_every: int = 25,
    saver=None, resume=None, echo=None, mc_evaluate=None, fosm_evaluate=None,
) -> tuple[dict, dict]:  # fmt: skip
    """Deterministic search (extended by ``search.run_until_feasible`` when it ends with no
    walker: ``cfg["extra_rounds"]``), robust search if it found a feasible design, then
    validation (paper Fig. 1); returns (the results document, wall times [s]).

    ``evaluate``: the value evaluator (``engine.Evaluator``, MJX or C MuJoCo) whose env rows
    are the columns of the run's error model (``make_evaluator(params=
    robust.error_model(cfg).parameters())``; for ``paper``, the default floor) of the
    deterministic stage (on the error-free robot, ``ErrorModel.nominal``), a sample or
    sigma robust stage and the Monte Carlo.
    ``fosm_evaluate``: an evaluator that gives Jacobians (MJX), or a callable of no
    arguments that builds one (called at most once, only when FOSM runs: the ``fosm``
    robust stage and the validation's FOSM column); default ``evaluate`` when it gives
    Jacobians (a ``ValueError`` otherwise).  ``mc_evaluate``: the Monte Carlo's evaluator
    (default ``evaluate``).
    ``cfg``: a full config (``config(...)``); ``start``: (4, 5) design [deg].
    ``saver(stage, det_doc)`` returns the ``checkpoint`` callable of ``search.run``
    for a stage (``saver(stage, det_doc, members_done)`` once a portfolio member has
    finished: the records a resume skips, kept in the checkpoint as ``robust_members``);
    ``resume``: (checkpoint meta, snapshot) to continue; ``echo``: a
    callable given each stage's table as it comes (e.g. ``print``; None: silent).
    ``progress``: as ``search.run``'s.  The command writes the files; notebooks call this
    directly.
    """
    echo = echo or (lambda text: None)
    from mjx_gait.objective import deterministic_objective

    if fosm_evaluate is None and not evaluate.gives_jacobians:
        raise ValueError(
            f"the {evaluate.engine!r} evaluator gives values only: pass fosm_evaluate= (an MJX "
            "evaluator or a function that builds one) for FOSM"
        )
    built = []

    def jacobian_evaluator():
        if not built:
            ev = evaluate if fosm_evaluate is None else fosm_evaluate
            if not isinstance(ev, Evaluator):
                ev = ev()  # a factory: build the MJX evaluator now
            if not ev.gives_jacobians:
                raise ValueError(f"fosm_evaluate= must give Jacobians (MJX), got the {ev.engine!r} "
                                 "evaluator")  # fmt: skip
            built.append(ev)
        return built[0]

    model = error_model(cfg)
    model.check_evaluator(evaluate)
    t0 = time.perf_counter()
    walls = {}
    meta0, snap0 = resume if resume else (None, None)
    det = meta0.get("deterministic") if meta0 else None

    def checkpoint(stage, det_doc=None, members_done=()):
        if saver is None:
            return None
        if members_done:  # the portfolio's finished robust stages, kept for a resume
            return saver(stage, det_doc, [dict(r) for r in members_done])
        return saver(stage, det_doc)

    common = dict(method=cfg["method"], progress=progress, checkpoint_every=checkpoint_every)
    if det is None:
        det = search.run_until_feasible(
            # the error-free robot on the nominal floor (for "paper": the floor's mean)
            deterministic_objective(evaluate, model.nominal, cfg["gamma"]), start,
            iterations=cfg["iterations"], seed=cfg["seed"], config=cfg,
            label="deterministic " + cfg["method"].upper(),
            checkpoint=checkpoint("deterministic"), resume=snap0, announce=echo, **common,
        )  # fmt: skip
        det["engine"] = evaluate.engine
        snap0 = None
    walls["deterministic_s"] = round(time.perf_counter() - t0, 2)
    echo(search.format_history(det["history"]))
    rob = None
    if det["best"]["feasible"]:
        t1 = time.perf_counter()
        rob_ev = jacobian_evaluator() if cfg["estimator"] == "fosm" else evaluate
        members = portfolio_members(cfg)
        # the members a resumed run had finished (their records, from the checkpoint)
        done = list(meta0.get("robust_members") or []) if meta0 else []
        for i, member in enumerate(members):
            if i < len(done):
                continue
            mcfg = dict(cfg, **member)
            objective = stage_objective(rob_ev, mcfg)
            rob_start, start_record = robust_start(objective, det, member["robust_start"])
            label = "robust " + cfg["robust_method"].upper()
            if len(members) > 1:
                label += f" {i + 1}/{len(members)} ({describe_member(member)})"
                echo(f"{label}:")
            echo(describe_start(start_record))
            run = search.run(
                objective, rob_start,
                iterations=cfg["robust_iterations"], seed=cfg["seed"] + 1,
                config=robust_config(mcfg), label=label,
                checkpoint=checkpoint("robust", det, done), resume=snap0,
                **dict(common, method=cfg["robust_method"]),
            )  # fmt: skip
            snap0 = None
            run.update(estimator_record(mcfg), engine=rob_ev.engine, start=start_record)
            if int(mcfg.get("reselect", 0)) > 0:
                run = reselect(run, rob_ev, mcfg, start=rob_start)
                echo(describe_reselection(run["reselection"]))
            done.append(run)
            echo(format_robust_history(run["history"]))
        rob = done[0]
        if len(members) > 1:
            rob = choose_member(done, members, evaluate, cfg)
            echo(describe_portfolio(rob["portfolio"]))
        delivery = deliver(det, rob, evaluate, cfg)
        if delivery is not None:
            rob = {**rob, "delivery": delivery}
            echo(describe_delivery(delivery))
        walls["robust_s"] = round(time.perf_counter() - t1, 2)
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
    t2 = time.perf_counter()
    doc["validation"] = validate(res.validated_designs(doc), jacobian_evaluator(), cfg,
                                 mc_evaluate or evaluate)  # fmt: skip
    walls["validation_s"] = round(time.perf_counter() - t2, 2)
    walls["wall_s"] = round(time.perf_counter() - t0, 2)
    return doc, walls


N_INCUMBENTS = 8  #: the deterministic incumbents that ``robust_start`` scores


def history_designs(stage: dict) -> list[dict]:
    """The design rows of a stage record's ``history`` (``results.json``'s ``deterministic``
    or ``robust``), in order, events (restarts, renewals) left out: for the deterministic
    stage its incumbents, for the robust stage its robust-feasible designs."""
    return [r for r in stage["history"] if "design" in r and not r.get("event")]


def robust_start(objective, det: dict, how: str = "best", last: int = N_INCUMBENTS):
    """The robust stage's start (docs/robust.md "Where the robust stage starts") → (design
    (4, 5) [deg], the record results.json keeps as ``robust.start``).

    ``how="best"``: the deterministic best (the paper's Fig. 1).  ``how="incumbents"``:
    of the deterministic stage's ``last`` most recent incumbents (its history's designs,
    each the best feasible design at the nominal floor when it was found, the best
    among them), the one of least robust F (``objective``, the robust stage's own, on
    its first floor set: the floors its iteration 0 sees).  The fastest walker at the
    nominal floor is often among the most fragile: scoring the trail that led to it
    costs ``last`` proposals (measured: it helps only beside ``bands="none"``, and not at
    every seed, so it is not the default).  Each candidate is scored alone (one design a
    call: the shapes the one-proposal SA compiles anyway; a batch ``robust_method`` in MJX
    compiles them once more); the deterministic best wins ties
    and is kept when no candidate's F is finite.
    """
    if how not in ROBUST_STARTS:
        raise ValueError(f"robust_start must be one of {', '.join(ROBUST_STARTS)}, got {how!r}")
    best = np.asarray(det["best"]["design"], float)
    record = {"how": how, "iteration": int(det["best"]["iteration"])}
    if how == "best":
        return best, record
    rows = history_designs(det)[-int(last) :]
    rows = [r for r in rows if not np.array_equal(np.asarray(r["design"], float), best)]
    cands = [(int(det["best"]["iteration"]), best)]
    cands += [(int(r["iteration"]), np.asarray(r["design"], float)) for r in reversed(rows)]
    if getattr(objective, "renew", None) is not None:
        objective.renew(objective.stage_of(0))  # the first floor set (search.run's own)
    scores = [float(objective(d[None]).value[0]) for _, d in cands]
    pick = int(np.argmin(np.where(np.isfinite(scores), scores, np.inf)))
    if not np.isfinite(scores[pick]):
        pick = 0
    finite = [f if np.isfinite(f) else None for f in scores]  # JSON has no inf
    record.update(iteration=cands[pick][0], objective=finite[pick], proposals=len(cands),
                  candidates=[{"iteration": it, "objective": f}
                              for (it, _), f in zip(cands, finite, strict=True)])  # fmt: skip
    return cands[pick][1], record


def describe_start(record: dict) -> str:
    """One line on where the robust stage started (``robust_start``'s record)."""
    if record["how"] == "best":
        return f"robust stage: starts from the deterministic best (it. {record['iteration']})"
    f = record.get("objective")
    score = "no finite F" if f is None else f"robust F {f:.1f}"
    return (
        f"robust stage: starts from the deterministic incumbent of it. {record['iteration']} "
        f"({score}, the least of {record['proposals']} incumbents on the first floor set)"
    )


def reselect(run: dict, evaluate, cfg: dict, start=None) -> dict:
    """The final selection (docs/robust.md "A final selection") → ``run`` with ``best`` the
    pick, on the selection's samples, and ``reselection`` (the candidates' figures, the pick,
    the in-loop best it replaced).

    A 32-sample search keeps the design that its last floor set liked best: among many
    proposals, the one whose luck on those floors was largest (the winner's curse).  The
    candidates here are the run's best by F at the end of each floor set
    (``run["stage_bests"]``, recorded by ``search.run`` at each renewal) and at the end
    (``run["best"]``), the last ``cfg["reselect"]`` distinct ones; each runs on the same
    ``cfg["reselect_samples"]`` quasi-random samples of the run's error model from
    ``RESELECT_STREAM`` (seed ``cfg["seed"]``: neither the optimizer's floors nor the
    validation's, nor the portfolio's) and is scored by the stage's own F
    (``SampledObjective.score``) with the count in the chance term (no softness).  The pick:
    of those robust-feasible there (L ≥ target, bands, speed floor), the one of least F;
    with none, the least F.  Ties go to the in-loop best, then the later candidate.  A
    candidate's iteration is where its floor set ended, not where the design was found: a
    stage best can be older, and ``start`` (the stage's start design (4, 5) [deg], when
    given) marks the candidates that are the start itself (``"start": true``), since a
    search that found nothing better on fresh samples hands its start back."""
    from mjx_gait import uncertainty as unc
    from mjx_gait.robust.objectives import SampledObjective

    n, want = int(cfg["reselect_samples"]), int(cfg["reselect"])
    cands = [dict(run["best"], stage_best=False)]
    for row in reversed(run.get("stage_bests") or []):
        if len(cands) >= want:
            break
        if all(row["design"] != c["design"] for c in cands):
            cands.append(dict(row, stage_best=True))
    first = None if start is None else np.asarray(start, float)
    seed = floor_seed(RESELECT_STREAM, cfg["seed"])
    sel_cfg = dict(cfg, floors=n, screen=n, chance_softness=0.0, renew_every=0)
    objective = SampledObjective(evaluate, sel_cfg)
    x = np.stack([np.asarray(c["design"], float) for c in cands])
    est = unc.sample_estimate(x, objective.model.sample(n, seed), evaluator=evaluate,
                              confidence=float(cfg["confidence"]), chunk=unc.MC_CHUNK)  # fmt: skip
    ev = objective.score([est])
    value = np.where(np.isfinite(ev.value), ev.value, np.inf)
    ok = np.asarray(ev.feasible, bool)
    pool = np.flatnonzero(ok) if ok.any() else np.arange(len(cands))
    pick = int(pool[np.argmin(value[pool])])  # argmin: the first of equal F
    rows = []
    for j, c in enumerate(cands):
        rows.append({"iteration": int(c["iteration"]), "stage_best": c["stage_best"],
                     "design": c["design"],  # (4, 5) [deg]: any candidate can be loaded
                     "in_loop_objective": c.get("objective"), "objective": _finite(value[j]),
                     # the search keeps designs in float32: the start within 1e-4 deg
                     "start": first is not None and bool(np.allclose(c["design"], first,
                                                                     rtol=0, atol=1e-4)),
                     "robust_feasible": bool(ok[j]),
                     "feasible_fraction": round(float(est.feasible_fraction[j]), 4),
                     "feasible_lower": round(float(est.feasible_lower[j]), 4),
                     "mean_y_d": _finite(est.mean.y_d[j])})  # fmt: skip
    outcome = {k: float(np.asarray(v)[pick]) for k, v in ev.outcome.items()}
    best = {"design": cands[pick]["design"], "outcome": res.outcome_dict(outcome),
            "feasible": bool(ok[pick]), "iteration": int(cands[pick]["iteration"]),
            "objective": rows[pick]["objective"]}  # fmt: skip
    record = {"samples": n, "seed": seed, "stream": RESELECT_STREAM, "candidates": rows,
              "chosen": pick, "in_loop_best": run["best"],
              "rule": "least F of the robust-feasible there, else least F"}  # fmt: skip
    return {**run, "best": best, "reselection": record}


def deliver(det: dict, rob: dict, evaluate, cfg: dict) -> dict | None:
    """The delivery check (docs/robust.md "The delivered design") → its record, kept as
    ``robust.delivery``, or None where there is nothing to choose.

    A run delivers its robust best when that is robust-feasible.  Where it is not (the
    robust stage met its chance constraint on none of its floor sets, as under ``hobby``
    at ≥ 100 mm), the robust best by F and the deterministic best (the fastest walker at the
    nominal floor, often the most fragile) both run on the same ``cfg["delivery_samples"]``
    pseudo-random draws of the run's error model from ``DELIVERY_STREAM`` (seed
    ``cfg["seed"]``: neither the optimizer's floors nor the validation's), and the run
    delivers the one feasible on more of them (the constraint first), then the one of larger
    mean Y_d there (the speed second).  A tie delivers the deterministic best (the paper's
    Fig. 1 rule).  None: the robust best is robust-feasible, or is the deterministic design,
    or ``delivery_samples`` is 0."""
    from mjx_gait import uncertainty as unc

    n = int(cfg.get("delivery_samples", 0))
    best = rob["best"]
    if n <= 0 or best["feasible"] or best["design"] == det["best"]["design"]:
        return None
    names = ("deterministic", "robust_best")
    x = np.stack([np.asarray(det["best"]["design"], float), np.asarray(best["design"], float)])
    seed = floor_seed(DELIVERY_STREAM, cfg["seed"])
    est = unc.sample_estimate(x, error_model(cfg).random(n, seed), evaluator=evaluate,
                              confidence=float(cfg["confidence"]), chunk=unc.MC_CHUNK,
                              method="monte-carlo")  # fmt: skip
    frac = np.asarray(est.feasible_fraction, float)
    designs = {name: {"feasible_fraction": round(float(frac[j]), 4),
                      "standing_fraction": round(float(est.standing_fraction[j]), 4),
                      "mean_y_d": _finite(est.mean.y_d[j])}
               for j, name in enumerate(names)}  # fmt: skip
    mean = np.nan_to_num(np.asarray(est.mean.y_d, float), nan=-np.inf)
    chosen = names[int((frac[1], mean[1]) > (frac[0], mean[0]))]
    return {"samples": n, "seed": seed, "stream": DELIVERY_STREAM, "designs": designs,
            "delivered": chosen, "rule": "the one feasible on more samples, then the faster; "
                                         "a tie: the deterministic best"}  # fmt: skip


def describe_delivery(record: dict) -> str:
    """Lines on the delivery check (``deliver``'s record)."""
    what = {"deterministic": "the deterministic best",
            "robust_best": "the robust best by F (not robust-feasible)"}  # fmt: skip
    lines = [f"delivery check: no robust-feasible design; both run on {record['samples']} "
             "samples of their own"]  # fmt: skip
    for name, d in record["designs"].items():
        mean = "n/a" if d["mean_y_d"] is None else f"{d['mean_y_d']:.1f} mm"
        lines.append(f"  {what[name]}: feasible {d['feasible_fraction']:.3f}, standing "
                     f"{d['standing_fraction']:.3f}, mean Y_d {mean}"
                     + ("  <- delivered" if name == record["delivered"] else ""))  # fmt: skip
    return "\n".join(lines)


def _finite(v):
    """A figure for results.json: rounded to 4 places, None where not finite (JSON has no inf)."""
    v = float(v)
    return round(v, 4) if np.isfinite(v) else None


def describe_reselection(record: dict) -> str:
    """Lines on the final selection (``reselect``'s record)."""
    lines = [f"final selection: {len(record['candidates'])} candidates on "
             f"{record['samples']} samples of their own"]  # fmt: skip
    for j, c in enumerate(record["candidates"]):
        what = "best by F at the end" if not c["stage_best"] else "best when its floor set ended"
        what += ", the start design" if c.get("start") else ""
        mean = "n/a" if c["mean_y_d"] is None else f"{c['mean_y_d']:.1f} mm"
        lines.append(f"  it. {c['iteration']} ({what}): feasible {c['feasible_fraction']:.3f} "
                     f"(lower bound {c['feasible_lower']:.3f}"
                     f"{', robust-feasible' if c['robust_feasible'] else ''}), mean Y_d {mean}"
                     + ("  <- kept" if j == record["chosen"] else ""))  # fmt: skip
    return "\n".join(lines)


def portfolio_members(cfg: dict) -> list[dict]:
    """The robust stages a run makes (docs/robust.md "The portfolio"), each a dict of
    ``robust_start``, ``bands`` and ``chance_weight`` [mm per unit of probability]: the one set
    by the config, then, with ``cfg["portfolio"]``, those of ``PORTFOLIO`` (``FAST_MEMBER``:
    from the deterministic incumbents, the chance constraint alone, at the config's chance
    weight; ``FIRM_MEMBER``: the same at 1000), each unless an earlier member is the same."""
    w = float(cfg.get("chance_weight", DEFAULTS["chance_weight"]))
    first = {"robust_start": cfg.get("robust_start", DEFAULTS["robust_start"]),
             "bands": cfg.get("bands", DEFAULTS["bands"]), "chance_weight": w}  # fmt: skip
    members = [first]
    for extra in PORTFOLIO if cfg.get("portfolio") else ():
        member = {"chance_weight": w, **extra}
        if member not in members:
            members.append(member)
    return members


def choose_member(runs: list[dict], members: list[dict], evaluate, cfg: dict) -> dict:
    """The portfolio's pick → the chosen run's record with ``portfolio`` (every member's
    settings, in-loop best, selection figures, and the other members' whole records).

    Each member's robust-feasible best runs on the same ``cfg["selection_samples"]`` draws
    of the run's error model from ``SELECTION_STREAM`` (seed ``cfg["seed"]``; never the
    optimizer's floor sets nor the validation's samples).  A design is *admitted* when the
    exact one-sided lower bound (Clopper–Pearson, at ``cfg["confidence"]``) of its feasible
    fraction there is ≥ ``cfg["target"]``, the chance constraint the stage itself met on its
    own floors, and, with a speed floor (``cfg["min_y_d"]`` > 0 [mm]), whose mean Y_d there
    is ≥ that floor, as the stage's own robust-feasibility asks.  The pick: the admitted
    design of largest mean Y_d on the selection samples;
    with none admitted, the one of largest lower bound; with no robust-feasible best at
    all, the first member (as a run without the portfolio).  Ties go to the earlier member.
    """
    from mjx_gait import uncertainty as unc

    feasible = [i for i, r in enumerate(runs) if r["best"]["feasible"]]
    rows = [{**m, "best_iteration": int(r["best"]["iteration"]),
             "robust_feasible": bool(r["best"]["feasible"]),
             "in_loop_y_d": _y_d(r["best"])}
            for m, r in zip(members, runs, strict=True)]  # fmt: skip
    n = int(cfg["selection_samples"])
    seed = floor_seed(SELECTION_STREAM, cfg["seed"])
    floor = float(cfg.get("min_y_d", 0.0))  # [mm]; 0: no speed floor
    rule = "largest mean Y_d of those whose exact lower bound >= target"
    record = {
        "members": rows,
        "selection_samples": n,
        "selection_seed": seed,
        "rule": rule + (f" and mean Y_d >= {floor:g} mm" if floor > 0 else ""),
    }
    pick = 0
    if feasible:
        x = np.stack([np.asarray(runs[i]["best"]["design"], float) for i in feasible])
        est = unc.sample_estimate(x, error_model(cfg).random(n, seed), evaluator=evaluate,
                                  confidence=float(cfg["confidence"]), chunk=unc.MC_CHUNK,
                                  method="monte-carlo")  # fmt: skip
        frac = np.asarray(est.feasible_fraction, float)
        lower = np.asarray(est.feasible_lower, float)
        mean_yd = np.asarray(est.mean.y_d, float)
        for j, i in enumerate(feasible):
            rows[i]["selection"] = {
                "feasible_fraction": round(float(frac[j]), 4),
                "feasible_lower": round(float(lower[j]), 4),
                "mean_y_d": round(float(mean_yd[j]), 4) if np.isfinite(mean_yd[j]) else None,
                "admitted": _admitted(lower[j], mean_yd[j], float(cfg["target"]), floor),
            }
        pick = feasible[pick_member(lower, mean_yd, float(cfg["target"]), floor)]
    record["chosen"] = pick
    for i, row in enumerate(rows):
        row["chosen"] = i == pick
    record["others"] = [r for i, r in enumerate(runs) if i != pick]
    return {**runs[pick], "portfolio": record}


def _admitted(lower, mean_y_d, target: float, min_y_d: float = 0.0) -> bool:
    """The portfolio's admission: the exact lower bound ``lower`` ≥ ``target`` and, with a
    speed floor ``min_y_d`` > 0 [mm], the mean Y_d ≥ it (NaN: not admitted under a floor)."""
    return bool(lower >= target and (min_y_d <= 0 or mean_y_d >= min_y_d))


def pick_member(lower, mean_y_d, target: float, min_y_d: float = 0.0) -> int:
    """``choose_member``'s rule on its figures → the index kept: of those admitted (``lower``,
    the exact lower bound of the feasible fraction, ≥ ``target``; with ``min_y_d`` > 0 [mm],
    ``mean_y_d`` ≥ it too), the one of largest ``mean_y_d`` [mm] (NaN counts as -inf); with
    none, the one of largest ``lower``; ties: the first."""
    lower, mean = np.asarray(lower, float), np.asarray(mean_y_d, float)
    admitted = [j for j in range(len(lower)) if _admitted(lower[j], mean[j], target, min_y_d)]
    if admitted:
        return max(admitted, key=lambda j: (np.nan_to_num(mean[j], nan=-np.inf), -j))
    return max(range(len(lower)), key=lambda j: (lower[j], -j))


def _y_d(best: dict):
    v = (best.get("outcome") or {}).get("y_d")
    return None if v is None else round(float(v), 4)


def describe_portfolio(record: dict) -> str:
    """Lines on the portfolio's members and its pick (``choose_member``'s record)."""
    lines = [f"portfolio: {len(record['members'])} robust stages, selection on "
             f"{record['selection_samples']} samples of their own"]  # fmt: skip
    for i, m in enumerate(record["members"]):
        head = f"  {i + 1}. {describe_member(m)}:"
        if not m["robust_feasible"]:
            lines.append(f"{head} no robust-feasible design")
            continue
        sel = m["selection"]
        mean = "n/a" if sel["mean_y_d"] is None else f"{sel['mean_y_d']:.1f} mm"
        lines.append(f"{head} it. {m['best_iteration']}, feasible {sel['feasible_fraction']:.3f}"
                     f" (lower bound {sel['feasible_lower']:.3f}"
                     f"{'' if sel['admitted'] else ', not admitted'}), mean Y_d {mean}"
                     + ("  <- kept" if m["chosen"] else ""))  # fmt: skip
    return "\n".join(lines)
