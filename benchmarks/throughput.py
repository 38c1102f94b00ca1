"""Throughput of the MJX evaluator against C MuJoCo, measured side by side in one run.

    python benchmarks/throughput.py [--batches 1 16 64 256] [--fosm-batches 1 64] [--json]

Prints rollouts/s of the sharded MJX evaluator (float32, full 4.8 s rollouts of
the bundled robot) at each batch size, C MuJoCo's ``mujoco.rollout`` with one
thread per core on the same model and the same controls, their ratio, and the
evaluator's compile time in a fresh process with an empty persistent cache
(cold) and with the cache filled (warm), and the cost of FOSM: values plus
``jax.jacfwd`` sensitivities to (friction, restitution) over values alone, at
each FOSM batch size (central differences would cost 5).  ``--json`` ends the output with one
JSON line of the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from mjx_gait import runtime

COMPILE_SNIPPET = r"""
import time, sys
from mjx_gait import runtime
runtime.configure(cache_dir=sys.argv[1])
import jax, numpy as np
import mjx_gait as mg
ev = mg.make_evaluator()
d = np.repeat(mg.PRESETS["paper-sa483"][None], int(sys.argv[2]), 0)
e = np.tile([0.1, 0.1], (d.shape[0], 1))
flat_d, flat_e, _ = ev.flatten(d, e)
t = time.perf_counter()
ev.map.lower(flat_d, flat_e).compile()
print(time.perf_counter() - t)
"""


def compile_times(batch: int) -> tuple[float, float]:
    """(cold, warm) compile seconds of the evaluator for ``batch``, each in a new process."""
    with tempfile.TemporaryDirectory() as cache:
        times = []
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", COMPILE_SNIPPET, cache, str(batch)],
                capture_output=True,
                text=True,
                check=True,
            )
            times.append(float(out.stdout.strip().splitlines()[-1]))
    return times[0], times[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--repeats", type=int, default=2, help="timed calls per batch size")
    parser.add_argument("--fosm-batches", type=int, nargs="*", default=[1, 64])
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)

    runtime.configure()
    import jax
    import mujoco
    import numpy as np
    from mujoco import rollout as c_rollout

    import mjx_gait as mg

    rng = np.random.default_rng(0)
    ev = mg.make_evaluator()
    m = ev.model
    n_phys = ev.n_output_steps * ev.info.n_substeps
    print(f"devices: {ev.n_devices} x {jax.devices()[0].platform}; cores: {os.cpu_count()}")
    print(
        f"model: nq={m.nq} nv={m.nv} nu={m.nu}, timestep {m.opt.timestep * 1e3:g} ms, "
        f"{n_phys} physics steps per 4.8 s rollout, solver {m.opt.iterations} it / "
        f"{m.opt.ls_iterations} ls it"
    )

    def designs(b):  # walkers and fallers alike: random designs inside the bounds
        return mg.LOWER + rng.random((b, 4, 5)) * (mg.UPPER - mg.LOWER)

    rows = {}
    for b in args.batches:
        d = designs(b)
        out = ev(d, [0.1, 0.1])
        jax.block_until_ready(out)  # compile + first run
        t = time.perf_counter()
        for _ in range(args.repeats):
            jax.block_until_ready(ev(d, [0.1, 0.1]))
        dt = (time.perf_counter() - t) / args.repeats
        rows[b] = b / dt
        print(f"MJX  batch {b:5d}: {rows[b]:8.2f} rollouts/s  ({dt / b * 1e3:8.1f} ms per rollout)")

    # C MuJoCo: same model, same controls (the batch-256 designs' schedules), threads = cores
    b = max(args.batches)
    ctrl = np.asarray(mg.joint_targets(designs(b), m.opt.timestep), dtype=np.float64)
    nthread = os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, datas[0], state0, spec)
    init = np.tile(state0, (b, 1))
    c_rollout.rollout(m, datas, init[:2], ctrl[:2])  # warm the thread pool
    t = time.perf_counter()
    c_rollout.rollout(m, datas, init, ctrl)
    c_dt = time.perf_counter() - t
    c_rate = b / c_dt
    print(
        f"C    batch {b:5d}: {c_rate:8.2f} rollouts/s  ({c_dt / b * 1e3:8.1f} ms per rollout, "
        f"{nthread} threads, mujoco.rollout)"
    )
    ratio = rows[b] / c_rate
    print(f"MJX / C at batch {b}: {ratio:.3f}")

    from mjx_gait import uncertainty as unc

    fosm = {}
    for b in args.fosm_batches:
        d = designs(b)
        jax.block_until_ready(ev(d, [0.1, 0.1]))
        unc.values_and_jacobians(d, [0.1, 0.1], evaluator=ev)  # compile
        t = time.perf_counter()
        jax.block_until_ready(ev(d, [0.1, 0.1]))
        t_val = time.perf_counter() - t
        t = time.perf_counter()
        unc.values_and_jacobians(d, [0.1, 0.1], evaluator=ev)
        t_jac = time.perf_counter() - t
        fosm[b] = t_jac / t_val
        layout = "split" if b < ev.n_devices else "joint"
        print(
            f"FOSM batch {b:5d}: values {t_val:.2f} s, values + jacfwd ({layout}) {t_jac:.2f} s, "
            f"ratio {fosm[b]:.2f}"
        )

    cold, warm = compile_times(16)
    print(f"compile (batch 16, new process): cold {cold:.1f} s, warm cache {warm:.1f} s")
    if args.json:
        print(
            json.dumps(
                {
                    "mjx_rollouts_per_s": {str(k): round(v, 3) for k, v in rows.items()},
                    "c_rollouts_per_s": round(c_rate, 3),
                    "mjx_over_c": round(ratio, 4),
                    "fosm_over_values": round(fosm[max(fosm)], 3) if fosm else None,
                    "fosm_over_values_by_batch": {str(k): round(v, 3) for k, v in fosm.items()},
                    "compile_cold_s": round(cold, 2),
                    "compile_warm_s": round(warm, 2),
                    "devices": ev.n_devices,
                    "c_threads": nthread,
                }
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
