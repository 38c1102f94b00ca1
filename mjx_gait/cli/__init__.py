"""The package's commands (``python -m mjx_gait.sa|robust|export|video|calibrate``)
and what they share: a parser that fails in one line, number parsers, the run
options of the two annealing commands, and resume by folder.

Nothing here imports JAX or MuJoCo at module level: a refused argument answers
before either is loaded.  Library modules never import this package.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys

from mjx_gait.gait import PRESETS

PRESET_NAMES = ", ".join(PRESETS)
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class ArgParser(argparse.ArgumentParser):
    """``argparse`` that reports a bad argument in one line and exits with status 2,
    and reads a value that starts with a minus sign (``--sigma -0.01,0.01``) as a
    value, not as an unknown option."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        valued = {
            s
            for a in self._actions
            if a.option_strings and a.nargs is None
            for s in a.option_strings
        }
        joined, i = [], 0
        while i < len(args):
            if args[i] in valued and i + 1 < len(args) and _NEGATIVE_VALUE.match(args[i + 1]):
                joined.append(f"{args[i]}={args[i + 1]}")
                i += 2
            else:
                joined.append(args[i])
                i += 1
        return super().parse_args(joined, namespace)


def describe(doc: str) -> str:
    """A command's ``--help`` description: the first paragraph of its docstring
    after the ``python -m ...:`` prefix."""
    text = " ".join(doc.split("\n\n")[0].split(": ", 1)[-1].split())
    return text[:1].upper() + text[1:]


def fail(prog: str, message: str, status: int = 2) -> int:
    """Print ``prog: error: message`` on one line to stderr; return ``status``."""
    text = " ".join(str(message).split())
    print(f"{prog}: error: {text}", file=sys.stderr)
    return status


def _number(kind, text: str):
    try:
        v = kind(text)
    except ValueError:
        what = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """A finite number (its range is checked where it is used, e.g. ``floor.check_floor``)."""
    return _number(float, text)


