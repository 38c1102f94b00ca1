"""Deterministic gait optimisation (SPEC §6, paper §3.4–3.5, §4.1) and its CLI.

    python -m mjx_gait.sa [--iterations 500] [--seed 0] [--method sa|pt]
                          [--replicas 8] [--start paper-initial|FILE] [--out DIR]
                          [--friction 0.1] [--restitution 0.1] [--xml FILE]
                          [--checkpoint-every 25] [--resume DIR]
                          [--no-figures] [--video]

Runs simulated annealing (``--method sa``, one proposal per iteration as in the
paper) or parallel tempering (``--method pt``: K replicas, K proposals per
iteration in one batched evaluator call) on F = −Y_d + γP at the nominal floor
(μ_1 = μ_2 = 0.1), records the Tab. 3 history (every iteration at which a new
best feasible design appears), writes ``DIR/results.json`` and prints the table,
then Figs. 5–9 as PNG (``fig05_com.png``, ``fig06_gf1.png`` ... ``fig09_gf4.png``;
``mjx_gait.plots``; ``--no-figures`` skips them) and, with ``--video``, ``walk.mp4``.

The whole run state is checkpointed to ``DIR/checkpoint.npz`` every N
iterations and on Ctrl-C; ``--resume DIR`` with the same options continues it
and ends with exactly the result of an uninterrupted run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mjx_gait import results as res

DEFAULTS = {
    "iterations": 500,
    "seed": 0,
    "method": "sa",
    "replicas": 8,
    "start": "paper-initial",
    "friction": 0.1,
    "restitution": 0.1,
    "gamma": 1.0,  # penalty coefficient γ of Eq. 16 (SPEC §6)
    "xml": None,  # robot MJCF (None: the bundled one)
    # annealing schedules (exponential in the iteration count), chosen on this model
    # (README "Annealing"): start almost uniform over the box, end local
    "t_start": 50.0,  # temperature at the first iteration [objective units: mm]
    "t_end": 0.2,  # ... at the last
    "step_start": 0.5,  # move size, fraction of each bound's width
    "step_end": 0.02,
    "explore_fraction": 0.3,  # fraction of the run held at the starting T and step
    "move_prob": 1.0,  # probability that each free coefficient moves in a proposal
    "ladder_ratio": 10.0,  # PT: hottest / coldest temperature
}


class Evaluation(NamedTuple):
    """What an objective returns for a batch of N designs."""

    value: np.ndarray  # (N,) objective F (inf for NaN)
    feasible: np.ndarray  # (N,) bool
    outcome: dict  # name -> (N,) arrays: the outputs to record in the history


def deterministic_objective(evaluate, env=(0.1, 0.1), gamma: float = 1.0) -> Callable:
    """F = −Y_d + γP (Eq. 16) of designs (N, 4, 5) on one floor, through ``evaluate``."""
    import jax

    from mjx_gait import objective as obj

    @jax.jit
    def score(out):
        return obj.objective(out, gamma, evaluate.n_output_steps), obj.feasible(
            out, evaluate.n_output_steps
        )

    def f(designs):
        out = evaluate(np.asarray(designs), np.asarray(env, float))
        value, ok = score(out)
        fields = {k: np.asarray(getattr(out, k)) for k in ("y_d", "x_d", "r_d", "z_h", "n_s")}
        return Evaluation(np.asarray(value), np.asarray(ok), fields)

    return f


def make_annealer(method: str, iterations: int, cfg: dict):
    import optax

    from mjx_gait import anneal

    hold = int(round(cfg["explore_fraction"] * iterations))

    def expo(a, b):  # hold at a, then decay exponentially to b at the last iteration
        decay = optax.exponential_decay(a, max(iterations - hold, 1), b / a)
        return optax.join_schedules([optax.constant_schedule(a), decay], [hold])

    temp = expo(cfg["t_start"], cfg["t_end"])
    step = expo(cfg["step_start"], cfg["step_end"])
    if method == "sa":
        return anneal.simulated_annealing(temp, step, move_prob=cfg["move_prob"])
    if method == "pt":
        return anneal.parallel_tempering(
            cfg["replicas"], temp, step, cfg["ladder_ratio"], move_prob=cfg["move_prob"]
        )
    raise ValueError(f"unknown method {method!r} (sa or pt)")


def run(
    objective: Callable,
    start,
    *,
    method: str = "sa",
    iterations: int = 500,
    seed: int = 0,
    config: dict | None = None,
    progress: bool = True,
    label: str = "SA",
    checkpoint: Callable | None = None,
    checkpoint_every: int = 25,
    resume: dict | None = None,
) -> dict:
    """Anneal from ``start`` for ``iterations``; returns the history and the bests.

    ``objective(designs (N, 4, 5)) -> Evaluation``.  The history lists every
    iteration (1-based; 0 = the start) at which a new best feasible design appeared.

    Checkpointing: ``checkpoint(snapshot)`` is called every ``checkpoint_every``
    iterations, after the last one, and on Ctrl-C (at the end of the running
    iteration; KeyboardInterrupt is raised after it); ``snapshot`` is a dict of
    the whole run state (``save_snapshot`` writes it).  ``resume=snapshot`` continues
    such a run: with the same objective and config the result is exactly that
    of the uninterrupted run.
    """
    import jax
    import jax.numpy as jnp

    cfg = dict(DEFAULTS, **(config or {}))
    kernel = make_annealer(method, iterations, cfg)
    start = np.asarray(start, dtype=float)
    k = cfg["replicas"] if method == "pt" else 1
    ask, tell = jax.jit(kernel.ask), jax.jit(kernel.tell)
    if resume is None:
        first = objective(start[None])
        state = kernel.init(jnp.asarray(start), first.value[0], first.feasible[0])
        key = jax.random.key(seed)
        history = []
        best_outcome = {n: float(v[0]) for n, v in first.outcome.items()}
        best_feasible = bool(first.feasible[0])
        best_iteration = 0
        if best_feasible:
            history.append(dict(_row(0, first, 0), rollouts=1))
        n_rollouts, done = 1, 0
    else:
        template = kernel.init(jnp.asarray(start), 0.0, False)
        state = template._replace(
            **{f: jnp.asarray(resume["state"][f], getattr(template, f).dtype)
               for f in template._fields}
        )  # fmt: skip
        key = jax.random.wrap_key_data(jnp.asarray(resume["key"], jnp.uint32))
        history = list(resume["history"])
        best_outcome = dict(resume["best_outcome"])
        best_feasible = bool(resume["best_feasible"])
        best_iteration = int(resume["best_iteration"])
        n_rollouts, done = int(resume["rollouts"]), int(resume["iteration"])

    def snapshot(it):
        return {
            "iteration": it,
            "state": {f: np.asarray(getattr(state, f)) for f in state._fields},
            "key": np.asarray(jax.random.key_data(key)),
            "history": [dict(r) for r in history],  # copies: the run goes on
            "best_outcome": dict(best_outcome),
            "best_feasible": best_feasible,
            "best_iteration": best_iteration,
            "rollouts": n_rollouts,
        }

    bar = _progress(iterations, label, progress, initial=done)
    stop = _DeferredInterrupt() if checkpoint is not None else None
    try:
        for it in range(done + 1, iterations + 1):
            key, k1, k2 = jax.random.split(key, 3)
            x = np.asarray(ask(k1, state))
            xs = x if method == "pt" else x[None]
            ev = objective(xs)
            if method == "pt":
                state, info = tell(k2, state, jnp.asarray(xs), ev.value, ev.feasible)
                j = int(info.best_proposal)
            else:
                state, info = tell(k2, state, jnp.asarray(x), ev.value[0], ev.feasible[0])
                j = 0
            n_rollouts += k
            if bool(info.new_best_feasible):
                history.append(dict(_row(it, ev, j), rollouts=n_rollouts))
                best_outcome = {n: float(v[j]) for n, v in ev.outcome.items()}
                best_feasible, best_iteration = True, it
            elif not best_feasible:
                i = int(np.argmin(ev.value))
                if ev.value[i] <= float(state.best_value) and ev.value[i] < np.inf:
                    best_outcome = {n: float(v[i]) for n, v in ev.outcome.items()}
                    best_iteration = it
            if bar is not None:
                bar.update(1)
                if best_feasible:
                    bar.set_postfix(best_Yd=f"{history[-1]['y_d']:.1f} mm", feasible=len(history))
                else:
                    bar.set_postfix(best_F=f"{float(state.best_value):.1f}", feasible=0)
            if checkpoint is not None and (
                it % checkpoint_every == 0 or it == iterations or stop.requested
            ):
                checkpoint(snapshot(it))
            if stop is not None and stop.requested:
                raise KeyboardInterrupt
    finally:
        if bar is not None:
            bar.close()
        if stop is not None:
            stop.restore()
    if checkpoint is not None and iterations == done:
        checkpoint(snapshot(done))
    design = state.feasible_design if best_feasible else state.best_design
    best_value = float(state.feasible_value if best_feasible else state.best_value)
    return {
        "history": history,
        "best": {
            "design": res.design_list(np.asarray(design)),
            "outcome": res.outcome_dict(best_outcome),
            "feasible": best_feasible,
            "iteration": best_iteration,
            "objective": round(best_value, 4) if np.isfinite(best_value) else None,
        },
        "first_feasible_iteration": history[0]["iteration"] if history else None,
        "rollouts": n_rollouts,
    }


class _DeferredInterrupt:
    """Ctrl-C (SIGINT) during a checkpointed run: finish the iteration, checkpoint,
    then raise KeyboardInterrupt, so the checkpoint is a whole iteration."""

    def __init__(self):
        import signal
        import threading

        self.requested = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame):
        self.requested = True

    def restore(self):
        if self._old is not None:
            import signal

            signal.signal(signal.SIGINT, self._old)
            self._old = None


def _row(it: int, ev: Evaluation, j: int) -> dict:
    row = {"iteration": it}
    row.update(res.outcome_dict({n: v[j] for n, v in ev.outcome.items()}))
    f = float(ev.value[j])
    row["objective"] = round(f, 4) if np.isfinite(f) else None
    return row


def _progress(total, label, enabled, initial=0):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=label, unit="it", dynamic_ncols=True)


def format_history(history: list, title: str = "Feasible results (Tab. 3)") -> str:
    lines = [
        title,
        f"{'Run':>5} {'Y_d':>8} {'X_d':>8} {'R_d':>7} {'Z_h':>7} {'N_s':>4}  Feasibility",
    ]
    for r in history:
        lines.append(
            f"{r['iteration']:5d} {r['y_d']:8.1f} {r['x_d']:8.1f} {r['r_d']:7.1f} "
            f"{r['z_h']:7.1f} {r['n_s']:4d}  Feasible"
        )
    if not history:
        lines.append("  (no feasible design found)")
    return "\n".join(lines)


def format_design(design, title: str) -> str:
    d = np.asarray(design)
    lines = [title, f"{'Function':8s} " + " ".join(f"{c + '_i':>7s}" for c in "abcde")]
    for i in range(4):
        lines.append(f"GF_{i + 1:<5d} " + " ".join(f"{v:7.1f}" for v in d[i]))
    return "\n".join(lines)


# ---------------------------------------------------------------------- CLI


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    return v


def add_common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=DEFAULTS["seed"], help="PRNG seed (default 0)")
    p.add_argument(
        "--method",
        choices=("sa", "pt"),
        default=DEFAULTS["method"],
        help="sa: the paper's one-proposal SA; pt: parallel tempering",
    )
    p.add_argument(
        "--replicas",
        type=positive_int,
        default=DEFAULTS["replicas"],
        help="PT replicas K (proposals per iteration), default 8",
    )
    p.add_argument(
        "--start",
        default=DEFAULTS["start"],
        help="preset name or design/results JSON file (default paper-initial)",
    )
    p.add_argument(
        "--friction", type=positive_float, default=DEFAULTS["friction"],
        help="nominal floor friction mu_1 (> 0, default 0.1)",
    )  # fmt: skip
    p.add_argument(
        "--restitution", type=positive_float, default=DEFAULTS["restitution"],
        help="nominal floor restitution mu_2 (in (0, 1), default 0.1)",
    )  # fmt: skip
    p.add_argument("--xml", default=None, help="another robot MJCF (same joints and actuators)")
    p.add_argument(
        "--checkpoint-every", type=positive_int, default=25,
        help="iterations between checkpoints (default 25)",
    )  # fmt: skip
    p.add_argument(
        "--resume", metavar="DIR", default=None,
        help="continue the interrupted run in DIR (give the same options as before)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-figures", action="store_true",
        help="write no PNG figures (default: the paper's figures into --out, README)",
    )  # fmt: skip
    p.add_argument(
        "--video", action="store_true",
        help="also render the best design's walk to DIR/walk.mp4 (needs the video extra and GL)",
    )  # fmt: skip


class ArgParser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse_args(argv):
    p = ArgParser(prog="python -m mjx_gait.sa", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--iterations",
        type=positive_int,
        default=DEFAULTS["iterations"],
        help="iterations (default 500, the paper's)",
    )
    p.add_argument("--out", default=None, help="output folder (default runs/sa)")
    add_common_args(p)
    args = p.parse_args(argv)
    if args.method == "pt" and args.replicas < 2:
        p.error("--replicas must be >= 2 for --method pt")
    return args


class Setup(NamedTuple):
    start: np.ndarray
    model: object  # mujoco.MjModel
    out: str
    resume: tuple | None  # (meta, snapshot) of the checkpoint to continue


def prepare(args, cfg: dict, default_out: str) -> Setup:
    """Validate everything a run needs before JAX starts; ``ValueError`` (one line)."""
    from mjx_gait import checkpoint as ckpt
    from mjx_gait import floor as floor_lib
    from mjx_gait.model import load_model

    out = args.out or args.resume or default_out
    if args.resume and args.out and os.path.abspath(args.out) != os.path.abspath(args.resume):
        raise ValueError(f"--resume {args.resume} writes there; drop --out {args.out}")
    floor_lib.check_floor(cfg["friction"], cfg["restitution"])
    start = res.read_design(cfg["start"])
    model = load_model(xml_path=cfg.get("xml"))
    resume = None
    if args.resume:
        meta, arrays = ckpt.load(os.path.join(args.resume, ckpt.FILENAME))
        diff = ckpt.config_differences(meta["config"], cfg)
        if diff:
            raise ValueError("cannot resume with a different config: " + "; ".join(diff))
        resume = (meta, arrays)
    res.check_out_dir(out)
    return Setup(start, model, out, resume)


def save_snapshot(path: str, snap: dict, meta: dict) -> None:
    """Write a ``run`` snapshot plus ``meta`` (config, stage, ...) as a checkpoint."""
    from mjx_gait import checkpoint as ckpt

    arrays = {f"state.{f}": v for f, v in snap["state"].items()}
    arrays["key"] = snap["key"]
    rest = {k: v for k, v in snap.items() if k not in ("state", "key")}
    ckpt.save(path, dict(meta, snapshot=rest), arrays)


def snapshot_from(meta: dict, arrays: dict) -> dict:
    """The ``run(resume=...)`` snapshot of a loaded checkpoint."""
    snap = dict(meta["snapshot"])
    snap["state"] = {k[6:]: v for k, v in arrays.items() if k.startswith("state.")}
    snap["key"] = arrays["key"]
    return snap


def config_from_args(args) -> dict:
    return dict(
        DEFAULTS,
        iterations=args.iterations,
        seed=args.seed,
        method=args.method,
        replicas=args.replicas,
        start=args.start,
        friction=args.friction,
        restitution=args.restitution,
        xml=args.xml,
    )


def interrupted_message(prog: str, out: str) -> str:
    return (
        f"{prog}: interrupted; the state is saved in {os.path.join(out, 'checkpoint.npz')}. "
        f"Continue with the same options plus --resume {out}"
    )


def main(argv=None) -> int:
    from mjx_gait import checkpoint as ckpt

    prog = "python -m mjx_gait.sa"
    args = parse_args(argv)
    cfg = config_from_args(args)
    try:
        setup = prepare(args, cfg, "runs/sa")
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    from mjx_gait import runtime

    runtime.configure()
    import mjx_gait as mg

    t0 = time.perf_counter()
    evaluate = mg.make_evaluator(setup.model)
    objective = deterministic_objective(
        evaluate, (cfg["friction"], cfg["restitution"]), cfg["gamma"]
    )
    ckpt_path = os.path.join(setup.out, ckpt.FILENAME)
    resume = snapshot_from(*setup.resume) if setup.resume else None
    try:
        out = run(
            objective,
            setup.start,
            method=args.method,
            iterations=args.iterations,
            seed=args.seed,
            config=cfg,
            progress=not args.no_progress,
            label=args.method.upper(),
            checkpoint=lambda snap: save_snapshot(ckpt_path, snap, {"config": cfg, "kind": "sa"}),
            checkpoint_every=args.checkpoint_every,
            resume=resume,
        )
    except KeyboardInterrupt:
        print(interrupted_message(prog, setup.out), file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    doc = {
        "schema_version": res.SCHEMA_VERSION,
        "kind": "sa",
        "config": cfg,
        "seed": args.seed,
        "versions": res.versions(),
        "start": {"design": res.design_list(setup.start)},
        **out,
    }
    res.write_json_atomic(os.path.join(setup.out, "results.json"), doc)
    res.write_json_atomic(
        os.path.join(setup.out, "run.json"),
        {
            "wall_s": round(wall, 2),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "devices": evaluate.n_devices,
            "resumed_from_iteration": resume["iteration"] if resume else None,
        },
    )
    if os.path.exists(ckpt_path):
        os.unlink(ckpt_path)  # a finished run leaves its results, not a checkpoint
    print(format_history(out["history"]))
    b = out["best"]
    print(format_design(b["design"], "Best design (Tab. 4 layout) [deg]"))
    o = b["outcome"]
    print(
        f"best: Y_d {o['y_d']:.1f} mm, X_d {o['x_d']:.1f} mm, R_d {o['r_d']:.1f} deg, "
        f"Z_h {o['z_h']:.1f} mm, N_s {o['n_s']}, {'feasible' if b['feasible'] else 'NOT feasible'}"
        f" (iteration {b['iteration']}); first feasible at {out['first_feasible_iteration']}; "
        f"{out['rollouts']} rollouts in {wall:.0f} s"
    )
    print(f"wrote {os.path.join(setup.out, 'results.json')}")
    write_extras(args, doc, setup, prog, (cfg["friction"], cfg["restitution"]))
    return 0


def write_extras(args, doc: dict, setup: Setup, prog: str, floor) -> None:
    """Figures (unless ``--no-figures``) and the ``--video``, after the results files
    are written: a failure here prints one line and never changes the exit status."""
    if not args.no_figures:
        from mjx_gait import plots

        plots.write_figures_cli(doc, setup.out, prog, model=setup.model)
    if args.video:
        from mjx_gait import video

        best = doc["best"] if doc["kind"] == "sa" else None
        if best is None:
            rob = doc.get("robust")
            best = rob["best"] if rob and rob["best"]["feasible"] else doc["deterministic"]["best"]
        video.render_cli(
            best["design"], os.path.join(setup.out, "walk.mp4"), prog, friction=floor[0],
            restitution=floor[1], model=setup.model,
        )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
