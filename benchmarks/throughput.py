"""Speed of the MJX evaluator against C MuJoCo, measured side by side in one run.

    python benchmarks/throughput.py [--json] [--batches 1 16 64 256] [--fosm-batch 64]
        [--scaling 16 64 256 1024 4096] [--scaling-steps 60] [--chunks 8 16 32 0]

Prints, on the bundled robot (float32, default evaluator: all host devices,
``CPU_CHUNK`` rollouts per device at a time):

1. rollouts/s of the MJX evaluator at each batch size, full 4.8 s rollouts;
2. C MuJoCo's ``mujoco.rollout`` on the same model, the same controls (the
   largest batch's schedules) and the same solver settings, one thread per
   core, and the ratio MJX / C at the largest batch;
3. FOSM cost: values + ``jax.jacfwd`` for (friction, restitution) over values
   alone at ``--fosm-batch`` (central differences would cost 5), with the
   default implicit solver tangents and, for comparison, unrolled ones;
4. compile time of the evaluator (batch 16: trace, lower, compile) in a new
   process, with empty caches (cold) and with them filled by the cold process
   (warm: the traced program loads from ``mjx_gait.programs``' store and the
   XLA compile from JAX's persistent cache);
5. scaling: ms per rollout and peak memory (VmHWM of a fresh process, and
   XLA's temporary buffer size) from batch 16 to 4096, over ``--scaling-steps``
   output steps (1.2 s by default, so that batch 4096 takes minutes, not ten;
   the cost per rollout is proportional to the horizon), chunked as by default
   and unchunked;
6. lanes per device: ms per rollout at batch 256 for each ``--chunks`` value
   (0 = no chunking), over the same short horizon;
7. a profile of one MJX step (one device, 16 lanes): the whole step, with the
   constraint solver limited to 1 iteration, and with constraints off, and the
   number of XLA kernels (thunks) one step launches.

``--json`` ends the output with one JSON line holding every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))

COMPILE_SNIPPET = r"""
import json, sys, time
t0 = time.perf_counter()
from mjx_gait import runtime
runtime.configure(cache_dir=sys.argv[1])
import jax, numpy as np
import mjx_gait as mg
ev = mg.make_evaluator()
d = np.repeat(mg.PRESETS["paper-sa483"][None], int(sys.argv[2]), 0)
flat_d, flat_e, _ = ev.flatten(d, [0.1, 0.1])
t = time.perf_counter()
ev.map.lower(flat_d, flat_e).compile()  # trace + lower + compile (or load from the cache)
t_compile = time.perf_counter() - t
print(json.dumps({"compile_s": t_compile, "process_s": time.perf_counter() - t0}))
"""

SCALING_SNIPPET = r"""
import json, sys, time
from mjx_gait import runtime
def peak_rss_mib():  # VmHWM: this process's own peak (ru_maxrss survives fork + exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")
runtime.configure()
import jax, numpy as np
import mjx_gait as mg
from mjx_gait.evaluator import CPU_CHUNK
b, steps, chunk = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
chunk = None if chunk == "0" else ("auto" if chunk == "auto" else int(chunk))
ev = mg.make_evaluator(n_output_steps=steps, chunk=chunk)
rng = np.random.default_rng(0)
d = mg.LOWER + rng.random((b, 4, 5)) * (mg.UPPER - mg.LOWER)
fd, fe, _ = ev.flatten(d, [0.1, 0.1])
mem = ev.map.lower(fd, fe).compile().memory_analysis()
jax.block_until_ready(ev(d, [0.1, 0.1]))
t = time.perf_counter()
jax.block_until_ready(ev(d, [0.1, 0.1]))
dt = time.perf_counter() - t
print(json.dumps({
    "batch": b, "chunk": ev.chunk, "s": dt, "ms_per_rollout": dt / b * 1e3,
    "peak_rss_mib": peak_rss_mib(),
    "xla_temp_mib": getattr(mem, "temp_size_in_bytes", 0) / 2**20,
}))
"""


def _child(code: str, *args: str, env=None) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env
    )
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def compile_times(batch: int) -> tuple[float, float, float]:
    """(cold, warm, warm process total) seconds to trace, lower and compile the
    evaluator in a new process, with the persistent cache empty, then filled."""
    with tempfile.TemporaryDirectory() as cache:
        cold = _child(COMPILE_SNIPPET, cache, str(batch))
        warm = _child(COMPILE_SNIPPET, cache, str(batch))
    return cold["compile_s"], warm["compile_s"], warm["process_s"]


PROFILE_SNIPPET = r"""
import collections, glob, gzip, json, sys, tempfile, time
from mjx_gait import runtime
runtime.configure(host_devices=1, cache_dir="")
import jax, jax.numpy as jnp, mujoco
import mjx_gait as mg
from mjx_gait._mjx import mjx
from mjx_gait.model import robot_info
from mjx_gait.rollout import mjx_model
L, N = 16, 200
def timed(m, trace=False):
    mx, _ = mjx_model(m, robot_info(m))  # what the evaluator runs: no fall-only floor pairs
    d = mjx.make_data(mx, impl="jax")
    d = jax.jit(lambda d: jax.lax.fori_loop(0, 300, lambda i, d: mjx.step(mx, d), d))(d)
    db = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (L,) + x.shape), d)
    body = lambda dd, _: (jax.vmap(lambda a: mjx.step(mx, a))(dd), None)
    f = jax.jit(lambda dd: jax.lax.scan(body, dd, None, length=N)[0])
    jax.block_until_ready(f(db))
    t = time.perf_counter(); jax.block_until_ready(f(db)); dt = time.perf_counter() - t
    thunks = None
    if trace:
        with tempfile.TemporaryDirectory() as p:
            jax.profiler.start_trace(p); jax.block_until_ready(f(db)); jax.profiler.stop_trace()
            fn = glob.glob(p + "/plugins/profile/*/*.trace.json.gz")[0]
            ev = json.load(gzip.open(fn))["traceEvents"]
            names = [e["name"] for e in ev if e.get("ph") == "X"]
            skip = ("Thunk", "$", "while", "Pjit", "PjRt")
            thunks = sum(not n.startswith(skip) for n in names) / N
    return dt / N / L * 1e6, thunks