def positive_int(text: str) -> int:
    v = _number(int, text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def nonnegative_int(text: str) -> int:
    v = _number(int, text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def positive_float(text: str) -> float:
    v = _number(float, text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v:g}")
    return v


def nonnegative_float(text: str) -> float:
    v = _number(float, text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v:g}")
    return v


def nonnegative_pair(text: str) -> list:
    """``a,b``: two finite numbers ≥ 0."""
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers 'a,b', got {text!r}")
    vals = [_number(float, t.strip()) for t in parts]
    if any(v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return vals


# ------------------------------------------------------------ the annealing commands

#: options of ``sa`` and ``robust`` that are part of the run's config (stored in
#: its checkpoint); every one defaults to None so that "given" can be told apart
CONFIG_OPTIONS = ("iterations", "seed", "method", "replicas", "start", "friction",
                  "restitution", "xml", "engine")  # fmt: skip


#: the options of the deterministic search's extension, part of the config of ``sa``
#: and of ``robust``'s deterministic stage (docs/annealing.md "When a run finds no walker")
EXTENSION_OPTIONS = ("extra_rounds", "extra_start")


def add_extension_args(p: argparse.ArgumentParser) -> None:
    """``--extra-rounds`` and ``--extra-start``: what a search that ends with no walker does."""
    from mjx_gait.search import ALGORITHM_DEFAULTS, EXTRA_STARTS

    p.add_argument(
        "--extra-rounds", type=nonnegative_int, default=None,
        help="when the (deterministic) search ends with no feasible design: at most this many "
        "further rounds of the same method and iterations, stopping at the first that finds "
        f"one (default {ALGORITHM_DEFAULTS['extra_rounds']}; 0: none)",
    )  # fmt: skip
    p.add_argument(
        "--extra-start", choices=EXTRA_STARTS, default=None,
        help="where each extra round starts: start (the start design, a new seed; the "
        "default) or fresh (a uniform draw over the bounds)",
    )  # fmt: skip


def extension_line(x: dict) -> str:
    """One line on a search's extension (``search.run_until_feasible``'s ``"extension"``)."""
    return (
        f"extension: {x['rounds']} extra round(s) of {x['budget_rounds']} allowed, "
        f"{x['iterations']} iterations, {x['rollouts']} rollouts: "
        + ("found a feasible design" if x["found"] else "no feasible design found")
    )


def add_run_args(p: argparse.ArgumentParser, engine_help: str | None = None) -> None:
    """The options shared by ``python -m mjx_gait.sa`` and ``.robust``."""
    from mjx_gait.search import ALGORITHM_DEFAULTS as DEFAULTS
    from mjx_gait.search import BATCH_ITERATIONS, METHODS, SA_ITERATIONS
    from mjx_gait.settings import RUN_DEFAULTS as RUN

    p.add_argument(
        "--iterations", type=positive_int, default=None,
        help=f"iterations of the deterministic search (default {SA_ITERATIONS} for --method sa, "
        f"{BATCH_ITERATIONS} for the batch methods)",
    )  # fmt: skip
    p.add_argument(
        "--seed", type=nonnegative_int, default=None, help=f"PRNG seed (default {DEFAULTS['seed']})"
    )
    p.add_argument(
        "--method", choices=METHODS, default=None,
        help=f"restarts: K SA chains in one batch, a stagnating chain restarted from the best "
        f"other one (default: {DEFAULTS['method']}); sa: the paper's one-proposal SA; pt: "
        "parallel tempering; chains: K independent SA chains; cmaes: CMA-ES",
    )  # fmt: skip
    p.add_argument(
        "--replicas", type=positive_int, default=None,
        help="K, the proposals per iteration of every batch method (pt, chains, restarts, "
        f"cmaes; >= 2 for pt), default {DEFAULTS['replicas']}",
    )  # fmt: skip
    p.add_argument(
        "--start", default=None,
        help=f"start design: a preset ({PRESET_NAMES}) or a design, results or key-frame "
        f"JSON file (default {RUN['start']})",
    )  # fmt: skip
    p.add_argument(
        "--friction", type=finite_float, default=None,
        help=f"nominal floor friction mu_1 (> 0, default {RUN['friction']})",
    )  # fmt: skip
    p.add_argument(
        "--restitution", type=finite_float, default=None,
        help=f"nominal floor restitution mu_2 (in (0, 1), default {RUN['restitution']})",
    )  # fmt: skip
    p.add_argument("--xml", default=None, help="another robot MJCF (same joints and actuators)")
    p.add_argument(
        "--engine", choices=("jax", "c"), default=None,
        help=engine_help or "evaluator: jax (MJX, the default) or c (C MuJoCo, float64)",
    )  # fmt: skip
    p.add_argument(
        "--checkpoint-every", type=positive_int, default=25,
        help="iterations between checkpoints (default 25)",
    )  # fmt: skip
    p.add_argument(
        "--resume", metavar="DIR", default=None,
        help="continue the interrupted run in DIR with the options stored in its checkpoint "
        "(an option given again must be the same)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-figures", action="store_true",
        help="write no PNG figures (default: the paper's figures into the output folder)",
    )  # fmt: skip
    p.add_argument(
        "--video", action="store_true",
        help="also render the best design's walk to DIR/walk.mp4 (needs the video extra and GL)",
    )  # fmt: skip


def given_options(args, names=CONFIG_OPTIONS) -> dict:
    """The config options given on the command line (the others are None)."""
    return {k: getattr(args, k) for k in names if getattr(args, k) is not None}


def resolve(defaults: dict, given: dict, args, kind: str, prog: str):
    """The run's config and the checkpoint to continue (or None).

    Without ``--resume``: ``defaults`` updated with ``given``.  With ``--resume
    DIR``: the config stored in DIR's checkpoint; each option given explicitly
    must equal the stored one (``ValueError`` naming ``key: old -> new``).
    """
    from mjx_gait import checkpoint as ckpt
    from mjx_gait.search import resolve_iterations

    if args.resume is None:
        return resolve_iterations(dict(defaults, **given)), None
    if args.out and os.path.abspath(args.out) != os.path.abspath(args.resume):
        raise ValueError(f"--resume {args.resume} writes there; drop --out {args.out}")
    path = os.path.join(args.resume, ckpt.FILENAME)
    if not os.path.exists(path) and os.path.exists(os.path.join(args.resume, "results.json")):
        raise ValueError(
            f"{args.resume}: this run finished (results.json is there, no checkpoint): "
            "nothing to resume"
        )
    meta, arrays = ckpt.load(path)
    if meta.get("kind") != kind:
        raise ValueError(
            f"{args.resume}: the checkpoint is of python -m mjx_gait.{meta.get('kind')}, "
            f"not of {prog}"
        )
    stored = resolve_iterations(dict(defaults, **meta["config"]))
    diff = ckpt.config_differences({k: stored.get(k) for k in given}, given)
    if diff:
        raise ValueError("cannot resume with different options: " + "; ".join(diff))
    return stored, (meta, arrays)


def prepare(cfg: dict, out: str):
    """Everything a run needs that can fail on bad input, before JAX starts:
    floor, start design, robot model, output folder (``ValueError``, one line)."""
    from mjx_gait import floor as floor_lib
    from mjx_gait import results as res
    from mjx_gait.model import load_model

    floor_lib.check_floor(cfg["friction"], cfg["restitution"])
    if cfg["method"] == "pt" and cfg["replicas"] < 2:
        raise ValueError("--replicas must be >= 2 for --method pt")
    start, source = load_design(cfg["start"])
    model = load_model(xml_path=cfg.get("xml"))
    res.check_out_dir(out)
    return start, source, model


def check_layout(meta: dict | None, evaluate) -> dict:
    """The compiled layout of ``evaluate`` (device count, chunk), checked against a
    resumed checkpoint's: float32 outputs differ at rounding level between layouts
    (docs/reliability.md), so a resumed run must keep its layout."""
    layout = {"devices": int(evaluate.n_devices), "chunk": evaluate.chunk}
    stored = (meta or {}).get("layout")
    if stored is not None and stored != layout:
        diff = "; ".join(f"{k}: {stored.get(k)!r} -> {layout[k]!r}" for k in layout
                         if stored.get(k) != layout[k])  # fmt: skip
        raise ValueError(
            f"cannot resume on another evaluator layout ({diff}); float32 outputs depend on "
            "it: run with the same device count (XLA_FLAGS) as the interrupted run"
        )
    return layout


def start_evaluator(model, meta: dict | None, engine: str = "jax", params=None):
    """Configure JAX for this process (host devices, compilation cache), build the
    evaluator of ``model`` (``engine`` "jax": MJX; "c": C MuJoCo; ``params``: its uncertain
    parameters, default the floor) and check its layout against a resumed checkpoint's
    ``meta`` (``ValueError``); returns (evaluator, layout)."""
    from mjx_gait import runtime

    runtime.configure()
    from mjx_gait.evaluator import make_evaluator

    # C: stop fallers after a 0.6 s probe (a search proposes many; values bit for bit)
    extra = {"early_stop": True} if engine == "c" else {}
    if params is not None:
        extra["params"] = params
    evaluate = make_evaluator(model, engine=engine, **extra)
    return evaluate, check_layout(meta, evaluate)


def finish(out_dir: str, doc: dict, run: dict) -> None:
    """Write ``results.json`` and ``run.json`` (wall times, layout) atomically, then
    drop the checkpoint: a finished run leaves its results, not a checkpoint."""
    import time

    from mjx_gait import checkpoint as ckpt
    from mjx_gait import results as res

    res.write_json_atomic(os.path.join(out_dir, "results.json"), doc)
    run = dict(run, finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    res.write_json_atomic(os.path.join(out_dir, "run.json"), run)
    path = os.path.join(out_dir, ckpt.FILENAME)
    if os.path.exists(path):
        os.unlink(path)


def interrupted_message(prog: str, out: str) -> str:
    return (
        f"{prog}: interrupted; the state is saved in {os.path.join(out, 'checkpoint.npz')}. "
        f"Continue with: {prog} --resume {out}"
    )


def load_design(spec: str, bounds: bool = True):
    """A design (4, 5) [deg] from a preset name or file, and a short text saying
    which design of the file was taken."""
    from mjx_gait import results as res

    return res.read_design_from(spec, bounds=bounds)


def write_extras(
    args, doc: dict, out_dir: str, model, best: dict, floor, prog: str, engine: str = "jax"
) -> None:
    """Figures (unless ``--no-figures``) and the ``--video``, after the results files
    are written: a failure here prints one line and never changes the exit status.
    Fig. 5's trajectories are simulated in the run's ``engine`` (``--engine c``: C MuJoCo,
    no MJX trajectory program to compile)."""
    if not args.no_figures and engine == "c":
        from mjx_gait.evaluator import make_evaluator

        ev = make_evaluator(model, engine="c", trajectory=True)
        try:
            report_figures(doc, out_dir, prog, evaluator=ev)
        finally:
            ev.close()  # its thread pool
    elif not args.no_figures:
        report_figures(doc, out_dir, prog, model=model)
    if args.video:
        report_video(best["design"], os.path.join(out_dir, "walk.mp4"), prog,
                     friction=floor[0], restitution=floor[1], model=model)  # fmt: skip


def report_figures(doc: dict, out_dir: str, prog: str, **kw) -> list:
    """``study.write_figures`` inside a command: one line on success, one line per
    failure (stderr); never raises (the results files are already written)."""
    from mjx_gait import study

    try:
        written, errors = study.write_figures(doc, out_dir, **kw)
    except Exception as exc:  # noqa: BLE001 - a figure never stops a run
        written, errors = [], [f"{type(exc).__name__}: {exc}"]
    for e in errors:
        print(f"{prog}: warning: figure not written: {' '.join(e.split())[:300]}", file=sys.stderr)
    if written:
        names = ", ".join(os.path.basename(p) for p in written)
        print(f"wrote {len(written)} figures in {out_dir}: {names}")
    return written


def report_video(design, path: str, prog: str, **kw) -> bool:
    """``video.render`` inside a command: one line on success or on why it was
    skipped; never raises.  Keywords as ``video.frames``."""
    import numpy as np

    from mjx_gait import video

    try:
        o = video.render(np.asarray(design, float), path, **kw)
    except video.RenderUnavailable as exc:
        print(f"{prog}: video skipped: {exc}", file=sys.stderr)
        return False
    except Exception as exc:  # noqa: BLE001 - a video never stops a run
        text = " ".join(str(exc).split())[:200]
        print(f"{prog}: video skipped: {type(exc).__name__}: {text}", file=sys.stderr)
        return False
    print(f"wrote {path} (C MuJoCo walk: Y_d {float(o.y_d):.1f} mm, N_s {int(o.n_s)})")
    return True
