"""The C engine (``make_evaluator(engine="c")``) against raw ``mujoco.rollout``, side by side.

    python benchmarks/engine_c.py [--designs 64] [--floors 4] [--repeats 3] [--nthread N]
        [--bare] [--json]

On the bundled robot, full 4.8 s rollouts, a batch of ``--designs`` random designs
(inside the bounds, walkers and fallers alike) × ``--floors`` floors (default 64 × 4
= 256), ``--nthread`` threads (default one per core):

1. raw: ``mujoco.rollout.Rollout.rollout`` (a persistent pool) on that batch — one
   ``MjModel`` per floor, the controls of ``gait.joint_targets`` computed before the
   clock starts, the call as documented (its checks, its state output allocated);
2. the evaluator: ``ev(designs, floors[None])`` — validation, controls, one model per
   floor, the rollouts and the outputs (N_s, Y_d, ...) from the recorded states;
3. their ratio (evaluator / raw rollouts/s; the target of issue 14 is >= 0.9), the
   two measured in turns, ``--repeats`` times each, alternately first (the figures:
   the rate of the mean time);
4. where the evaluator's host-side time goes: controls, model copies, outputs;
5. with ``--bare``: raw rollouts that record no states (``skip_checks``, no state
   output), the cost of stepping alone.

``--json`` ends the output with one JSON line holding every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
FLOORS = [(0.1, 0.1), (0.08, 0.1), (0.12, 0.12), (0.1, 0.05), (0.09, 0.2), (0.11, 0.08)]


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--designs", type=int, default=64)
    parser.add_argument("--floors", type=int, default=4, choices=range(1, len(FLOORS) + 1))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nthread", type=int, default=None, help="default: one per core")
    parser.add_argument("--bare", action="store_true", help="also raw rollouts without states")
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)

    sys.path.insert(0, os.path.dirname(HERE))
    import mujoco
    import numpy as np
    from mujoco import rollout as mj_rollout

    import mjx_gait as mg
    from mjx_gait import engine_c
    from mjx_gait.model import load_model

    rng = np.random.default_rng(0)
    designs = mg.LOWER + rng.random((args.designs, 4, 5)) * (mg.UPPER - mg.LOWER)
    floors = np.array(FLOORS[: args.floors])
    nthread = args.nthread or engine_c.default_nthread()
    ev = mg.make_evaluator(engine="c", nthread=nthread)
    m = ev.model
    b, p = len(designs), len(floors)
    n = b * p
    n_phys = ev.n_output_steps * ev.info.n_substeps
    print(f"batch {n} = {b} designs x {p} floors, {n_phys} physics steps per rollout, "
          f"{nthread} threads, mujoco {mujoco.__version__}, {os.cpu_count()} cores")  # fmt: skip

    # raw: the same rollouts (row b * P + p, as the evaluator orders them)
    models = [load_model(f, r) for f, r in floors]
    model_list = [models[i % p] for i in range(n)]
    ctrl = np.repeat(mg.joint_targets(designs, m.opt.timestep), p, axis=0)  # (n, n_phys, nu)
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, mujoco.MjData(m), state0, spec)
    init = np.tile(state0, (n, 1))
    pool = mj_rollout.Rollout(nthread=nthread)
    pool.rollout(model_list[:2], datas, init[:2], ctrl[:2, :20])  # start the pool

    def raw():
        t = time.perf_counter()
        pool.rollout(model_list, datas, init, ctrl)
        return time.perf_counter() - t

    def evaluator():
        t = time.perf_counter()
        ev(designs, floors[None])
        return time.perf_counter() - t

    def bare():
        t = time.perf_counter()
        pool.rollout(
            model_list, datas, init, ctrl, skip_checks=True, nstep=n_phys,
            control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
        )  # fmt: skip
        return time.perf_counter() - t

    t_raw, t_ev, t_bare = [], [], []
    for i in range(args.repeats):  # alternately first, so that a drifting load evens out
        if i % 2:
            t_ev.append(evaluator())
            t_raw.append(raw())
        else:
            t_raw.append(raw())
            t_ev.append(evaluator())
        if args.bare:
            t_bare.append(bare())
        print(f"repeat {i + 1}: raw {n / t_raw[-1]:7.2f} rollouts/s, evaluator "
              f"{n / t_ev[-1]:7.2f} rollouts/s"
              + (f", bare {n / t_bare[-1]:7.2f} rollouts/s" if args.bare else ""))  # fmt: skip
    raw_rate = n / float(np.mean(t_raw))
    ev_rate = n / float(np.mean(t_ev))
    ratio = ev_rate / raw_rate
    print(f"raw mujoco.rollout : {raw_rate:8.2f} rollouts/s ({np.mean(t_raw):.2f} s per batch)")
    print(f"make_evaluator('c'): {ev_rate:8.2f} rollouts/s ({np.mean(t_ev):.2f} s per batch)")
    print(f"evaluator / raw    : {ratio:8.3f}   (target >= 0.9)")
    fig = {
        "benchmark": "engine_c", "commit": _commit(), "batch": n, "designs": b, "floors": p,
        "nthread": nthread, "cores": os.cpu_count(), "mujoco": mujoco.__version__,
        "raw_rollouts_per_s": round(raw_rate, 3), "evaluator_rollouts_per_s": round(ev_rate, 3),
        "ratio": round(ratio, 4), "raw_s": [round(t, 3) for t in t_raw],
        "evaluator_s": [round(t, 3) for t in t_ev],
    }  # fmt: skip
    if args.bare:
        fig["bare_rollouts_per_s"] = round(n / float(np.mean(t_bare)), 3)
        print(f"raw, no states     : {fig['bare_rollouts_per_s']:8.2f} rollouts/s")

    # host side of the evaluator: what one batch costs besides the rollouts
    nstep = n_phys + 1  # the evaluator steps once past the end (engine_c docstring)
    per = min(ev.rollouts_per_call, n)
    rows = np.repeat(np.arange(b), p)  # the evaluator's rows: design-major
    envs = np.tile(floors, (b, 1))  # each row's env (friction, restitution)
    ctrl_buf = np.empty((per, nstep, m.nu))
    t = time.perf_counter()
    for lo in range(0, n, per):
        hi = min(lo + per, n)
        ev._controls(designs, rows[lo:hi], envs[lo:hi], ctrl_buf[: hi - lo])
    t_ctrl = time.perf_counter() - t
    t = time.perf_counter()
    for f in floors:
        ev.model_for(f)
    t_models = time.perf_counter() - t
    states = np.empty((per, nstep, state0.size))
    states[:] = state0
    states[:, :, 0] = np.arange(1, nstep + 1) * m.opt.timestep
    t = time.perf_counter()
    for _ in range(0, n, per):
        ev._outputs(states)
    t_out = time.perf_counter() - t
    host = {"controls_s": round(t_ctrl, 4), "models_s": round(t_models, 4),
            "outputs_s": round(t_out, 4)}  # fmt: skip
    print(f"host side per batch: controls {t_ctrl:.3f} s, models {t_models:.4f} s, "
          f"outputs {t_out:.3f} s (of {np.mean(t_ev):.2f} s)")  # fmt: skip
    fig["host"] = host
    ev.close()
    pool.close()
    if args.json:
        print(json.dumps(fig))


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