m = mg.load_model()
full, thunks = timed(m, trace=True)
m1 = mg.load_model(); m1.opt.iterations = 1; m1.opt.ls_iterations = 1
one_it, _ = timed(m1)
m0 = mg.load_model(); m0.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
no_con, _ = timed(m0)
print(json.dumps({"lanes": L, "step_us_per_lane": full, "solver_1_iteration_us": one_it,
                  "no_constraints_us": no_con, "kernels_per_step": thunks}))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--repeats", type=int, default=1, help="timed calls per batch size")
    parser.add_argument("--fosm-batch", type=int, default=64)
    parser.add_argument("--scaling", type=int, nargs="*", default=[16, 64, 256, 1024, 4096])
    parser.add_argument("--scaling-steps", type=int, default=60)
    parser.add_argument("--chunks", type=int, nargs="*", default=[8, 16, 32, 0])
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument("--no-unrolled", action="store_true",
                        help="skip FOSM with solver_tangents='unrolled'")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)

    sys.path.insert(0, os.path.dirname(HERE))
    from mjx_gait import runtime

    runtime.configure()
    import jax
    import mujoco
    import numpy as np
    from mujoco import rollout as c_rollout

    import mjx_gait as mg
    from mjx_gait import uncertainty as unc

    rng = np.random.default_rng(0)
    ev = mg.make_evaluator()
    m = ev.model
    n_phys = ev.n_output_steps * ev.info.n_substeps
    print(f"devices: {ev.n_devices} x {jax.devices()[0].platform}; cores: {os.cpu_count()}; "
          f"chunk {ev.chunk} rollouts per device")  # fmt: skip
    print(
        f"model: nq={m.nq} nv={m.nv} nu={m.nu}, timestep {m.opt.timestep * 1e3:g} ms, "
        f"{n_phys} physics steps per 4.8 s rollout, solver {m.opt.iterations} it / "
        f"{m.opt.ls_iterations} ls it"
    )
    fig = {"devices": ev.n_devices, "chunk": ev.chunk}

    def designs(b):  # walkers and fallers alike: random designs inside the bounds
        return mg.LOWER + rng.random((b, 4, 5)) * (mg.UPPER - mg.LOWER)

    def timed(f, *a):
        jax.block_until_ready(f(*a))  # compile + first run
        t = time.perf_counter()
        for _ in range(args.repeats):
            jax.block_until_ready(f(*a))
        return (time.perf_counter() - t) / args.repeats

    rows = {}
    for b in args.batches:
        dt = timed(ev, designs(b), [0.1, 0.1])
        rows[b] = b / dt
        print(f"MJX  batch {b:5d}: {rows[b]:8.2f} rollouts/s  ({dt / b * 1e3:8.1f} ms per rollout)")
    fig["mjx_rollouts_per_s"] = {str(k): round(v, 3) for k, v in rows.items()}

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
    print(f"C    batch {b:5d}: {c_rate:8.2f} rollouts/s  ({c_dt / b * 1e3:8.1f} ms per rollout, "
          f"{nthread} threads, mujoco.rollout)")  # fmt: skip
    ratio = rows[b] / c_rate
    print(f"MJX / C at batch {b}: {ratio:.3f}   (target >= 1.0)")
    fig.update(c_rollouts_per_s=round(c_rate, 3), c_threads=nthread, mjx_over_c=round(ratio, 4))

    bf = args.fosm_batch
    d = designs(bf)
    t_val = timed(ev, d, [0.1, 0.1])
    t_jac = timed(lambda: unc.values_and_jacobians(d, [0.1, 0.1], evaluator=ev))
    fosm = t_jac / t_val
    print(f"FOSM batch {bf}: values {t_val:.2f} s, values + jacfwd (2 parameters) {t_jac:.2f} s, "
          f"ratio {fosm:.2f}   (target <= 2.5; central differences: 5)")  # fmt: skip
    fig.update(fosm_batch=bf, fosm_values_s=round(t_val, 3), fosm_jacfwd_s=round(t_jac, 3),
               fosm_over_values=round(fosm, 3))  # fmt: skip
    if not args.no_unrolled:  # the same with forward mode through every solver iteration
        ev_u = mg.make_evaluator(solver_tangents="unrolled")
        t_unr = timed(lambda: unc.values_and_jacobians(d, [0.1, 0.1], evaluator=ev_u))
        print(f"FOSM batch {bf}, solver tangents unrolled (MJX's own): values + jacfwd "
              f"{t_unr:.2f} s, ratio {t_unr / t_val:.2f}")  # fmt: skip
        fig.update(fosm_unrolled_jacfwd_s=round(t_unr, 3),
                   fosm_unrolled_over_values=round(t_unr / t_val, 3))  # fmt: skip

    cold, warm, warm_total = compile_times(16)
    print(
        f"compile (batch 16, new process): cold {cold:.1f} s (target <= 20), "
        f"warm cache {warm:.1f} s (target <= 5); warm process incl. imports {warm_total:.1f} s"
    )
    fig.update(compile_cold_s=round(cold, 2), compile_warm_s=round(warm, 2),
               compile_warm_process_s=round(warm_total, 2))  # fmt: skip

    steps = args.scaling_steps
    scaling = {}
    for chunk in ("auto", "0"):
        pts = []
        for bs in args.scaling:
            if chunk == "0" and bs > 256:
                continue  # unchunked vmaps of 512+ lanes per device ran > 20 min (2026-12-13)
            r = _child(SCALING_SNIPPET, str(bs), str(steps), chunk)
            pts.append(r)
            print(f"scaling ({'chunk ' + str(r['chunk']) if r['chunk'] else 'unchunked'}, "
                  f"{steps * 0.02:.1f} s rollouts) batch {bs:5d}: {r['ms_per_rollout']:7.2f} ms "
                  f"per rollout, peak RSS {r['peak_rss_mib']:6.0f} MiB, XLA temp "
                  f"{r['xla_temp_mib']:7.1f} MiB")  # fmt: skip
        scaling["chunked" if chunk == "auto" else "unchunked"] = pts
    c = [p["ms_per_rollout"] for p in scaling["chunked"]]
    if c:
        spread = max(c) / min(c) - 1
        print(f"scaling spread, chunked, batch {args.scaling[0]}-{args.scaling[-1]}: "
              f"max/min - 1 = {spread * 100:.0f} %   (target within +-20 %)")  # fmt: skip
        fig.update(scaling_steps=steps, scaling=scaling, scaling_spread=round(spread, 3))

    lanes = {}
    for ch in args.chunks:
        r = _child(SCALING_SNIPPET, "256", str(steps), str(ch))
        lanes[str(ch)] = round(r["ms_per_rollout"], 3)
        print(f"lanes per device: chunk {ch or 'none':>4}: {r['ms_per_rollout']:7.2f} ms per "
              f"{steps * 0.02:.1f} s rollout at batch 256")  # fmt: skip
    fig["chunk_ms_per_rollout"] = lanes

    if not args.no_profile:
        p = _child(PROFILE_SNIPPET)
        c_us = c_dt / b / n_phys * 1e6 * nthread
        print(
            f"profile, one MJX step, 1 device x {p['lanes']} lanes: "
            f"{p['step_us_per_lane']:.1f} us per lane-step (C: {c_us:.1f} us per step per core); "
            f"solver at 1 iteration {p['solver_1_iteration_us']:.1f} us; constraints off "
            f"{p['no_constraints_us']:.1f} us; {p['kernels_per_step']:.0f} XLA kernels per step"
        )
        fig["profile"] = {k: (round(v, 2) if isinstance(v, float) else v) for k, v in p.items()}
        fig["profile"]["c_us_per_step_per_core"] = round(c_us, 2)

    if args.json:
        print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
