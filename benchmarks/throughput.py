"""Speed of the MJX evaluator against C MuJoCo, measured side by side in one run.

    python benchmarks/throughput.py [--json] [--quick] [--pipeline-run DIR] [--mjx-solver]
        [--batches 1 16 64 256] [--fosm-batch 64] [--scaling 16 64 256 1024 4096]
        [--scaling-unchunked 16 64 256] [--scaling-steps 60] [--chunks 8 16 32 0]

Prints, on the bundled robot (float32, default evaluator: all host devices,
``CPU_CHUNK`` rollouts per device at a time):

1. rollouts/s of the MJX evaluator at each batch size, full 4.8 s rollouts; with
   ``--mjx-solver`` also at the largest batch with MJX's own constraint solver in
   place of ``mjx_gait._solver`` (the lever's gain, side by side);
2. C MuJoCo's ``mujoco.rollout`` on the same model, the same designs as MJX's
   largest batch (their schedules), the same floor and solver settings, one
   thread per core, and the ratio MJX / C at the largest batch;
3. the C engine through the evaluator, ``make_evaluator(engine="c")``, on the same
   designs, floor and threads: rollouts/s and its ratio to the raw
   ``mujoco.rollout`` call (what the evaluator's validation, fall rules and
   outputs cost on top), without and with ``early_stop``;
4. FOSM cost: values + ``jax.jacfwd`` for (friction, restitution) over values
   alone at ``--fosm-batch`` (central differences would cost 5), with the
   default implicit solver tangents and, for comparison, unrolled ones;
5. compile time of the evaluator (batch 16: trace, lower, compile) in a new
   process, with empty caches (cold) and with them filled by the cold process
   (warm: the traced program loads from ``mjx_gait.programs``' store and the
   XLA compile from JAX's persistent cache);
6. scaling: ms per rollout and peak memory (VmHWM of a fresh process, and
   XLA's temporary buffer size) from batch 16 to 4096, over ``--scaling-steps``
   output steps (1.2 s by default, so that batch 4096 takes minutes, not ten;
   the cost per rollout is proportional to the horizon), chunked as by default
   and unchunked (``--scaling-unchunked``, default the batches up to 256);
7. lanes per device: ms per rollout at batch 256 for each ``--chunks`` value
   (0 = no chunking), over the same short horizon;
8. a profile of one MJX step (one device, 16 lanes): the whole step, with the
   constraint solver limited to 1 iteration, and with constraints off, and the
   number of XLA kernels (thunks) one step launches;
9. with ``--pipeline-run DIR``: the stage wall times of a finished
   ``python -m mjx_gait.robust --out DIR`` run (``DIR/run.json``) and its config's
   estimator and iterations (``DIR/results.json``), under the JSON key ``pipeline``
   (null without the option).

``--quick`` (its run times: docs/performance.md, "Other wall times") measures
fewer points with the same JSON keys: batches 16 and 256 (the MJX / C ratio is
taken at 256), FOSM at batch 16 without the unrolled tangents (their keys are
null), scaling at 64 and 256 chunked and 64 unchunked, and ``CPU_CHUNK`` only (the
scaling sweep's batch-256 point, not measured again), no step profile (its key is
null; ``--profile`` runs it, about 2 CPU-minutes of compiles), and the MJX rows
compiled ahead of time instead of by a first, untimed call (the timed call loads
the program from JAX's persistent cache; whether that call is slower than a second
one: docs/performance.md, "Other wall times").
Options given explicitly override what ``--quick`` picks.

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
from mjx_gait._mjx import implicit_solver_tangents, mjx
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
    with implicit_solver_tangents(False):  # the evaluator's values solver (mjx_gait._solver)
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


#: what a run measures when an option is not given: the full benchmark, and ``--quick``
FULL = dict(batches=[1, 16, 64, 256], fosm_batch=64, scaling=[16, 64, 256, 1024, 4096],
            scaling_unchunked=None, chunks=[8, 16, 32, 0], no_unrolled=False,
            profile=True)  # fmt: skip
QUICK = dict(
    batches=[16, 256],
    fosm_batch=16,
    scaling=[64, 256],
    scaling_unchunked=[64],
    chunks=[32],
    no_unrolled=True,
    profile=False,
)  # fmt: skip (32: CPU_CHUNK)
#: ``DIR/run.json`` keys of ``python -m mjx_gait.robust`` (stage wall times, layout)
PIPELINE_STAGES = ("deterministic_s", "robust_s", "validation_s", "wall_s")
PIPELINE_LAYOUT = ("devices", "chunk", "resumed_stage", "finished")
PIPELINE_CONFIG = ("estimator", "iterations", "robust_iterations", "method", "robust_method",
                   "engine", "quick", "mc_samples")  # fmt: skip


def read_pipeline_run(path: str) -> dict:
    """Stage wall times of a finished ``python -m mjx_gait.robust --out path`` run
    (``path/run.json``) and its config's estimator and iterations
    (``path/results.json``, if present); ``ValueError`` with a one-line message."""
    run_json = os.path.join(path, "run.json")
    try:
        with open(run_json) as f:
            run = json.load(f)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {run_json}: {exc}") from None
    if not isinstance(run, dict) or not any(k in run for k in PIPELINE_STAGES[:3]):
        raise ValueError(f"{run_json} holds no stage times ({', '.join(PIPELINE_STAGES)}): "
                         "not a finished `python -m mjx_gait.robust` run")  # fmt: skip
    out = {"dir": os.path.abspath(path)}
    out.update({k: run.get(k) for k in PIPELINE_STAGES})  # robust_s: None if it was skipped
    out.update({k: run[k] for k in PIPELINE_LAYOUT if k in run})
    cfg = None
    try:
        with open(os.path.join(path, "results.json")) as f:
            doc = json.load(f)
        c = doc.get("config") or {}
        cfg = {k: c.get(k) for k in PIPELINE_CONFIG if k in c}
    except (OSError, ValueError, AttributeError):
        pass  # results.json is optional here
    out["config"] = cfg
    return out


def format_pipeline(p: dict | None) -> str:
    if p is None:
        return (
            "pipeline: not measured (pass --pipeline-run DIR, DIR the --out folder of a "
            "finished `python -m mjx_gait.robust` run, to include its stage wall times)"
        )
    c = p.get("config") or {}
    about = [f"estimator {c['estimator']}"] if c.get("estimator") else []
    if "iterations" in c:
        about.append(f"{c['iterations']} + {c.get('robust_iterations')} iterations")
    if c.get("engine"):
        about.append(f"engine {c['engine']}")
    if c.get("quick"):
        about.append("--quick")
    stages = ", ".join(
        f"{k[:-2]} {'skipped' if p.get(k) is None else format(p[k], '.0f') + ' s'}"
        for k in PIPELINE_STAGES
    )
    return f"pipeline ({p['dir']}{'; ' + ', '.join(about) if about else ''}): {stages}"


def main(argv=None) -> int:
    t_start = time.perf_counter()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer points, same JSON keys (~5 min, idle 2 cores)")  # fmt: skip
    parser.add_argument("--batches", type=int, nargs="+", default=None)
    parser.add_argument("--repeats", type=int, default=1, help="timed calls per batch size")
    parser.add_argument("--fosm-batch", type=int, default=None)
    parser.add_argument("--scaling", type=int, nargs="*", default=None)
    parser.add_argument("--scaling-unchunked", type=int, nargs="*", default=None,
                        help="unchunked batches (default: --scaling's up to 256)")  # fmt: skip
    parser.add_argument("--scaling-steps", type=int, default=60)
    parser.add_argument("--chunks", type=int, nargs="*", default=None)
    parser.add_argument("--profile", action=argparse.BooleanOptionalAction, default=None,
                        help="the step profile (default: on; off with --quick)")  # fmt: skip
    parser.add_argument("--no-unrolled", action="store_true", default=None,
                        help="skip FOSM with solver_tangents='unrolled'")  # fmt: skip
    parser.add_argument("--pipeline-run", metavar="DIR", default=None,
                        help="stage times of a `python -m mjx_gait.robust` run")  # fmt: skip
    parser.add_argument("--mjx-solver", action="store_true",
                        help="also time the largest batch with MJX's own solver")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)
    for k, v in (QUICK if args.quick else FULL).items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.scaling_unchunked is None:  # wider unchunked vmaps take too long to run
        # (docs/performance.md, "Other wall times")
        args.scaling_unchunked = [b for b in args.scaling if b <= 256]
    pipeline_run = None
    if args.pipeline_run is not None:
        try:
            pipeline_run = read_pipeline_run(args.pipeline_run)
        except ValueError as exc:
            parser.error(str(exc))

    sys.path.insert(0, os.path.dirname(HERE))
    from mjx_gait import runtime

    runtime.configure()
    import jax
    import mujoco
    import numpy as np
    from mujoco import rollout as c_rollout

    import mjx_gait as mg
    from mjx_gait import engine_c
    from mjx_gait import uncertainty as unc

    rng = np.random.default_rng(0)
    ev = mg.make_evaluator()
    m = ev.model
    n_phys = ev.n_output_steps * ev.info.n_substeps
    print(f"devices: {ev.n_devices} x {jax.devices()[0].platform}; cores: {os.cpu_count()}; "
          f"chunk {ev.chunk} rollouts per device{'; --quick' if args.quick else ''}")  # fmt: skip
    print(
        f"model: nq={m.nq} nv={m.nv} nu={m.nu}, timestep {m.opt.timestep * 1e3:g} ms, "
        f"{n_phys} physics steps per 4.8 s rollout, solver {m.opt.iterations} it / "
        f"{m.opt.ls_iterations} ls it"
    )
    fig = {"quick": args.quick, "devices": ev.n_devices, "chunk": ev.chunk}
    sections = {}  # wall seconds of each part of this run (what --quick trades)
    t_sec = time.perf_counter()

    def section(name):
        nonlocal t_sec
        t = time.perf_counter()
        sections[name] = round(t - t_sec, 1)
        t_sec = t

    def designs(b):  # walkers and fallers alike: random designs inside the bounds
        return mg.LOWER + rng.random((b, 4, 5)) * (mg.UPPER - mg.LOWER)

    def timed(f, *a, warm=True):
        if warm:
            jax.block_until_ready(f(*a))  # compile + first run
        t = time.perf_counter()
        for _ in range(args.repeats):
            jax.block_until_ready(f(*a))
        return (time.perf_counter() - t) / args.repeats

    b = max(args.batches)
    d_big = designs(b)  # the largest batch: MJX, raw C and the C engine all run these
    floor = [0.1, 0.1]  # (friction, restitution): the nominal floor, the model's own
    rows = {}
    for bb in args.batches:
        dd = d_big if bb == b else designs(bb)
        # --quick: compile ahead of time instead of a first, untimed call (a minute less at
        # batch 256); the timed call then loads the program from JAX's persistent cache
        if args.quick:
            ev.map.lower(*ev.flatten(dd, floor)[:2]).compile()
        if bb == b:  # timed below, interleaved with C: the ratio's two sides see one load
            if not args.quick:
                jax.block_until_ready(ev(dd, floor))
            continue
        dt = timed(ev, dd, floor, warm=not args.quick)
        rows[bb] = bb / dt
        print(f"MJX  batch {bb:5d}: {rows[bb]:8.2f} rollouts/s  ({dt / bb * 1e3:8.1f} ms per "
              "rollout)")  # fmt: skip
    section("mjx")

    # C, raw: mujoco.rollout on the model as loaded (its floor is the nominal one, `floor`)
    ctrl = np.asarray(mg.joint_targets(d_big, m.opt.timestep), dtype=np.float64)
    nthread = engine_c.default_nthread()  # one per core this process may run on
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, datas[0], state0, spec)
    init = np.tile(state0, (b, 1))
    # C, through the evaluator: the same model, designs, floor and threads; no early stop
    c_ev = mg.make_evaluator(m, engine="c", nthread=nthread, early_stop=False)
    c_es = mg.make_evaluator(m, engine="c", nthread=nthread, early_stop=True)
    c_rollout.rollout(m, datas, init[:2], ctrl[:2])  # warm the thread pools
    for e in (c_ev, c_es):
        e(d_big[: 2 * nthread], floor)
    mjx_dt = c_dt = ce_dt = es_dt = 0.0
    pairs = []  # MJX / C of each repeat's own two calls
    for _ in range(args.repeats):  # interleaved: a load change on the machine hits all four
        t = time.perf_counter()
        jax.block_until_ready(ev(d_big, floor))
        t_mjx = time.perf_counter() - t
        t = time.perf_counter()
        c_rollout.rollout(m, datas, init, ctrl)
        t_c = time.perf_counter() - t
        mjx_dt += t_mjx / args.repeats
        c_dt += t_c / args.repeats
        pairs.append(t_c / t_mjx)
        t = time.perf_counter()
        out = c_ev(d_big, floor)
        ce_dt += (time.perf_counter() - t) / args.repeats
        t = time.perf_counter()
        out_es = c_es(d_big, floor)
        es_dt += (time.perf_counter() - t) / args.repeats
    c_rate, ce_rate, es_rate = b / c_dt, b / ce_dt, b / es_dt
    rows[b] = b / mjx_dt
    print(f"MJX  batch {b:5d}: {rows[b]:8.2f} rollouts/s  ({mjx_dt / b * 1e3:8.1f} ms per "
          f"rollout; timed in turn with the C calls below, {args.repeats} each)")  # fmt: skip
    fig["mjx_rollouts_per_s"] = {str(k): round(v, 3) for k, v in sorted(rows.items())}
    print(f"C    batch {b:5d}: {c_rate:8.2f} rollouts/s  ({c_dt / b * 1e3:8.1f} ms per rollout, "
          f"{nthread} threads, mujoco.rollout)")  # fmt: skip
    ratio = rows[b] / c_rate
    print(f"MJX / C at batch {b}: {ratio:.3f}   (issue 14 target >= 0.5); each repeat's "
          f"pair: {', '.join(f'{r:.3f}' for r in pairs)}")  # fmt: skip
    fig.update(c_rollouts_per_s=round(c_rate, 3), c_threads=nthread, mjx_over_c=round(ratio, 4),
               mjx_over_c_pairs=[round(r, 4) for r in pairs])  # fmt: skip

    ce_ratio = ce_rate / c_rate
    print(f"C engine, make_evaluator(engine='c'), batch {b}: {ce_rate:8.2f} rollouts/s "
          f"({ce_dt / b * 1e3:.1f} ms per rollout, {c_ev.nthread} threads, early_stop False); "
          f"over raw mujoco.rollout {ce_ratio:.3f}   (target >= 0.9)")  # fmt: skip
    # what the engine does beyond the raw call (the same designs, floor and threads)
    ce_steps = c_ev.n_output_steps * c_ev.info.n_substeps + 1  # engine_c: one step past the end
    u = mg.joint_targets(d_big, m.opt.timestep, ce_steps * m.opt.timestep)[:, : ctrl.shape[1]]
    ctrl_diff = float(np.abs(u - ctrl).max())
    print(f"  the same work: {b} designs, floor {floor}, {nthread} threads in both; the engine "
          f"simulates {ce_steps} physics steps per rollout (the raw call {ctrl.shape[1]}: one "
          f"more, to see a warning in the last), its targets on the shared steps differ from "
          f"the raw call's by {ctrl_diff:.1g} rad; it computes them inside the timed call, runs "
          f"{c_ev.rollouts_per_call} rollouts per mujoco.rollout call (chunk_size 1) and reduces "
          f"the states to outputs")  # fmt: skip
    n_s = np.asarray(out.n_s)
    fallen = int((n_s < c_ev.n_output_steps).sum())
    probe_fallen = int((n_s < engine_c.EARLY_STOP_PROBE).sum())
    same = all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(out, out_es, strict=True)
        if x is not None
    )
    print(f"C engine, early_stop=True, batch {b}: {es_rate:8.2f} rollouts/s "
          f"({es_dt / b * 1e3:.1f} ms per rollout); {fallen} of these {b} random designs fall "
          f"({probe_fallen} within the {engine_c.EARLY_STOP_PROBE * 0.02:.1f} s probe), so early "
          f"stop helps a lot here, far more than on a search's mostly standing proposals; "
          f"values {'bit for bit' if same else 'NOT'} the same as without it")  # fmt: skip
    fig.update(
        c_engine_rollouts_per_s=round(ce_rate, 3), c_engine_over_raw_c=round(ce_ratio, 4),
        c_engine_early_stop_rollouts_per_s=round(es_rate, 3), c_engine_threads=c_ev.nthread,
        c_engine_physics_steps=ce_steps, c_physics_steps=int(ctrl.shape[1]),
        c_engine_fallen=fallen, c_engine_fallen_in_probe=probe_fallen,
        c_engine_early_stop_same_values=same,
    )  # fmt: skip
    c_ev.close()
    c_es.close()
    del out, out_es, ctrl, init
    section("c")  # includes the largest MJX batch, timed in turn with C

    # the lever of docs/performance.md "A solver for condim-3 contacts": the same batch with
    # MJX's own constraint solver (the traced-program store is off: its key cannot see this)
    fig["mjx_own_solver_rollouts_per_s"] = None
    if args.mjx_solver:
        from mjx_gait import _mjx

        saved = os.environ.get("MJX_GAIT_STORE_PROGRAMS")
        os.environ["MJX_GAIT_STORE_PROGRAMS"] = "0"
        _mjx.VALUES_SOLVER = "mjx"
        try:
            dt = timed(mg.make_evaluator(), d_big, floor)
        finally:
            _mjx.VALUES_SOLVER = "vectorized"
            if saved is None:
                os.environ.pop("MJX_GAIT_STORE_PROGRAMS")
            else:
                os.environ["MJX_GAIT_STORE_PROGRAMS"] = saved
        own = b / dt
        print(f"MJX  batch {b:5d} with MJX's own solver: {own:8.2f} rollouts/s; the vectorized "
              f"solver is {rows[b] / own:.2f}x faster")  # fmt: skip
        fig["mjx_own_solver_rollouts_per_s"] = round(own, 3)
        section("mjx_own_solver")

    bf = args.fosm_batch
    d = designs(bf)
    t_val = timed(ev, d, floor)
    t_jac = timed(lambda: unc.values_and_jacobians(d, floor, evaluator=ev))
    fosm = t_jac / t_val
    print(f"FOSM batch {bf}: values {t_val:.2f} s, values + jacfwd (2 parameters) {t_jac:.2f} s, "
          f"ratio {fosm:.2f}   (target <= 2.5; central differences: 5)")  # fmt: skip
    fig.update(fosm_batch=bf, fosm_values_s=round(t_val, 3), fosm_jacfwd_s=round(t_jac, 3),
               fosm_over_values=round(fosm, 3))  # fmt: skip
    fig.update(fosm_unrolled_jacfwd_s=None, fosm_unrolled_over_values=None)
    if not args.no_unrolled:  # the same with forward mode through every solver iteration
        ev_u = mg.make_evaluator(solver_tangents="unrolled")
        t_unr = timed(lambda: unc.values_and_jacobians(d, floor, evaluator=ev_u))
        print(f"FOSM batch {bf}, solver tangents unrolled (MJX's own): values + jacfwd "
              f"{t_unr:.2f} s, ratio {t_unr / t_val:.2f}")  # fmt: skip
        fig.update(fosm_unrolled_jacfwd_s=round(t_unr, 3),
                   fosm_unrolled_over_values=round(t_unr / t_val, 3))  # fmt: skip
    section("fosm")

    cold, warm, warm_total = compile_times(16)
    print(
        f"compile (batch 16, new process): cold {cold:.1f} s (target <= 20), "
        f"warm cache {warm:.1f} s (target <= 5); warm process incl. imports {warm_total:.1f} s"
    )
    fig.update(compile_cold_s=round(cold, 2), compile_warm_s=round(warm, 2),
               compile_warm_process_s=round(warm_total, 2))  # fmt: skip
    section("compile")

    steps = args.scaling_steps
    scaling = {}
    for chunk, batches in (("auto", args.scaling), ("0", args.scaling_unchunked)):
        pts = []
        for bs in batches:
            r = _child(SCALING_SNIPPET, str(bs), str(steps), chunk)
            pts.append(r)
            print(f"scaling ({'chunk ' + str(r['chunk']) if r['chunk'] else 'unchunked'}, "
                  f"{steps * 0.02:.1f} s rollouts) batch {bs:5d}: {r['ms_per_rollout']:7.2f} ms "
                  f"per rollout, peak RSS {r['peak_rss_mib']:6.0f} MiB, XLA temp "
                  f"{r['xla_temp_mib']:7.1f} MiB")  # fmt: skip
        scaling["chunked" if chunk == "auto" else "unchunked"] = pts
    c = [p["ms_per_rollout"] for p in scaling["chunked"]]
    spread = None
    if c:
        spread = max(c) / min(c) - 1
        print(f"scaling spread, chunked, batch {min(args.scaling)}-{max(args.scaling)}: "
              f"max/min - 1 = {spread * 100:.0f} %   (target within +-20 %)")  # fmt: skip
    fig.update(scaling_steps=steps, scaling=scaling,
               scaling_spread=None if spread is None else round(spread, 3))  # fmt: skip
    section("scaling")

    lanes = {}
    for ch in args.chunks:
        # --quick: the scaling sweep's chunked batch-256 point is this one; not run again
        known = [p for p in scaling["chunked"] if p["batch"] == 256 and p["chunk"] == (ch or None)]
        r = (
            known[0]
            if args.quick and known
            else _child(SCALING_SNIPPET, "256", str(steps), str(ch))
        )
        lanes[str(ch)] = round(r["ms_per_rollout"], 3)
        print(f"lanes per device: chunk {ch or 'none':>4}: {r['ms_per_rollout']:7.2f} ms per "
              f"{steps * 0.02:.1f} s rollout at batch 256"
              f"{' (the scaling point above)' if r in known else ''}")  # fmt: skip
    fig["chunk_ms_per_rollout"] = lanes
    section("chunks")

    fig["profile"] = None
    if args.profile:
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
        section("profile")

    print(format_pipeline(pipeline_run))
    fig["pipeline"] = pipeline_run
    fig["section_s"] = sections
    fig["wall_s"] = round(time.perf_counter() - t_start, 1)
    print(f"benchmark wall {fig['wall_s']:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in
                                                               sections.items()) + ")")  # fmt: skip
    if args.json:
        print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
